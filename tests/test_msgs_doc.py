"""msgs_doc/ stays true: the generated reference matches the nodes, and the
hand-written pages name every topic the nodes use."""

from __future__ import annotations

import pathlib
import re
import subprocess
import sys

ROOT = pathlib.Path(__file__).resolve().parents[1]


def test_reference_is_up_to_date():
    res = subprocess.run([sys.executable, str(ROOT / "tools" / "gen_msgs_doc.py"), "--check"],
                         capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert res.returncode == 0, (
        "msgs_doc/reference.md is out of date: run `python tools/gen_msgs_doc.py`\n" + res.stdout + res.stderr)


def test_topics_page_covers_every_topic_of_the_reference():
    ref = (ROOT / "msgs_doc" / "reference.md").read_text()
    topics = set(re.findall(r"\| (?:publishes|subscribes) \| `([^`]+)`", ref))
    # per-AGV topics are written once with <agv> in topics.md
    generic = {re.sub(r"^/agv\d+/", "/<agv>/", t) for t in topics}
    page = (ROOT / "msgs_doc" / "topics.md").read_text()
    missing = sorted(t for t in generic if f"`{t}`" not in page)
    assert not missing, f"msgs_doc/topics.md does not describe {missing}"
