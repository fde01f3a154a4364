"""The cost of driving Skein from Python, measured in one run of this script:
agent-steps per second (UAVs × plant ticks) through ``Simulation.step(1)`` in a
Python loop, through ``step(1000)``, through ``skein.run`` (in memory, and
writing the run directory) and through the ``skein run`` command line, on the same
scenario. Ratios against the command line are what to compare across machines.

    python python/examples/overhead.py [--scenario FILE] [--cli PATH] [--json]
"""

import argparse
import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import skein

ROOT = Path(__file__).resolve().parents[2]


def best_of(repeats, fn):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenario", default=str(ROOT / "scenarios" / "pair-hover-self.toml"))
    ap.add_argument("--cli", default=None, help="the skein binary (default target/release/skein)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--json", action="store_true")
    a = ap.parse_args()
    cli = a.cli or next(
        (str(p) for p in (ROOT / "target/release/skein", ROOT / "target/debug/skein") if p.exists()),
        shutil.which("skein"),
    )
    s = skein.Scenario.load(a.scenario)
    ticks = skein.Simulation(s)._sim.total_ticks + 1
    agent_steps = ticks * len(s.uav_ids)

    def loop(n):
        def go():
            sim = skein.Simulation(s)
            while sim.step(n):
                pass
        return go

    tmp = Path(tempfile.mkdtemp(prefix="skein-overhead-"))
    rows = {
        "Simulation.step(1) in a Python loop": best_of(a.repeats, loop(1)),
        "Simulation.step(1000)": best_of(a.repeats, loop(1000)),
        "skein.run (in memory)": best_of(a.repeats, lambda: skein.run(s)),
        "skein.run(out=…) (writes the run directory)": best_of(a.repeats, lambda: skein.run(s, out=tmp / "py")),
    }
    if cli:
        rows["skein run --quiet (command line, process included)"] = best_of(
            a.repeats,
            lambda: subprocess.run([cli, "run", a.scenario, "--quiet", "--out", str(tmp / "cli")], check=True),
        )
    shutil.rmtree(tmp, ignore_errors=True)
    reference = rows.get("skein run --quiet (command line, process included)")
    result = {
        "scenario": s.name,
        "uavs": len(s.uav_ids),
        "plant_ticks": ticks,
        "agent_steps": agent_steps,
        "python": sys.version.split()[0],
        "rows": [
            {
                "how": how,
                "wall_s": w,
                "agent_steps_per_s": agent_steps / w,
                "time_vs_cli": None if reference is None else w / reference,
            }
            for how, w in rows.items()
        ],
    }
    if a.json:
        print(json.dumps(result, indent=2))
        return
    print(f"{s.name}: {len(s.uav_ids)} UAVs × {ticks} plant ticks = {agent_steps} agent-steps; best of {a.repeats}")
    print(f"{'how':<52} {'wall s':>8} {'agent-steps/s':>14} {'time ÷ CLI':>10}")
    for r in result["rows"]:
        ratio = "—" if r["time_vs_cli"] is None else f"{r['time_vs_cli']:.2f}"
        print(f"{r['how']:<52} {r['wall_s']:>8.3f} {r['agent_steps_per_s']:>14,.0f} {ratio:>10}")


if __name__ == "__main__":
    main()
