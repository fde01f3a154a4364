#!/usr/bin/env python3
"""Agents on separate hosts over a real, lossy network, on one machine: every UAV
of a 5-UAV ring in its own Linux network namespace with its own address
(10.77.0.<ID>/24), the namespaces joined by veth pairs to a bridge in a sixth
one, every host's link shaped with `tc netem` (delay 5 ms ± 2 ms, 5 % loss), the
agents talking Zenoh over TCP between the namespaces. No fault is injected in
software. Where the kernel has no netem (no delay can be added), the 5 % loss is
made by its packet filter (`iptables -m statistic`) and the run says so. Runs:

  steady     the formation for --duration s; its steady-state error per UAV and
             the latency the agents measured (it must show the netem delay);
  partition  the same with host 3 cut off for 3 s (its bridge port down, then up):
             the error while cut off and the time to recover;
  skew       one agent (UAV 3) started with its epoch off by 2, 20 and 200 ms.

Needs root (namespaces, tc) and iproute2; prints a SKIPPED line and exits 0
where namespaces cannot be made (in CI, where `CI` or `SKEIN_STRICT` is set, it
exits 1). Cleans up its namespaces on exit.

    tools/netns/formation.py [--skein target/release/skein] [--only steady,partition,skew] [--json FILE]
"""

import argparse
import json
import math
import os
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENARIO = ROOT / "scenarios" / "ring5-hover-self.toml"
UAVS = [1, 2, 3, 4, 5]
BRIDGE_NS = "skn-br"
BOUND_M = 0.05
NETEM = ["delay", "5ms", "2ms", "loss", "5%"]


def sh(*cmd, check=True):
    return subprocess.run(list(cmd), check=check, capture_output=True, text=True)


def ns(i):
    return f"skn-uav{i}"


def teardown():
    for n in [BRIDGE_NS] + [ns(i) for i in UAVS]:
        sh("ip", "netns", "del", n, check=False)


def setup():
    teardown()
    sh("ip", "netns", "add", BRIDGE_NS)
    sh("ip", "-n", BRIDGE_NS, "link", "add", "br0", "type", "bridge")
    sh("ip", "-n", BRIDGE_NS, "link", "set", "br0", "up")
    for i in UAVS:
        sh("ip", "netns", "add", ns(i))
        sh("ip", "link", "add", f"skn{i}", "type", "veth", "peer", "name", f"sknb{i}")
        sh("ip", "link", "set", f"skn{i}", "netns", ns(i))
        sh("ip", "link", "set", f"sknb{i}", "netns", BRIDGE_NS)
        sh("ip", "-n", BRIDGE_NS, "link", "set", f"sknb{i}", "master", "br0")
        sh("ip", "-n", BRIDGE_NS, "link", "set", f"sknb{i}", "up")
        sh("ip", "-n", ns(i), "addr", "add", f"10.77.0.{i}/24", "dev", f"skn{i}")
        sh("ip", "-n", ns(i), "link", "set", f"skn{i}", "up")
        sh("ip", "-n", ns(i), "link", "set", "lo", "up")
    shaped = True
    for i in UAVS:
        # Each host's egress: every packet between two hosts crosses two of them.
        r = sh("ip", "netns", "exec", ns(i), "tc", "qdisc", "add", "dev", f"skn{i}", "root", "netem",
               *NETEM, check=False)
        if r.returncode != 0:
            shaped = False
            print(f"SKIPPED netem shaping: `tc qdisc add … netem` failed ({r.stderr.strip()}); "
                  "this kernel has no sch_netem: no added delay. The 5 % loss is made by the "
                  "kernel's packet filter instead (iptables statistic).", flush=True)
            break
    if not shaped and shutil.which("iptables") is None and shutil.which("apt-get"):
        print("installing iptables (Debian) for the packet-filter loss", flush=True)
        subprocess.run(["apt-get", "update", "-qq"], check=False)
        subprocess.run(["apt-get", "install", "-y", "-qq", "iptables"], check=False,
                       env={**os.environ, "DEBIAN_FRONTEND": "noninteractive"}, stdout=subprocess.DEVNULL)
    if not shaped and shutil.which("iptables") is None:
        print("SKIPPED the 5 % loss too: neither netem nor iptables is available; the hosts run unshaped.",
              flush=True)
    elif not shaped:
        for i in UAVS:
            sh("ip", "netns", "exec", ns(i), "iptables", "-A", "OUTPUT", "-o", f"skn{i}", "-m", "statistic",
               "--mode", "random", "--probability", "0.05", "-j", "DROP")
    # The hosts reach each other (pings from 1 to 5; one may be lost).
    if shutil.which("ping"):
        sh("ip", "netns", "exec", ns(1), "ping", "-c", "3", "-W", "2", "10.77.0.5")
    return shaped


