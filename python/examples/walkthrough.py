"""docs/python.md's walk-through as one script (run in CI by python/tests):
load a scenario, run it, plot the formation error with matplotlib, sweep η1 over
seeds, step a run by hand, and fly a policy through the Gymnasium environment.

    python python/examples/walkthrough.py [OUT_DIR]
"""

import importlib.util
import sys
from pathlib import Path

# The walk-through plots with matplotlib and flies a policy through Gymnasium:
# say which extra brings them rather than stop at an import.
_missing = [m for m in ("matplotlib", "gymnasium") if importlib.util.find_spec(m) is None]
if _missing:
    sys.exit(
        f"the walk-through needs {' and '.join(_missing)}: "
        "pip install './python[plot,gym]' (or './python[test]', which has both)"
    )

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import skein  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]
out = Path(sys.argv[1] if len(sys.argv) > 1 else "out/python-walkthrough")
out.mkdir(parents=True, exist_ok=True)

# 1. Load and run: the same run as `skein run`, its summary a dict.
scenario = skein.Scenario.load(ROOT / "scenarios" / "pair-hover-self.toml")
run = skein.run(scenario)
f = run.summary["formation"]
print(f"{scenario.name}: steady-state error max {f['formation_error_ss_max_m']:.4f} m, "
      f"{f['transmissions_total']} messages ({f['transmissions_per_uav_per_s']:.1f} per UAV per s)")

# 2. Plot the formation error of each UAV (trajectory: a NumPy structured array).
fig, ax = plt.subplots(figsize=(7, 3.5))
for uav in scenario.uav_ids:
    t = run.uav(uav)
    ax.semilogy(t["t_s"], t["formation_error_m"], label=f"UAV {uav}")
ax.set_xlabel("t [s]")
ax.set_ylabel("formation error [m]")
ax.legend()
fig.tight_layout()
fig.savefig(out / "formation_error.png", dpi=100)
print(f"wrote {out / 'formation_error.png'}")

# 3. Sweep η1 over seeds, on all cores (skein sweep --seeds --vary): one group of
#    8 seeds per value, a shorter run each.
short = scenario.with_(duration_s=60.0, **{"sim.settle_s": 40.0})
agg = skein.sweep(short, seeds=8, vary={"eta1": [1.5, 2.0, 3.0]})
for g in agg["groups"]:
    err = g["metrics"]["formation_error_ss_max_m"]
    print(f"eta1 = {g['params']['eta1']}: {g['completed']}/{g['runs']} completed, "
          f"steady-state error max: worst {err['worst']:.4f} m, mean {err['mean']:.4f} m")

# 4. Step a run by hand: state arrays per UAV, with units in their names.
sim = skein.Simulation(scenario)
sim.run_until(20.0)
state = sim.state()
print(f"t = {sim.time_s:.1f} s: altitudes {state['position_m'][:, 2].round(2)} m, "
      f"rotor speeds of UAV 1 {state['rotor_speeds_radps'][0].round(0)} rad/s")

# 5. The environment loop: a hand-written PID policy on the observation's slot
#    error and velocity (not a trained one; what a learner's loop looks like).
import skein.gym  # noqa: E402

env = skein.gym.make("skein/Formation-v0", episode_s=30.0)
obs, info = env.reset(seed=0)
total, integral = 0.0, np.zeros(3)
while True:
    slot_error_m, velocity_mps = obs[0:3].astype(float), obs[3:6].astype(float)
    if info["t_s"] > 5.0:  # integrate once off the ground and near the slot
        integral += slot_error_m * env.unwrapped.action_period_s
    accel_mps2 = -(0.8 * slot_error_m + 1.2 * velocity_mps + 0.15 * integral)
    action = np.clip(accel_mps2 / env.unwrapped.max_accel_mps2, -1, 1)
    obs, reward, terminated, truncated, info = env.step(action)
    total += reward
    if terminated or truncated:
        break
print(f"policy episode: return {total:.1f}, final formation error {info['formation_error_m']:.3f} m")
