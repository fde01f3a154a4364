"""The Rust and Python versions of the two consensus laws on the same scenario and
seed: every error metric of summary.json side by side (docs/controllers.md).
Exits 1 if any differs by more than 1e-6 m.

    python agree.py path/to/consensus-skein [scenario names...]
"""

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(HERE))

import skein  # noqa: E402
import consensus_laws  # noqa: E402

skein.register("consensus2-py", consensus_laws.Consensus2)
skein.register("consensus2-event-py", consensus_laws.EventConsensus2)


def errors(summary):
    """Every error metric (name ending in _m) of the formation and of each UAV."""
    out = {}
    for k, v in (summary.get("formation") or {}).items():
        if k.endswith("_m") and isinstance(v, float):
            out[f"formation.{k}"] = v
    for u in summary["uavs"]:
        for k, v in u.items():
            if k.endswith("_m") and isinstance(v, float):
                out[f"uav{u['id']}.{k}"] = v
    return out


def main():
    cli = sys.argv[1]
    names = sys.argv[2:] or ["pair-hover-self", "ring5-hover-self", "ring5-bursty-30"]
    worst = 0.0
    print("| scenario | law | steady-state max (Rust / Python) | messages/UAV/s | largest difference |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as d:
        for name in names:
            text = (ROOT / "scenarios" / f"{name}.toml").read_text()
            for law in ["consensus2", "consensus2-event"]:
                f = Path(d) / f"{name}-{law}.toml"
                f.write_text(text.replace('kind = "formation"', f'kind = "{law}"'))
                out = Path(d) / f"{name}-{law}"
                subprocess.run([cli, "run", str(f), "--out", str(out), "--quiet"], check=True)
                rust = json.loads((out / "summary.json").read_text())
                py = skein.run(ROOT / "scenarios" / f"{name}.toml", controller=f"{law}-py").summary
                er, ep = errors(rust), errors(py)
                assert er.keys() == ep.keys(), (er.keys(), ep.keys())
                diff = max(abs(er[k] - ep[k]) for k in er)
                worst = max(worst, diff)
                fr, fp = rust["formation"], py["formation"]
                print(f"| {name} | {law} | {fr['formation_error_ss_max_m']:.4f} / {fp['formation_error_ss_max_m']:.4f} m "
                      f"| {fr['transmissions_per_uav_per_s']:.1f} / {fp['transmissions_per_uav_per_s']:.1f} | {diff:.1e} m |")
    print(f"largest difference in any error metric: {worst:.1e} m")
    sys.exit(0 if worst <= 1e-6 else 1)


if __name__ == "__main__":
    main()
