"""The per-step cost of a law in Python (docs/controllers.md): the pair hover
under the built-in PID, an empty Python law and the Python consensus2, best of 3.

    python examples/consensus-laws/python/overhead.py
"""

import sys
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import skein  # noqa: E402
import consensus_laws  # noqa: E402


class Zero(skein.Controller):
    """Flies the leader's vertical feed-forward and sends nothing."""

    uses_network = False

    def step(self, obs):
        return (0.0, 0.0, obs.leader_accel_ahead_mps2[2])


def best_of_3(scenario, **kw):
    best = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        skein.run(scenario, **kw)
        best = min(best, time.perf_counter() - t0)
    return best


def main():
    s = skein.Scenario.load(HERE.parents[2] / "scenarios" / "pair-hover-self.toml")
    steps = len(s.uav_ids) * round(s.duration_s * s.control_rate_hz)
    base = best_of_3(s, controller="pid")
    zero = best_of_3(s, controller=Zero)
    skein.register("consensus2-py", consensus_laws.Consensus2)
    c2 = best_of_3(s, controller="consensus2-py")
    print(f"pid (built-in) {base:.3f} s, empty Python law {zero:.3f} s, "
          f"Python consensus2 {c2:.3f} s, for {steps} UAV control steps")
    print(f"per UAV step: crossing into Python {(zero - base) / steps * 1e6:.2f} µs, "
          f"consensus2 in Python {(c2 - base) / steps * 1e6:.2f} µs")


if __name__ == "__main__":
    main()
