"""Learning environments on Skein's engine: a Gymnasium single-agent environment
(one UAV flown by the policy, the others by the scenario's controller) and a
PettingZoo ``ParallelEnv`` (every UAV an agent).

What an agent sees and does (docs/python.md, "Environments"):

* **Action**: a world-frame acceleration command (ENU, gravity excluded), scaled
  to [-1, 1] by ``max_accel_mps2``; it goes through the vehicle's own inner loops
  (attitude, rates, mixer, motors), exactly where the formation law's command goes.
  It is held for ``action_period_s`` (default 0.02 s, a 50 Hz policy).
* **Observation** (float32): the UAV's own measured state, then what it last
  received from each in-neighbour, as the paper's agent sees it:

  - ``[0:3]`` measured position minus its slot (m); ``[3:6]`` velocity (m/s, the
    navigation solution); ``[6:9]`` roll, pitch, yaw (rad); ``[9:12]`` body rates
    (rad/s);
  - per in-neighbour, 8 values: the neighbour's broadcast δ̂ (its estimated
    formation error, position m then velocity m/s), the message's age (s), and 1
    if a message has arrived (all 0 before the first).

  The formation layer keeps running under the policy: the UAV's observer,
  trigger and messages go on as in the scenario (its observer takes the
  policy's difference for a disturbance), so the neighbours' messages are the
  real network's, with its latency, loss and attacks.
* **Reward** per step: ``-(e + 0.01·|a|²)`` with ``e`` the true formation error
  (m, ‖p_i − p_0 − q_i‖) and ``a`` the normalised action; ``-100`` once more when
  the run ends in a crash, collision or divergence (``terminated``).
  ``truncated`` when the episode time (``episode_s``, default the scenario's
  duration) is over.

Ids: ``skein/Hover-v0`` (hover-yaw.toml: one UAV to its hover point),
``skein/Formation-v0`` (pair-hover-self.toml: the policy flies UAV 2, the
formation law UAV 1). ``gymnasium.make("skein.gym:skein/Hover-v0")`` imports
this module itself.
"""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Tuple, Union

import numpy as np

import skein

try:
    import gymnasium
    from gymnasium import spaces
except ImportError as e:  # pragma: no cover - depends on the environment
    raise ImportError("skein.gym needs gymnasium: pip install 'skein[gym]'") from e

OWN_OBS = 12
PER_NEIGHBOUR_OBS = 8
CRASH_REWARD = -100.0
ACTION_COST = 0.01

ScenarioLike = Union[str, "skein.Scenario"]


def _scenario(s: ScenarioLike) -> "skein.Scenario":
    if isinstance(s, skein.Scenario):
        return s
    try:
        return skein.bundled_scenario(s)
    except ValueError:
        return skein.Scenario.load(s)


