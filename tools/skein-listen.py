#!/usr/bin/env python3
"""Listen to a Skein formation on Zenoh and decode its frames.

Usage (needs the `eclipse-zenoh` package, same minor version as Skein's zenoh):

    python3 tools/skein-listen.py --connect tcp/127.0.0.1:7447 \
        --key out/pair-hover-self-launch/formation.key --formation pair-hover-self

prints one line per message, or with --json only the counts at the end. The
decoder below is the one in docs/wire.md, verbatim (a test checks it).
"""

import argparse
import json
import sys
import threading
import time

import zenoh

# --- docs/wire.md decoder, verbatim ---
import hashlib, hmac, struct

def fnv1a32(name: str) -> int:
    h = 0x811C9DC5
    for b in name.encode():
        h = ((h ^ b) * 0x01000193) & 0xFFFFFFFF
    return h

def decode(frame: bytes, key: bytes, formation: str) -> dict:
    if len(frame) < 62 or frame[:2] != b"SK" or frame[2] not in (1, 2):
        raise ValueError("not a Skein v1/v2 frame")
    kind, fid, sender, seq, stamp, length = struct.unpack_from("<BIIQdH", frame, 3)
    if length > 256 or len(frame) != 30 + length + 32 or (frame[2] == 1 and length != 152):
        raise ValueError("a bad length")
    tag = hmac.new(key, frame[:30 + length], hashlib.sha256).digest()
    if not hmac.compare_digest(tag, frame[30 + length:]):
        raise ValueError("authentication failed")
    if fid != fnv1a32(formation):
        raise ValueError("another formation")
    m = {"kind": ["trigger", "monitor"][kind],
         "sender": sender, "seq": seq, "stamp_s": stamp,
         "payload": frame[30:30 + length]}
    if length == 152:  # the paper's law (`formation`): 19 little-endian f64
        p = struct.unpack("<19d", m["payload"])
        m.update({"delta_hat": p[0:6], "z": p[6:12], "feedback_mps2": p[12:15],
                  "output_error_m": p[15:18], "next_due_s": p[18]})
    return m
# --- end of the docs/wire.md decoder ---


def formation_chunk(name: str) -> str:
    """The formation's name as Skein writes it in key expressions."""
    s = "".join(c if c.isascii() and (c.isalnum() or c in "-_.") else "_" for c in name)
    return s or "_"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--connect", action="append", default=[], help="Zenoh endpoint (repeatable)")
    ap.add_argument("--multicast-scouting", action="store_true")
    ap.add_argument("--key", required=True, help="the formation key file (hex)")
    ap.add_argument("--formation", required=True, help="the scenario's name")
    ap.add_argument("--seconds", type=float, default=None, help="stop after this long")
    ap.add_argument("--json", action="store_true", help="print only the counts, as JSON, at the end")
    args = ap.parse_args()
    key = bytes.fromhex(open(args.key).read().strip())

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", json.dumps(args.multicast_scouting))
    if args.connect:
        conf.insert_json5("connect/endpoints", json.dumps(args.connect))
    lock = threading.Lock()
    counts, rejected, last_seq = {}, {}, {}

    def on_sample(sample):
        frame = sample.payload.to_bytes()
        with lock:
            try:
                m = decode(frame, key, args.formation)
            except ValueError as e:
                rejected[str(e)] = rejected.get(str(e), 0) + 1
                return
            if m["seq"] <= last_seq.get(m["sender"], -1):
                rejected["replayed"] = rejected.get("replayed", 0) + 1
                return
            last_seq[m["sender"]] = m["seq"]
            counts[m["sender"]] = counts.get(m["sender"], 0) + 1
            if not args.json and "delta_hat" not in m:
                print(f"{m['stamp_s']:9.3f} s  UAV {m['sender']}  {m['kind']:7}  "
                      f"{len(m['payload'])} bytes", flush=True)
            elif not args.json:
                p = m["delta_hat"]
                print(f"{m['stamp_s']:9.3f} s  UAV {m['sender']}  {m['kind']:7}  "
                      f"δ̂ = ({p[0]:+.3f}, {p[1]:+.3f}, {p[2]:+.3f}) m  next by {m['next_due_s']:.3f} s",
                      flush=True)

    session = zenoh.open(conf)
    key_expr = f"skein/{formation_chunk(args.formation)}/uav/*/state"
    sub = session.declare_subscriber(key_expr, on_sample)
    print(f"listening on {key_expr}", file=sys.stderr, flush=True)
    try:
        if args.seconds is None:
            while True:
                time.sleep(1.0)
        else:
            time.sleep(args.seconds)
    except KeyboardInterrupt:
        pass
    sub.undeclare()
    session.close()
    with lock:
        result = {"accepted": {str(k): v for k, v in sorted(counts.items())}, "rejected": rejected}
    if args.json:
        print(json.dumps(result))
    else:
        print(json.dumps(result), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
