"""Laws written in Python (skein.Controller): flown by run, Simulation, sweep
and compare; given only what one UAV has; their messages through the network."""

import math

import pytest

import skein
from conftest import scenario_path

PAIR = scenario_path("pair-hover-self.toml")


def short():
    """The pair hover, 50 s (its steady state from 40 s)."""
    return skein.Scenario.load(PAIR).with_({"duration_s": 50.0})


class Consensus(skein.Controller):
    """Second-order consensus on each UAV's slot error, sent every step."""

    def __init__(self, setup, params):
        super().__init__(setup, params)
        self.k_p = params.get("k_p_per_s2", 1.5)
        self.k_v = params.get("k_v_per_s", 4.0)
        self.b = setup["leader_gain"]
        self.heard = {j: None for j in setup["in_neighbours"]}
        self.received = 0

    def receive(self, msg):
        assert msg.sender in self.heard and len(msg.data) == 6
        self.heard[msg.sender] = msg.data
        self.received += 1

    def step(self, obs):
        e = [p - s for p, s in zip(obs.position_estimate_m, obs.slot_position_m)]
        ed = [v - s for v, s in zip(obs.velocity_estimate_mps, obs.slot_velocity_mps)]
        zp, zv, w = [self.b * x for x in e], [self.b * x for x in ed], self.b
        for m in self.heard.values():
            if m is not None:
                zp = [z + a - b for z, a, b in zip(zp, e, m[0:3])]
                zv = [z + a - b for z, a, b in zip(zv, ed, m[3:6])]
                w += 1.0
        if w == 0.0:  # nobody heard yet and no leader gain: fly to the slot
            zp, zv, w = e, ed, 1.0
        u = tuple(
            a - self.k_p * p / w - self.k_v * v / w - d
            for a, p, v, d in zip(obs.leader_accel_ahead_mps2, zp, zv, obs.disturbance_estimate_mps2)
        )
        return u, e + ed


def test_a_python_consensus_law_holds_the_pair_hover():
    r = skein.run(PAIR, controller=Consensus)
    f = r.summary["formation"]
    assert r.summary["status"] == "completed"
    # docs/controllers.md: 0.013 m (the same law in Rust gives the same).
    assert f["formation_error_ss_max_m"] < 0.03, f
    assert f["trigger"] == "own"
    assert abs(f["transmissions_per_uav_per_s"] - 1000.0) < 1.0
    # Its messages are 62 + 48 bytes on the air.
    tx = r.summary["uavs"][0]["energy_radio_tx_j"]
    sent = int((r.events["sender"] == 1).sum())
    assert math.isclose(tx, sent * (1.9e-6 * 110 + 266e-6), rel_tol=1e-9)


def test_the_observation_holds_only_what_the_uav_has():
    fields = {n for n in dir(skein.Observation) if not n.startswith("_")}
    assert fields == {
        "uav_id", "t_s", "dt_s", "measured_position_m", "position_estimate_m",
        "velocity_estimate_mps", "disturbance_estimate_mps2", "slot_position_m",
        "slot_velocity_mps", "slot_accel_mps2", "leader_position_m", "leader_velocity_mps",
        "leader_accel_mps2", "leader_accel_ahead_mps2", "landing_spot_m",
    }


def test_messages_go_through_the_network_model_and_a_dos_window_stops_them():
    s = short().with_({
        "network.loss": 0.3,
        "attack.kind": "windows",
        "attack.windows_s": [[20.0, 30.0]],
    })
    r = skein.run(s, controller=Consensus)
    ev = r.events
    outside = (ev["t_s"] < 20.0) | (ev["t_s"] >= 30.0)
    n = int(outside.sum())
    lost = float((ev["n_lost"][outside] > 0).sum()) / n
    assert abs(lost - 0.3) < 4.5 * math.sqrt(0.3 * 0.7 / n), lost
    inside = ~outside
    assert inside.sum() > 10_000 and (ev["n_receivers"][inside] == 0).all()


def test_simulation_sweep_and_compare_fly_a_python_law(tmp_path):
    skein.register("consensus-test", Consensus)
    sim = skein.Simulation(short(), controller="consensus-test")
    sim.run_until(5.0)
    assert sim.status is None and sim.time_s >= 5.0
    agg = skein.sweep(short(), seeds=2, controller="consensus-test", vary={"params.k_p_per_s2": [1.0, 1.5]})
    assert len(agg["groups"]) == 2
    rows = skein.compare(short(), ["self", "consensus-test", "leader-follower"])
    assert [r["controller"] for r in rows] == ["self", "consensus-test", "leader-follower"]
    assert all(r["status"] == "completed" and r["formation_error_ss_max_m"] < 0.03 for r in rows), rows


class Raises(Consensus):
    def step(self, obs):
        if obs.t_s > 1.0:
            raise RuntimeError("boom")
        return super().step(obs)


def test_a_law_that_raises_ends_the_run_naming_the_uav():
    r = skein.run(short(), controller=Raises)
    assert r.summary["status"] == "law_failed"
    detail = r.summary["status_detail"]
    assert detail.startswith("UAV 1's law failed at t = 1.001 s: step: RuntimeError: boom"), detail


class BadParams(Consensus):
    @classmethod
    def check_params(cls, params):
        if not isinstance(params.get("k_p_per_s2", 1.0), float):
            raise TypeError("k_p_per_s2 must be a number")


def test_bad_parameters_name_the_field():
    with pytest.raises(skein.ScenarioError, match="controller.params"):
        skein.run(PAIR, controller=BadParams, params={"k_p_per_s2": "fast"})


def test_compare_flies_the_model_rule_on_a_file_written_for_the_held_rules():
    """``self-model`` on the pair hover as it is (ξ1 0.2, the short dwell; the
    model files' settings are not asked for): a tenth of periodic's messages
    (measured 10.1 per UAV per second over the 50 s, take-off included, against
    100), the file's accuracy (measured 0.013 m)."""
    model, periodic = skein.compare(short(), ["self-model", "periodic"])
    assert model["controller"] == "self-model" and model["status"] == "completed"
    assert model["messages_per_uav_per_s"] < 0.15 * periodic["messages_per_uav_per_s"], model
    assert model["formation_error_ss_max_m"] < 0.03, model