class _Flight:
    """What both environments share: the simulation, observations, rewards, frames."""

    def __init__(self, scenario: ScenarioLike, policy_uavs: Optional[List[int]],
                 action_period_s: float, max_accel_mps2: float, episode_s: Optional[float]):
        self.scenario = _scenario(scenario)
        ids = self.scenario.uav_ids
        self.policy_uavs = list(ids if policy_uavs is None else policy_uavs)
        for u in self.policy_uavs:
            if u not in ids:
                raise ValueError(f"no UAV {u} in scenario {self.scenario.name!r} (UAVs {ids})")
        ticks = action_period_s * self.scenario.plant_rate_hz
        if ticks < 1 or abs(ticks - round(ticks)) > 1e-9:
            raise ValueError(
                f"action_period_s = {action_period_s} s must be a whole number of plant ticks "
                f"(1/{self.scenario.plant_rate_hz} s)"
            )
        self.ticks_per_action = int(round(ticks))
        self.action_period_s = action_period_s
        self.max_accel_mps2 = float(max_accel_mps2)
        self.episode_s = float(episode_s if episode_s is not None else self.scenario.duration_s)
        # Neighbour lists come from the scenario's graph (fixed per scenario).
        probe = skein.Simulation(self.scenario)
        self.sources = {u: probe.sources(u) for u in self.policy_uavs}
        self.sim: Optional[skein.Simulation] = None
        self.ended_badly = False

    def obs_space(self, uav: int) -> "spaces.Box":
        n = OWN_OBS + PER_NEIGHBOUR_OBS * len(self.sources[uav])
        return spaces.Box(-np.inf, np.inf, shape=(n,), dtype=np.float32)

    def reset(self, seed: int) -> None:
        self.sim = skein.Simulation(self.scenario, seed=seed)
        self.ended_badly = False
        self.state = self.sim.state()

    def act(self, uav: int, action: np.ndarray) -> np.ndarray:
        a = np.clip(np.asarray(action, dtype=np.float64).reshape(3), -1.0, 1.0)
        self.sim.set_policy_command(uav, a * self.max_accel_mps2)
        return a

    def advance(self) -> None:
        self.sim.step(self.ticks_per_action)
        self.state = self.sim.state()
        if self.sim.is_finished and self.sim.status != "completed":
            self.ended_badly = True

    def _row(self, uav: int) -> int:
        return int(np.flatnonzero(self.state["uav"] == uav)[0])

    def observe(self, uav: int) -> np.ndarray:
        s, k = self.state, self._row(uav)
        own = np.concatenate(
            [
                s["measured_position_m"][k] - s["reference_position_m"][k],
                s["velocity_mps"][k],
                s["attitude_rpy_rad"][k],
                s["body_rates_radps"][k],
            ]
        )
        got = {int(m[0]): m for m in self.sim.latest_received(uav)}
        parts = [own]
        t = self.sim.time_s
        for j in self.sources[uav]:
            m = got.get(j)
            if m is None:
                parts.append(np.zeros(PER_NEIGHBOUR_OBS))
            else:
                parts.append(np.concatenate([m[3:9], [t - m[1], 1.0]]))
        return np.nan_to_num(np.concatenate(parts)).astype(np.float32)

    def reward(self, uav: int, action: np.ndarray) -> float:
        e = float(self.state["formation_error_m"][self._row(uav)])
        r = -(e + ACTION_COST * float(np.dot(action, action)))
        return r + (CRASH_REWARD if self.ended_badly else 0.0)

    def done(self) -> Tuple[bool, bool]:
        """(terminated, truncated)."""
        if self.ended_badly:
            return True, False
        return False, self.sim.is_finished or self.sim.time_s >= self.episode_s - 1e-9

    def info(self, uav: int) -> Dict[str, Any]:
        return {
            "t_s": self.sim.time_s,
            "formation_error_m": float(self.state["formation_error_m"][self._row(uav)]),
            "status": self.sim.status,
        }

    def frame(self, width: int = 320, height: int = 240, span_m: float = 12.0) -> np.ndarray:
        """A top view (x east to the right, y north up) centred on the slots: slots
        as grey squares, UAVs as discs (red: flown by the policy), altitude as the
        bar at each UAV's left."""
        img = np.full((height, width, 3), 255, dtype=np.uint8)
        s = self.state
        centre = s["reference_position_m"][:, :2].mean(axis=0)
        scale = min(width, height) / span_m

        def px(p):
            x = int(round(width / 2 + (p[0] - centre[0]) * scale))
            y = int(round(height / 2 - (p[1] - centre[1]) * scale))
            return x, y

        yy, xx = np.mgrid[0:height, 0:width]
        for k, uav in enumerate(s["uav"]):
            rx, ry = px(s["reference_position_m"][k])
            img[max(ry - 4, 0):max(ry + 5, 0), max(rx - 4, 0):max(rx + 5, 0)] = (170, 170, 170)
            x, y = px(s["position_m"][k])
            colour = (220, 40, 40) if int(uav) in self.policy_uavs else (40, 90, 220)
            img[(xx - x) ** 2 + (yy - y) ** 2 <= 25] = colour
            z = float(np.clip(s["position_m"][k][2], 0.0, 20.0))
            bar = int(z / 20.0 * 30)
            if 0 <= x - 9 < width:
                img[max(y + 15 - bar, 0):max(y + 15, 0), max(x - 9, 0):max(x - 7, 0)] = (0, 0, 0)
        return img