def quantile(hist, q):
    """A quantile of an agent's latency histogram (stats.rs: 10 buckets per decade
    from 1 µs; a quantile is its bucket's upper edge, at most the maximum)."""
    counts, n = hist["counts"], hist["count"]
    if n == 0:
        return None
    rank = max(1, math.ceil(q * n))
    seen = 0
    for k, c in enumerate(counts):
        seen += c
        if seen >= rank:
            return min(1e-6 * 10 ** (k / 10), hist["max_s"])
    return hist["max_s"]


def merged_latency(dirs):
    h = None
    for d in dirs:
        lat = json.loads((d / "runtime.json").read_text())["latency"]
        if h is None:
            h = {"counts": list(lat["counts"]), "count": lat["count"], "max_s": lat["max_s"], "min_s": lat["min_s"]}
        else:
            h["counts"] = [a + b for a, b in zip(h["counts"], lat["counts"])]
            h["count"] += lat["count"]
            h["max_s"] = max(h["max_s"], lat["max_s"])
            h["min_s"] = min(h["min_s"], lat["min_s"])
    return {
        "count": h["count"],
        "min_s": h["min_s"],
        "p50_s": quantile(h, 0.5),
        "p90_s": quantile(h, 0.9),
        "p99_s": quantile(h, 0.99),
        "max_s": h["max_s"],
    }


def errors(d, uav):
    """(t_s, formation_error_m) of UAV `uav` from its agent's trajectory.csv."""
    lines = (d / "trajectory.csv").read_text().splitlines()
    cols = lines[0].split(",")
    it, iu, ie = cols.index("t_s"), cols.index("uav"), cols.index("formation_error_m")
    out = []
    for line in lines[1:]:
        f = line.split(",")
        if int(f[iu]) == uav:
            out.append((float(f[it]), float(f[ie])))
    return out


def run(skein, work, tag, duration_s, settle_s, partition=None, skew_ms=None):
    """One formation run; `partition` = (uav, start_s, length_s) after the epoch."""
    out = work / tag
    out.mkdir(parents=True)
    key = work / "formation.key"
    epoch = time.time_ns() + 6_000_000_000
    procs = []
    for i in UAVS:
        offset = int((skew_ms or {}).get(i, 0) * 1e6)
        cmd = ["ip", "netns", "exec", ns(i), skein, "agent", str(SCENARIO), "--uav", str(i),
               "--key", str(key), "--epoch-unix-ns", str(epoch + offset),
               "--listen", f"tcp/10.77.0.{i}:7447", "--out", str(out / f"uav-{i}"),
               "--duration", str(duration_s), "--settle", str(settle_s)]
        if i != 1:
            cmd += ["--connect", "tcp/10.77.0.1:7447"]
        log = open(out / f"agent-{i}.log", "w")
        procs.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT))
    if partition:
        uav, start_s, length_s = partition
        time.sleep(max(0.0, (epoch - time.time_ns()) / 1e9 + start_s))
        sh("ip", "-n", BRIDGE_NS, "link", "set", f"sknb{uav}", "down")
        time.sleep(length_s)
        sh("ip", "-n", BRIDGE_NS, "link", "set", f"sknb{uav}", "up")
    codes = [p.wait(timeout=duration_s + 60) for p in procs]
    dirs = [out / f"uav-{i}" for i in UAVS]
    summaries = {i: json.loads((d / "summary.json").read_text()) for i, d in zip(UAVS, dirs)}
    result = {
        "exit_codes": codes,
        "status": {i: s["status"] for i, s in summaries.items()},
        "formation_error_ss_max_m": {i: s["uavs"][0]["formation_error_ss_max_m"] for i, s in summaries.items()},
        # The agents' own view: how often each switched to its denial estimator.
        "denial_switches": {i: s["uavs"][0]["switches"] for i, s in summaries.items()},
        "lost_leader_s": {i: s["uavs"][0]["lost_leader_s"] for i, s in summaries.items()},
        "latency": merged_latency(dirs),
    }
    if partition:
        uav, start_s, length_s = partition
        end_s = start_s + length_s
        during, recovered = {}, {}
        for i, d in zip(UAVS, dirs):
            e = errors(d, i)
            during[i] = max((x for t, x in e if start_s <= t <= end_s + 1.0), default=None)
            # The last time after the partition its error was above the bound.
            above = [t for t, x in e if t >= start_s and x > BOUND_M]
            recovered[i] = max(0.0, max(above) - end_s) if above else 0.0
            after = [x for t, x in e if t >= end_s + max(recovered[i], 0.0) + 1.0]
            result.setdefault("error_after_recovery_max_m", {})[i] = max(after, default=None)
        result["partition"] = {"uav": uav, "start_s": start_s, "end_s": end_s}
        cut = dirs[UAVS.index(uav)]
        rx = [line.split(",") for line in (cut / "received.csv").read_text().splitlines()[1:]]
        fresh = [float(r[0]) for r in rx if float(r[0]) > end_s and r[5] == "delivered" and float(r[4]) < 0.1]
        stale = [float(r[4]) for r in rx if float(r[0]) >= end_s and float(r[4]) >= 0.1]
        ev = [line.split(",") for line in (cut / "events.csv").read_text().splitlines()[1:]]
        triggers = [float(e[0]) for e in ev if float(e[0]) > end_s and e[2] == "trigger" and int(e[1]) == uav]
        heard = [float(r[0]) for r in rx if float(r[0]) < start_s]
        result["cut_uav"] = {
            "last_heard_before_s": max(heard, default=None),
            "fresh_message_after_link_up_s": (min(fresh) - end_s) if fresh else None,
            "stale_messages_delivered_late": len(stale),
            "stale_latency_max_s": max(stale, default=None),
            "first_trigger_after_link_up_s": (min(triggers) - end_s) if triggers else None,
        }
        result["error_during_partition_max_m"] = during
        result["recovered_after_link_up_s"] = recovered
    return result


