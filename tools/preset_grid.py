#!/usr/bin/env python3
"""Every shipped iris scenario on every vehicle preset (issue 31).

What a new user does: take a file of scenarios/ that flies the iris, change only
`preset`, leave the formation gains to the chooser (`q_weight` and `eta1`
removed), and scale the wind to the new vehicle's envelope (the steady wind
times the ratio of the level airspeeds the two vehicles hold at their tilt
limits: m g tan θ_max / K1). Each variant is validated (`skein validate`) and,
where accepted, flown (`skein run`). A row passes when the variant is refused
with the field named, or completes converged within the claim (0.05 m
steady-state max, the README's; or the bound given with --claim NAME=METRES) and,
where the file avoids obstacles, without collision, reaching its goal.

    python3 tools/preset_grid.py --skein target/release/skein [--only a,b] \
        [--presets iris,m300,crazyflie] [--json out.json] [--markdown]

Exits 1 when any row fails. Needs only the Python standard library.
"""

import argparse
import concurrent.futures
import json
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DEFAULT_CLAIM_M = 0.05


def vehicle_params(skein):
    """The presets' constants, from `skein vehicles --json`."""
    out = subprocess.run([skein, "vehicles", "--json"], check=True, capture_output=True, text=True)
    table = json.loads(out.stdout)
    return {v["name"]: v["envelope"] for v in table}


def max_airspeed_mps(envelope):
    return envelope["max_airspeed_mps"]


def preset_of(text):
    m = re.search(r'^\s*preset\s*=\s*"([a-z0-9]+)"', text, re.M)
    return m.group(1) if m else "iris"


def on_preset(text, preset, wind_scale):
    """The file's text flown by `preset`: the preset swapped, the gains left to
    the chooser, the wind scaled."""
    out, section, has_vehicle = [], "", False
    for line in text.splitlines():
        head = re.match(r"^\s*\[+([a-z_]+)\]+", line)
        if head:
            section = head.group(1)
            has_vehicle |= section == "vehicle"
        key = re.match(r"^\s*([a-z_0-9]+)\s*=", line)
        key = key.group(1) if key else None
        if section == "vehicle" and key == "preset":
            line = f'preset = "{preset}"'
        elif section == "controller" and key in ("q_weight", "eta1"):
            continue
        elif section == "disturbance" and key == "wind_mps" and wind_scale != 1.0:
            nums = re.search(r"\[([^\]]*)\]", line).group(1).split(",")
            scaled = [float(x) * wind_scale for x in nums]
            line = "wind_mps = [" + ", ".join(f"{x:.4g}" for x in scaled) + "]"
        out.append(line)
    if not has_vehicle:
        out += ["", "[vehicle]", f'preset = "{preset}"']
    return "\n".join(out) + "\n"


def worst_error(summary):
    errs = [u.get("formation_error_ss_max_m") for u in summary.get("uavs", [])]
    errs = [e for e in errs if e is not None]
    return max(errs) if errs else None


def fly(skein, name, preset, text, work, claim_m):
    path = Path(work) / f"{name}--{preset}.toml"
    path.write_text(text)
    row = {"scenario": name, "preset": preset}
    v = subprocess.run([skein, "validate", str(path)], capture_output=True, text=True)
    if v.returncode != 0:
        m = re.search(r"field `([^`]+)`", v.stderr)
        row.update(outcome="refused", field=m.group(1) if m else None,
                   message=v.stderr.strip().splitlines()[-1] if v.stderr.strip() else "")
        row["ok"] = row["field"] is not None
        return row
    out = Path(work) / f"{name}--{preset}"
    r = subprocess.run([skein, "run", str(path), "--out", str(out), "--quiet"],
                       capture_output=True, text=True)
    summary_path = out / "summary.json"
    if not summary_path.exists():
        row.update(outcome="error", ok=False, message=r.stderr.strip()[-300:])
        return row
    s = json.loads(summary_path.read_text())
    err = worst_error(s)
    avoid = s.get("avoidance") or {}
    row.update(
        outcome=s["status"],
        exit=r.returncode,
        converged=s.get("converged"),
        error_ss_max_m=err,
        messages_per_uav_per_s=(s.get("formation") or {}).get("transmissions_per_uav_per_s"),
        warnings=s.get("warnings", []),
    )
    if avoid:
        row.update(collisions=avoid.get("collisions"), stalls=avoid.get("stall_events"),
                   reached_goal=avoid.get("reached_goal"),
                   min_clearance_m=avoid.get("min_obstacle_clearance_m"))
    ok = s["status"] == "completed" and r.returncode == 0 and bool(s.get("converged"))
    ok = ok and err is not None and err <= claim_m
    if avoid:
        ok = ok and avoid.get("collisions", 0) == 0 and bool(avoid.get("reached_goal"))
    if s["status"] != "completed":
        # A run the simulator ends itself (diverged) with exit 1 is an honest
        # failure of the flight, reported, not a silent one.
        row["detail"] = s.get("status_detail")
    row["ok"] = ok
    return row


def cell(row):
    if row["outcome"] == "refused":
        return f"refused: `{row['field']}`"
    if row["outcome"] not in ("completed",):
        return f"**{row['outcome']}**"
    err = row.get("error_ss_max_m")
    text = f"{err:.3f} m" if err is not None else "–"
    if "collisions" in row:
        text += f", goal {'yes' if row['reached_goal'] else 'no'}"
        if row.get("collisions"):
            text += f", {row['collisions']} collisions"
    return text if row["ok"] else f"**{text}**"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--skein", default=str(ROOT / "target/release/skein"))
    ap.add_argument("--presets", default="iris,m300,crazyflie")
    ap.add_argument("--only", default="", help="comma-separated scenario names")
    ap.add_argument("--claim", action="append", default=[], help="NAME=METRES")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--json")
    ap.add_argument("--markdown", action="store_true")
    args = ap.parse_args()
    presets = args.presets.split(",")
    claims = dict((c.split("=")[0], float(c.split("=")[1])) for c in args.claim)
    params = vehicle_params(args.skein)
    iris_air = max_airspeed_mps(params["iris"])
    files = sorted((ROOT / "scenarios").glob("*.toml"))
    only = set(filter(None, args.only.split(",")))
    jobs = []
    with tempfile.TemporaryDirectory() as work:
        for f in files:
            name = f.stem
            text = f.read_text()
            if (only and name not in only) or preset_of(text) != "iris":
                continue
            if 'plant = "double-integrator"' in text:
                continue
            for preset in presets:
                scale = max_airspeed_mps(params[preset]) / iris_air
                variant = text if preset == "iris" else on_preset(text, preset, scale)
                jobs.append((name, preset, variant))
        with concurrent.futures.ThreadPoolExecutor(args.jobs) as pool:
            rows = list(pool.map(
                lambda j: fly(args.skein, j[0], j[1], j[2], work,
                              claims.get(j[0], DEFAULT_CLAIM_M)), jobs))
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1))
    names = sorted({r["scenario"] for r in rows})
    by = {(r["scenario"], r["preset"]): r for r in rows}
    if args.markdown:
        print("| scenario | " + " | ".join(presets) + " |")
        print("|---|" + "---|" * len(presets))
        for n in names:
            print(f"| `{n}` | " + " | ".join(cell(by[(n, p)]) for p in presets) + " |")
    failed = [r for r in rows if not r["ok"]]
    for r in failed:
        print(f"FAILED: {r['scenario']} on {r['preset']}: {cell(r)} {r.get('detail') or r.get('message') or ''}",
              file=sys.stderr)
    print(f"{len(rows) - len(failed)} of {len(rows)} rows pass", file=sys.stderr)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
