#!/usr/bin/env python3
"""What a shaped link really does: timestamped UDP datagrams from one host to
another (run each side in its namespace with `ip netns exec`). Every host of the
harness shares the machine's clock, so the one-way latency of each datagram is
its arrival time minus its send time, exactly.

    probe.py recv --bind 10.77.0.2 --port 9100 --expect 2000 --out recv.json
    probe.py send --to 10.77.0.2 --port 9100 --count 2000 --rate 200

`recv` writes the latency percentiles, the loss rate, the reordered and
duplicated datagrams."""

import argparse
import json
import socket
import struct
import sys
import time

FMT = "<QQ"  # sequence number, send time (ns since the Unix epoch)


def send(a):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gap = 1.0 / a.rate
    t0 = time.monotonic()
    for k in range(a.count):
        due = t0 + k * gap
        while time.monotonic() < due:
            time.sleep(max(0.0, min(due - time.monotonic(), 0.001)))
        s.sendto(struct.pack(FMT, k, time.time_ns()) + b"\0" * 48, (a.to, a.port))
    return 0


def percentile(xs, q):
    xs = sorted(xs)
    return xs[min(len(xs) - 1, max(0, int(round(q * (len(xs) - 1)))))] if xs else None


def recv(a):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((a.bind, a.port))
    s.settimeout(a.idle)
    seen, latencies, reordered, duplicated, highest = set(), [], 0, 0, -1
    deadline = time.monotonic() + a.timeout
    while time.monotonic() < deadline:
        try:
            data = s.recv(2048)
        except socket.timeout:
            if seen:
                break
            continue
        now = time.time_ns()
        k, sent = struct.unpack_from(FMT, data)
        if k in seen:
            duplicated += 1
            continue
        seen.add(k)
        latencies.append((now - sent) * 1e-9)
        if k < highest:
            reordered += 1
        highest = max(highest, k)
    n = a.expect
    out = {
        "sent": n,
        "received": len(seen),
        "loss": 1.0 - len(seen) / n,
        "reordered": reordered,
        "duplicated": duplicated,
        "latency_p50_s": percentile(latencies, 0.5),
        "latency_p99_s": percentile(latencies, 0.99),
        "latency_min_s": min(latencies, default=None),
        "latency_max_s": max(latencies, default=None),
    }
    with open(a.out, "w") as f:
        json.dump(out, f, indent=2)
    return 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("recv")
    r.add_argument("--bind", required=True)
    r.add_argument("--port", type=int, default=9100)
    r.add_argument("--expect", type=int, required=True)
    r.add_argument("--timeout", type=float, default=60.0)
    r.add_argument("--idle", type=float, default=2.0, help="end after this long without a datagram")
    r.add_argument("--out", required=True)
    s = sub.add_parser("send")
    s.add_argument("--to", required=True)
    s.add_argument("--port", type=int, default=9100)
    s.add_argument("--count", type=int, default=2000)
    s.add_argument("--rate", type=float, default=200.0)
    a = ap.parse_args()
    return send(a) if a.cmd == "send" else recv(a)


if __name__ == "__main__":
    sys.exit(main())
