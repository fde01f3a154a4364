"""A distributed formation of two processes over Zenoh in real time: UAV 1 flown
by the Rust `consensus2` (`consensus-skein-runtime agent`), UAV 2 by the Python
class `consensus_laws.Consensus2` (`python -m skein.agent`), on the same
authenticated wire (docs/controllers.md). Exits 1 unless both complete within
0.03 m (docs/controllers.md: 0.0085 and 0.0104 m).

    python mixed_agents.py path/to/consensus-skein-runtime OUT_DIR
"""

import json
import os
import secrets
import socket
import subprocess
import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[2]


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def main():
    runtime, out = sys.argv[1], Path(sys.argv[2])
    out.mkdir(parents=True, exist_ok=True)
    text = (ROOT / "scenarios" / "pair-hover-self.toml").read_text()
    text = (text.replace('kind = "formation"', 'kind = "consensus2"')
                .replace("duration_s = 100.0", "duration_s = 30.0")
                .replace("settle_s = 40.0", "settle_s = 20.0"))
    scenario = out / "pair-consensus2.toml"
    scenario.write_text(text)
    key = out / "formation.key"
    key.write_text(secrets.token_hex(32) + "\n")
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    epoch = time.time_ns() + 5_000_000_000
    common = ["--key", str(key), "--epoch-unix-ns", str(epoch)]
    rust = subprocess.Popen([runtime, "agent", str(scenario), "--uav", "1", "--listen", endpoint,
                             "--out", str(out / "uav-1"), *common])
    env = dict(os.environ, PYTHONPATH=str(HERE))
    py = subprocess.Popen([sys.executable, "-m", "skein.agent", str(scenario), "--uav", "2",
                           "--controller", "consensus_laws:Consensus2", "--connect", endpoint,
                           "--out", str(out / "uav-2"), *common], env=env)
    codes = [rust.wait(timeout=120), py.wait(timeout=120)]
    worst = 0.0
    for uav in (1, 2):
        s = json.loads((out / f"uav-{uav}" / "summary.json").read_text())
        u = s["uavs"][0]
        e = u["formation_error_ss_max_m"]
        worst = max(worst, e)
        print(f"UAV {uav} ({'Rust' if uav == 1 else 'Python'}): {s['status']}, steady-state max {e:.4f} m")
    rt = json.loads((out / "uav-2" / "runtime.json").read_text())
    print(f"the Python agent: {rt['published']} frames published, {rt['delivered']} delivered to it, "
          f"{rt['late_ticks']} of {rt['ticks']} ticks late")
    ok = codes == [0, 0] and worst < 0.03 and rt["delivered"] > 0
    sys.exit(0 if ok else 1)


if __name__ == "__main__":
    main()
