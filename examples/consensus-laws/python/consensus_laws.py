"""The two consensus laws of ``examples/consensus-laws`` written in Python, line
for line the Rust ones (src/consensus.rs, src/event.rs), through
``skein.Controller`` (docs/controllers.md). The same scenario and seed give the
same summary as the Rust laws.

    import skein, consensus_laws
    skein.register("consensus2-py", consensus_laws.Consensus2)
    skein.run("scenarios/pair-hover-self.toml", controller="consensus2-py")
"""

import math

import skein

CONSENSUS_DEFAULTS = {
    "k_p_per_s2": 1.5,
    "k_v_per_s": 4.0,
    "stale_after_s": 0.5,
    "disturbance_compensation": True,
}
EVENT_DEFAULTS = dict(
    CONSENSUS_DEFAULTS,
    c0_m=0.01,
    c1_m=0.1,
    alpha_per_s=0.5,
    sigma=0.1,
    velocity_weight_s=0.5,
    min_interval_s=0.05,
    max_interval_s=0.25,
)


def _sub(a, b):
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def _norm(a):
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def _read(params, defaults):
    unknown = set(params) - set(defaults)
    if unknown:
        raise ValueError(f"unknown parameter(s) {sorted(unknown)}; known: {sorted(defaults)}")
    p = dict(defaults, **params)
    for name in ("k_p_per_s2", "k_v_per_s", "stale_after_s"):
        if not (math.isfinite(p[name]) and p[name] > 0.0):
            raise ValueError(f"{name} must be a positive number, got {p[name]}")
    return p


class Consensus2(skein.Controller):
    """Leader-following second-order consensus, broadcasting every step."""

    defaults = CONSENSUS_DEFAULTS

    def __init__(self, setup, params):
        super().__init__(setup, params)
        self.p = _read(params, self.defaults)
        self.leader_gain = setup["leader_gain"]
        self.heard = {j: None for j in setup["in_neighbours"]}
        self.max_h = setup["max_horizontal_accel_mps2"]
        self.max_v = setup["max_vertical_accel_mps2"]

    @classmethod
    def check_params(cls, params):
        _read(params, cls.defaults)

    def receive(self, msg):
        if msg.sender in self.heard:
            old = self.heard[msg.sender]
            if old is None or msg.stamp_s >= old[0]:
                self.heard[msg.sender] = (msg.stamp_s, tuple(msg.data[0:3]), tuple(msg.data[3:6]))

    @staticmethod
    def own_error(obs):
        return (_sub(obs.position_estimate_m, obs.slot_position_m),
                _sub(obs.velocity_estimate_mps, obs.slot_velocity_mps))

    def consensus_error(self, t_s, e, ed):
        b = self.leader_gain
        zp = [b * e[0], b * e[1], b * e[2]]
        zv = [b * ed[0], b * ed[1], b * ed[2]]
        w = b
        for h in self.heard.values():
            if h is None:
                continue
            stamp, me, med = h
            age = max(t_s - stamp, 0.0)
            if age > self.p["stale_after_s"]:
                continue
            for k in range(3):
                zp[k] += e[k] - (me[k] + med[k] * age)
                zv[k] += ed[k] - med[k]
            w += 1.0
        if w <= 0.0:
            return e, ed
        return (zp[0] / w, zp[1] / w, zp[2] / w), (zv[0] / w, zv[1] / w, zv[2] / w)

    def command(self, obs, e, ed):
        zp, zv = self.consensus_error(obs.t_s, e, ed)
        kp, kv = self.p["k_p_per_s2"], self.p["k_v_per_s"]
        a = obs.leader_accel_ahead_mps2
        u = [a[k] - kp * zp[k] - kv * zv[k] for k in range(3)]
        if self.p["disturbance_compensation"]:
            d = obs.disturbance_estimate_mps2
            u = [u[k] - d[k] for k in range(3)]
        h = math.sqrt(u[0] * u[0] + u[1] * u[1])
        if h > self.max_h:
            s = self.max_h / h
            u[0] *= s
            u[1] *= s
        u[2] = min(max(u[2], -self.max_v), self.max_v)
        return tuple(u)

    def step(self, obs):
        e, ed = self.own_error(obs)
        return self.command(obs, e, ed), e + ed


class EventConsensus2(Consensus2):
    """The same law, broadcasting on a state-dependent event."""

    defaults = EVENT_DEFAULTS

    def __init__(self, setup, params):
        super().__init__(setup, params)
        p = self.p
        if not (p["max_interval_s"] > p["min_interval_s"] and p["max_interval_s"] < p["stale_after_s"]):
            raise ValueError("max_interval_s must lie between min_interval_s and stale_after_s")
        self.last = None

    def due(self, t_s, e, ed):
        if self.last is None:
            return True
        t_k, se, sed = self.last
        since = t_s - t_k
        p = self.p
        if since < p["min_interval_s"] - 1e-9:
            return False
        if since >= p["max_interval_s"] - 1e-9:
            return True
        predicted = tuple(se[k] + sed[k] * since for k in range(3))
        drift = _norm(_sub(e, predicted)) + p["velocity_weight_s"] * _norm(_sub(ed, sed))
        zp, _ = self.consensus_error(t_s, e, ed)
        return drift > p["c0_m"] + p["c1_m"] * math.exp(-p["alpha_per_s"] * t_s) + p["sigma"] * _norm(zp)

    def step(self, obs):
        e, ed = self.own_error(obs)
        u = self.command(obs, e, ed)
        if self.due(obs.t_s, e, ed):
            self.last = (obs.t_s, e, ed)
            return u, e + ed
        return u