class FormationEnv(gymnasium.Env):
    """One UAV flown by the policy, the others by the scenario's controller.

    Parameters: ``scenario`` (a :class:`skein.Scenario`, a bundled name or a file
    path; default ``pair-hover-self``), ``uav`` (the UAV the policy flies; default
    the last), ``action_period_s`` (0.02), ``max_accel_mps2`` (4.0), ``episode_s``
    (default the scenario's duration), ``render_mode`` (``"rgb_array"`` or None).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 25}

    def __init__(self, scenario: ScenarioLike = "pair-hover-self", uav: Optional[int] = None,
                 action_period_s: float = 0.02, max_accel_mps2: float = 4.0,
                 episode_s: Optional[float] = None, render_mode: Optional[str] = None):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r}: one of {self.metadata['render_modes']}")
        s = _scenario(scenario)
        self.uav = s.uav_ids[-1] if uav is None else int(uav)
        self._flight = _Flight(s, [self.uav], action_period_s, max_accel_mps2, episode_s)
        #: Seconds each action is held; m/s² of acceleration an action of 1 asks for.
        self.action_period_s, self.max_accel_mps2 = action_period_s, float(max_accel_mps2)
        self.render_mode = render_mode
        self.observation_space = self._flight.obs_space(self.uav)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32)

    def reset(self, *, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
        super().reset(seed=seed)
        run_seed = int(self.np_random.integers(0, 2**32 - 1))
        self._flight.reset(run_seed)
        return self._flight.observe(self.uav), self._flight.info(self.uav)

    def step(self, action):
        f = self._flight
        a = f.act(self.uav, action)
        f.advance()
        terminated, truncated = f.done()
        return f.observe(self.uav), f.reward(self.uav, a), terminated, truncated, f.info(self.uav)

    def render(self):
        if self.render_mode == "rgb_array":
            return self._flight.frame()
        return None

    @property
    def simulation(self) -> "skein.Simulation":
        """The running simulation (its trajectory, summary, state)."""
        return self._flight.sim


try:
    from pettingzoo import ParallelEnv
except ImportError:  # pragma: no cover - depends on the environment
    ParallelEnv = None


if ParallelEnv is not None:

    class FormationParallelEnv(ParallelEnv):
        """Every UAV an agent (``"uav<ID>"``), all stepping together; parameters as
        :class:`FormationEnv` (without ``uav``; ``uavs`` picks a subset, the rest
        flown by the scenario's controller)."""

        metadata = {"render_modes": ["rgb_array"], "name": "skein_formation_v0", "render_fps": 25}

        def __init__(self, scenario: ScenarioLike = "pair-hover-self", uavs: Optional[List[int]] = None,
                     action_period_s: float = 0.02, max_accel_mps2: float = 4.0,
                     episode_s: Optional[float] = None, render_mode: Optional[str] = None):
            self._flight = _Flight(scenario, uavs, action_period_s, max_accel_mps2, episode_s)
            self.action_period_s, self.max_accel_mps2 = action_period_s, float(max_accel_mps2)
            self.render_mode = render_mode
            self._ids = {f"uav{u}": u for u in self._flight.policy_uavs}
            self.possible_agents = list(self._ids)
            self.agents: List[str] = []
            self._obs = {a: self._flight.obs_space(u) for a, u in self._ids.items()}
            self._act = {a: spaces.Box(-1.0, 1.0, shape=(3,), dtype=np.float32) for a in self._ids}
            self._rng = np.random.default_rng()

        def observation_space(self, agent: str):
            return self._obs[agent]

        def action_space(self, agent: str):
            return self._act[agent]

        def reset(self, seed: Optional[int] = None, options: Optional[Dict[str, Any]] = None):
            if seed is not None:
                self._rng = np.random.default_rng(seed)
            self._flight.reset(int(self._rng.integers(0, 2**32 - 1)))
            self.agents = list(self.possible_agents)
            f = self._flight
            return ({a: f.observe(self._ids[a]) for a in self.agents},
                    {a: f.info(self._ids[a]) for a in self.agents})

        def step(self, actions: Dict[str, Any]):
            f = self._flight
            applied = {a: f.act(self._ids[a], actions[a]) for a in self.agents if a in actions}
            f.advance()
            terminated, truncated = f.done()
            obs = {a: f.observe(self._ids[a]) for a in self.agents}
            rewards = {a: f.reward(self._ids[a], applied.get(a, np.zeros(3))) for a in self.agents}
            terms = {a: terminated for a in self.agents}
            truncs = {a: truncated for a in self.agents}
            infos = {a: f.info(self._ids[a]) for a in self.agents}
            if terminated or truncated:
                self.agents = []
            return obs, rewards, terms, truncs, infos

        def render(self):
            if self.render_mode == "rgb_array":
                return self._flight.frame()
            return None

        def close(self):
            pass

        @property
        def simulation(self) -> "skein.Simulation":
            return self._flight.sim


def parallel_env(**kwargs: Any) -> "FormationParallelEnv":
    """The PettingZoo environment (``skein.gym.parallel_env(scenario="ring5-hover-self")``)."""
    if ParallelEnv is None:
        raise ImportError("skein.gym.parallel_env needs pettingzoo: pip install 'skein[gym]'")
    return FormationParallelEnv(**kwargs)


ENV_IDS = {
    "skein/Hover-v0": {"scenario": "hover-yaw", "uav": 1},
    "skein/Formation-v0": {"scenario": "pair-hover-self", "uav": 2},
}

for _id, _kw in ENV_IDS.items():
    if _id not in gymnasium.registry:
        gymnasium.register(id=_id, entry_point="skein.gym:FormationEnv", kwargs=_kw)


def make(env_id: str = "skein/Hover-v0", **kwargs: Any) -> "gymnasium.Env":
    """``gymnasium.make`` for Skein's ids (``skein/Hover-v0``, ``skein/Formation-v0``)."""
    return gymnasium.make(env_id, **kwargs)
