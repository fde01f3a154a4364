"""One UAV of a distributed formation flown by a Python law, as its own
real-time process on the same Zenoh wire as ``skein agent`` (docs/runtime.md,
docs/controllers.md):

    python -m skein.agent SCENARIO --uav 2 --controller consensus_laws:Consensus2 \\
        --key formation.key --connect tcp/127.0.0.1:7447 --epoch-unix-ns N --out DIR

The class is registered under the scenario's ``[controller] kind`` (or
``--law``), so the file names the law every agent of the formation flies, in
Rust or in Python. The member simulation, its link and attack models and the
authenticated wire frames are Skein's own (the extension module); this module
only owns the Zenoh session and the pacing: at tick k it waits for
``epoch + k · dt``, hands the frames that arrived to the UAV, steps one plant
tick and publishes what the UAV sent. Needs ``eclipse-zenoh`` (``pip install
'skein[agent]'``).
"""

from __future__ import annotations

import argparse
import importlib
import json
import re
import sys
import threading
import time
from pathlib import Path
from typing import List, Tuple

from . import _skein
from . import controllers


def formation_chunk(name: str) -> str:
    """The scenario's name as a key-expression chunk (docs/wire.md)."""
    return re.sub(r"[^A-Za-z0-9_.\-]", "_", name)


def state_key(formation: str, uav: int) -> str:
    return f"skein/{formation_chunk(formation)}/uav/{uav}/state"


def read_key(path: str) -> bytes:
    """A formation key file: hexadecimal, at least 16 bytes."""
    text = Path(path).read_text().strip()
    try:
        key = bytes.fromhex(text)
    except ValueError as e:
        raise SystemExit(f"{path}: not hexadecimal ({e})")
    if len(key) < 16:
        raise SystemExit(f"{path}: a key of {len(key)} bytes; at least 16 are needed")
    return key


def load_class(spec: str) -> type:
    """``module:Class`` (the module found on sys.path, the working directory first)."""
    module, _, name = spec.partition(":")
    if not module or not name:
        raise SystemExit(f"--controller {spec!r}: expected module:Class")
    if "" not in sys.path:
        sys.path.insert(0, "")
    return getattr(importlib.import_module(module), name)


def law_of(text: str) -> str:
    """The scenario text's ``[controller] kind``."""
    section = re.split(r"^\[controller\]\s*$", text, maxsplit=1, flags=re.M)
    if len(section) == 2:
        m = re.search(r'^kind\s*=\s*"([^"]+)"', section[1].split("\n[", 1)[0], flags=re.M)
        if m:
            return m.group(1)
    return "pid"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m skein.agent", description=__doc__.split("\n\n")[0])
    ap.add_argument("scenario")
    ap.add_argument("--uav", type=int, required=True)
    ap.add_argument("--controller", required=True, help="module:Class of the law (a skein.Controller)")
    ap.add_argument("--law", help="the name it flies as (default: the scenario's controller.kind)")
    ap.add_argument("--key", required=True, help="the formation key file (hexadecimal)")
    ap.add_argument("--listen", action="append", default=[])
    ap.add_argument("--connect", action="append", default=[])
    ap.add_argument("--epoch-unix-ns", type=int, required=True)
    ap.add_argument("--duration", type=float)
    ap.add_argument("--out", required=True)
    args = ap.parse_args(argv)

    import zenoh  # the agent extra

    text = Path(args.scenario).read_text()
    controllers.register(args.law or law_of(text), load_class(args.controller))
    parsed = _skein.ParsedScenario(text, args.scenario)
    if args.duration is not None:
        from . import Scenario

        parsed = Scenario(parsed).with_({"duration_s": args.duration})._parsed
    member = _skein.Member(parsed, args.uav, read_key(args.key), time.time_ns() // 1000)
    dt = member.plant_dt_s

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    if args.listen:
        conf.insert_json5("listen/endpoints", json.dumps(args.listen))
    if args.connect:
        conf.insert_json5("connect/endpoints", json.dumps(args.connect))
    session = zenoh.open(conf)
    inbox: List[Tuple[bytes, int]] = []
    lock = threading.Lock()

    def on_sample(sample, sender):
        with lock:
            inbox.append((sample.payload.to_bytes(), sender))

    subs = [
        session.declare_subscriber(state_key(parsed.name, j), lambda s, j=j: on_sample(s, j))
        for j in member.sources()
    ]
    pub = session.declare_publisher(state_key(parsed.name, args.uav))
    outcomes = {}
    late = 0
    epoch_s = args.epoch_unix_ns * 1e-9
    k = 0
    going = True
    try:
        while going:
            wait = epoch_s + k * dt - time.time()
            if wait > 0:
                time.sleep(wait)
            elif wait < -dt:
                late += 1
            with lock:
                frames, inbox[:] = inbox[:], []
            for frame, sender in frames:
                o = member.deliver(frame, sender)
                outcomes[o] = outcomes.get(o, 0) + 1
            going = member.step_to((k + 1) * dt)
            for frame in member.take_frames():
                pub.put(frame)
            k += 1
    finally:
        out = Path(args.out)
        member.write(str(out))
        published, delivered, refused = member.counters()
        (out / "runtime.json").write_text(json.dumps({
            "uav": args.uav,
            "controller": args.controller,
            "ticks": k,
            "late_ticks": late,
            "published": published,
            "delivered": delivered,
            "refused": refused,
            "outcomes": outcomes,
        }, indent=2) + "\n")
        for s in subs:
            s.undeclare()
        session.close()
    summary = json.loads(member.summary_json())
    u = summary["uavs"][0]
    print(f"UAV {args.uav} ({args.controller}): {summary['status']}; steady-state max "
          f"{u['formation_error_ss_max_m']} m; published {published}, delivered {delivered}; "
          f"{late} late ticks; outputs in {out}")
    return 0 if summary["status"] == "completed" else 1


if __name__ == "__main__":
    sys.exit(main())
