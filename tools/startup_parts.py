"""Two parts of a large formation host's start-up, without ROS: the spec file
and the controller settings of the bench fleet's N AGVs.

    PYTHONPATH=<tree> python tools/startup_parts.py [N]

prints the host spec file's size and its write and read times (written per
node with ``yaml.safe_dump`` as before 2026-12-21, and with the common
parameters once, :mod:`agv_ros.host_specs`, where the tree has it) and the
cold cost of ``FORMATION.configure`` per node (three runs). Run it with
PYTHONPATH set to an older checkout (and from inside it) to time that
tree's settings.
"""

from __future__ import annotations

import sys
import time

import yaml

import agv_ros.schemas as schemas
from agv_fleet.bench_fleetgen import formation_params, make_fleet


def main() -> int:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 300
    fleet = make_fleet(n)
    specs = [{"namespace": f"/{a}", "parameters": formation_params(fleet, a, True)} for a in fleet["agents"]]
    t0 = time.perf_counter()
    text = yaml.safe_dump(specs)
    t1 = time.perf_counter()
    yaml.safe_load(text)
    t2 = time.perf_counter()
    print(f"N={n} spec file per node (yaml.safe_dump / safe_load): {len(text) / 1e6:.2f} MB, "  # noqa: T201
          f"write {t1 - t0:.2f} s, read {t2 - t1:.2f} s")
    try:
        from agv_ros.host_specs import dump_host_specs, load_host_specs
    except ImportError:
        print("this tree has no agv_ros.host_specs")  # noqa: T201
    else:
        t0 = time.perf_counter()
        text = dump_host_specs(specs)
        t1 = time.perf_counter()
        load_host_specs(text)
        t2 = time.perf_counter()
        print(f"N={n} spec file, common parameters once (agv_ros.host_specs): {len(text) / 1e3:.1f} kB, "  # noqa: T201
              f"write {t1 - t0:.3f} s, read {t2 - t1:.3f} s")
    values = [{**{k: v for k, v in formation_params(fleet, a, True).items() if k != "use_sim_time"}, "agent": a}
              for a in fleet["agents"]]
    for r in range(3):
        clear = getattr(schemas, "clear_shared_formations", None)
        if clear is not None:
            clear()
        t0 = time.perf_counter()
        for v in values:
            schemas.FORMATION.configure(schemas.FORMATION.resolve(v))
        print(f"N={n} settings (FORMATION.configure, cold) run {r + 1}: "  # noqa: T201
              f"{(time.perf_counter() - t0) / n * 1e3:.2f} ms per node ({schemas.__file__})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