def skipped(why):
    """The exit status when the test cannot run: 0 (SKIPPED) on a developer's machine,
    1 in CI (`CI` or `SKEIN_STRICT` set), where a test that cannot run fails."""
    strict = any(os.environ.get(v, "").strip() not in ("", "0", "false", "FALSE") for v in ("CI", "SKEIN_STRICT"))
    print(f"{'FAILED (in CI)' if strict else 'SKIPPED'}: {why}", flush=True)
    return 1 if strict else 0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--skein", default=str(ROOT / "target" / "release" / "skein"))
    ap.add_argument("--only", default="steady,partition,skew")
    ap.add_argument("--duration", type=float, default=40.0)
    ap.add_argument("--json", default=None)
    a = ap.parse_args()
    if os.geteuid() != 0 or shutil.which("ip") is None or shutil.which("tc") is None:
        return skipped("the network-namespace test needs root and iproute2 (ip, tc)")
    try:
        sh("ip", "netns", "add", "skn-probe")
        sh("ip", "netns", "del", "skn-probe")
    except subprocess.CalledProcessError as e:
        return skipped(f"network namespaces cannot be made here: {e.stderr.strip()}")
    work = Path(tempfile.mkdtemp(prefix="skein-netns-"))
    (work / "formation.key").write_text(secrets.token_hex(32) + "\n")
    results = {"netem": " ".join(NETEM), "scenario": SCENARIO.name}
    only = a.only.split(",")
    try:
        results["shaped"] = setup()
        settle = a.duration / 2
        if "steady" in only:
            results["steady"] = run(a.skein, work, "steady", a.duration, settle)
            print("steady:", json.dumps(results["steady"]), flush=True)
        if "partition" in only:
            results["partition"] = run(a.skein, work, "partition", a.duration + 10, settle,
                                       partition=(3, a.duration / 2 + 5, 3.0))
            print("partition:", json.dumps(results["partition"]), flush=True)
        if "skew" in only:
            for ms in (2, 20, 200):
                results[f"skew_{ms}ms"] = run(a.skein, work, f"skew{ms}", a.duration, settle, skew_ms={3: ms})
                print(f"skew {ms} ms:", json.dumps(results[f"skew_{ms}ms"]), flush=True)
    finally:
        teardown()
    if a.json:
        Path(a.json).write_text(json.dumps(results, indent=2) + "\n")
    failures = []
    if "steady" in results:
        s = results["steady"]
        if any(c != 0 for c in s["exit_codes"]):
            failures.append(f"steady: agents exited {s['exit_codes']}")
        worst = max(s["formation_error_ss_max_m"].values())
        if worst > BOUND_M:
            failures.append(f"steady: steady-state error {worst:.4f} m > {BOUND_M} m")
        if results["shaped"] and not (s["latency"]["p50_s"] and s["latency"]["p50_s"] >= 0.005):
            failures.append(f"steady: median latency {s['latency']['p50_s']} s does not show the netem delay")
    if "partition" in results:
        p = results["partition"]
        if any(c != 0 for c in p["exit_codes"]):
            failures.append(f"partition: agents exited {p['exit_codes']}")
        worst_after = max(v for v in p["error_after_recovery_max_m"].values() if v is not None)
        if worst_after > BOUND_M:
            failures.append(f"partition: error after recovery {worst_after:.4f} m > {BOUND_M} m")
    shutil.rmtree(work, ignore_errors=True)
    for f in failures:
        print("FAILED:", f)
    print("netns formation test:", "passed" if not failures else "failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
