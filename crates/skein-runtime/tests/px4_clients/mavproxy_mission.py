"""MAVProxy as a ground station on `skein serve`'s ground-station port: fetch
both vehicles' parameters, upload a three-waypoint mission to vehicle 1 and fly
it (take-off, three waypoints, land). Drives MAVProxy's console through a pipe.
Usage: mavproxy_mission.py MAVPROXY GCS_PORT WORKDIR. Prints one JSON line."""

import json
import os
import queue
import subprocess
import sys
import threading
import time

mavproxy, port, work = sys.argv[1], int(sys.argv[2]), sys.argv[3]
mission = os.path.join(work, "three-waypoints.txt")
# QGC WPL 110: seq, current, frame (3: relative altitude), command, p1-p4, lat, lon, alt, autocontinue.
with open(mission, "w") as f:
    f.write("QGC WPL 110\n")
    rows = [(22, 0, 47.397742, 8.545594, 5), (16, 2, 47.397842, 8.545594, 5), (16, 2, 47.397842, 8.545734, 5),
            (16, 2, 47.397742, 8.545734, 5), (21, 0, 0.0, 0.0, 0)]
    for i, (cmd, radius, lat, lon, alt) in enumerate(rows):
        f.write(f"{i}\t{int(i == 0)}\t3\t{cmd}\t0\t{radius}\t0\t0\t{lat}\t{lon}\t{alt}\t1\n")

proc = subprocess.Popen([mavproxy, f"--master=udpin:0.0.0.0:{port}", "--target-system=1"],
                        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                        text=True, cwd=work, bufsize=1)
lines = queue.Queue()
threading.Thread(target=lambda: [lines.put(l) for l in proc.stdout], daemon=True).start()
seen = []


def send(cmd):
    proc.stdin.write(cmd + "\n")
    proc.stdin.flush()


def expect(text, timeout):
    """The first line with `text` (or any of a tuple of texts) in it."""
    texts = text if isinstance(text, tuple) else (text,)
    end = time.time() + timeout
    while time.time() < end:
        try:
            line = lines.get(timeout=0.5)
        except queue.Empty:
            continue
        seen.append(line.rstrip())
        if any(t in line for t in texts):
            return line.strip()
    proc.kill()
    raise SystemExit(f"FAILED: no '{text}' from MAVProxy; last lines:\n" + "\n".join(seen[-30:]))


out = {}
expect("Detected vehicle 1:1", 30)
expect("Detected vehicle 2:1", 30)
for system in (1, 2):
    send(f"vehicle {system}")
    time.sleep(0.5)
    send("param fetch")
    out[f"vehicle_{system}_params"] = expect("Received 14 parameters", 60)
send("vehicle 1")
time.sleep(0.5)
send("param show MIS_TAKEOFF_ALT")
out["mis_takeoff_alt"] = expect("MIS_TAKEOFF_ALT", 10)
send(f"wp load {mission}")
out["upload"] = expect("Got MISSION_ACK: TYPE_MISSION: ACCEPTED", 30)
send("arm throttle")
expect("ARMED", 15)
# PX4's AUTO.MISSION by DO_SET_MODE (main mode 4, sub-mode 4), as QGroundControl sends it.
send("long DO_SET_MODE 1 4 4")
out["mode"] = expect("MISSION>", 15)
for seq in (1, 2, 3):
    out[f"reached_{seq}"] = expect((f"waypoint {seq}", f"waypoint #{seq}"), 120)
out["landed"] = expect("DISARMED", 120)
send("exit")
try:
    proc.wait(timeout=15)
except subprocess.TimeoutExpired:
    proc.kill()
print(json.dumps(out))
