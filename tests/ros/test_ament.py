"""The ROS world: a regular (non-editable) pip install into a prefix is an
ament prefix: ``ros2 run`` would find the packages and their executables.

Set ``AGV_SKIP_AMENT_TEST=1`` to skip (e.g. where pip cannot build).
"""

from __future__ import annotations

import importlib.util
import os
import pathlib
import shutil
import subprocess
import sys

import pytest

from .helpers import REPO_ROOT

pytestmark = pytest.mark.skipif(os.environ.get("AGV_SKIP_AMENT_TEST", "") not in ("", "0"),
                                reason="AGV_SKIP_AMENT_TEST is set")

PACKAGES = {  # ament package -> (executable, module whose main() it runs)
    "formation_planner": "planner_node",
    "formation_control": "formation_node",
    "agv_sim": "sim_node",
}
_IGNORE = shutil.ignore_patterns(".venv", ".git", "__pycache__", "build", "*.egg-info", ".pytest_cache",
                                 ".ruff_cache", ".hypothesis", "run")


def _have_build_backend() -> bool:
    try:
        import setuptools
    except ImportError:
        return False
    major = int(setuptools.__version__.split(".")[0])
    return major >= 69 and importlib.util.find_spec("wheel") is not None


@pytest.fixture(scope="module")
def prefix(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("ament")
    src = tmp / "src"
    # build from a copy so that the build leaves nothing (build/, *.egg-info) in the repository
    shutil.copytree(REPO_ROOT, src, ignore=_IGNORE)
    pfx = tmp / "prefix"
    # --ignore-installed: without it pip first uninstalls the same distribution from the running
    # environment (the user's .venv), and the test suite must leave the user's install alone
    cmd = [sys.executable, "-m", "pip", "install", "--no-deps", "--no-compile", "--disable-pip-version-check",
           "--ignore-installed", "--timeout", "20", "--prefix", str(pfx), str(src)]
    if _have_build_backend():
        cmd.insert(5, "--no-build-isolation")  # no index needed at all
    before = _installed_here()
    try:
        res = subprocess.run(cmd, capture_output=True, text=True, timeout=180)
    except subprocess.TimeoutExpired:
        pytest.skip("pip install timed out (no package index reachable?)")
    out = res.stdout + res.stderr
    if res.returncode != 0:
        if "No matching distribution" in out or "build dependencies" in out:
            pytest.skip(f"pip cannot get the build backend here:\n{out[-1500:]}")
        pytest.fail(f"pip install failed:\n$ {' '.join(cmd)}\n{out[-4000:]}")
    assert _installed_here() == before, "installing into the prefix changed the running environment's install"
    return pfx


def _installed_here() -> str | None:
    """Where the running environment has the project installed (its dist-info), or None."""
    res = subprocess.run([sys.executable, "-m", "pip", "show", "-f", "agv-formation-fleet"], capture_output=True,
                         text=True, timeout=60)
    loc = [ln for ln in res.stdout.splitlines() if ln.startswith("Location:")]
    return loc[0] if res.returncode == 0 and loc else None


def _site_packages(pfx: pathlib.Path) -> str:
    return str(pfx / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages")


def test_ament_index_finds_the_packages(prefix, monkeypatch):
    from ament_index_python.packages import get_package_prefix, get_package_share_directory, get_packages_with_prefixes

    monkeypatch.setenv("AMENT_PREFIX_PATH", str(prefix))
    assert set(PACKAGES) <= set(get_packages_with_prefixes())
    for pkg, exe in PACKAGES.items():
        assert pathlib.Path(get_package_prefix(pkg)) == prefix
        share = pathlib.Path(get_package_share_directory(pkg))
        xml = (share / "package.xml").read_text()
        assert f"<name>{pkg}</name>" in xml
        path = prefix / "lib" / pkg / exe
        assert path.is_file() and os.access(path, os.X_OK), path
    assert (pathlib.Path(_site_packages(prefix)) / "formation_planner" / "maps" / "warehouse.yaml").is_file()
    assert (pathlib.Path(_site_packages(prefix)) / "agv_fleet" / "fleets" / "example.yaml").is_file()


@pytest.mark.parametrize("pkg", sorted(PACKAGES))
def test_installed_executable_starts(prefix, tmp_path, pkg):
    """``lib/<pkg>/<exe>`` runs the installed code with the right interpreter:
    given a missing map it refuses to start with exit code 1 (not a
    'command not found' or an ImportError)."""
    env = dict(os.environ)
    env["PYTHONPATH"] = _site_packages(prefix)  # the installed copy only, not the repository
    env["AMENT_PREFIX_PATH"] = str(prefix)
    exe = prefix / "lib" / pkg / PACKAGES[pkg]
    args = ["--ros-args", "-p", "map_yaml:=/nonexistent/map.yaml"]
    if pkg == "agv_sim":  # otherwise it would refuse for the missing AGV list first
        args += ["-p", "agents:=[agv1]", "-p", "start_poses:=[1.0, 1.0, 0.0]"]
    res = subprocess.run([str(exe), *args], cwd=tmp_path,
                         env=env, capture_output=True, text=True, timeout=60)
    out = res.stdout + res.stderr
    assert res.returncode == 1, out
    assert "Traceback" not in out and "ModuleNotFoundError" not in out, out
    if pkg == "formation_planner":
        assert "bad map" in out and "/nonexistent/map.yaml" in out, out
