"""Runs: the CLI's bytes, stepping equals running, arrays' shapes and units."""

import json
import subprocess

import numpy as np
import pytest

import skein
from conftest import need, scenario_path

PAIR = scenario_path("pair-hover-self.toml")


def test_run_prints_what_skein_run_writes_byte_for_byte(tmp_path, skein_cli):
    r = skein.run(skein.Scenario.load(PAIR), out=tmp_path / "py")
    cli = tmp_path / "cli"
    subprocess.run([skein_cli, "run", str(PAIR), "--out", str(cli), "--quiet"], check=True)
    summary = json.loads((cli / "summary.json").read_text())
    assert r.summary["formation"]["formation_error_ss_max_m"] == summary["formation"]["formation_error_ss_max_m"]
    for f in ("trajectory.csv", "events.csv", "summary.json", "scenario.toml"):
        assert (tmp_path / "py" / f).read_bytes() == (cli / f).read_bytes(), f


def test_the_same_seed_gives_the_same_run_and_another_seed_another():
    s = skein.Scenario.load(PAIR)
    a, b, c = skein.run(s), skein.run(s), skein.run(s, seed=4)
    assert np.array_equal(a.trajectory, b.trajectory)
    assert a.summary == b.summary
    assert c.summary["seed"] == 4
    assert not np.array_equal(a.trajectory["meas_x_m"], c.trajectory["meas_x_m"])


def test_stepping_one_tick_at_a_time_equals_one_run():
    s = skein.Scenario.load(PAIR)
    whole = skein.run(s)
    sim = skein.Simulation(s)
    ticks = 0
    while sim.step(1):
        ticks += 1
    assert ticks == 100_000
    assert sim.is_finished and sim.status == "completed"
    stepped = sim.to_run()
    assert stepped.summary == whole.summary
    assert np.array_equal(stepped.trajectory, whole.trajectory)
    assert np.array_equal(stepped.events, whole.events)


def test_step_n_and_run_until_equal_one_run():
    s = skein.Scenario.load(scenario_path("hover-yaw.toml"))
    whole = skein.run(s)
    sim = skein.Simulation(s)
    assert sim.step(1000) == 1000
    assert sim.time_s == pytest.approx(1000 * sim.dt_s)
    sim.run_until(7.5)
    assert sim.time_s == pytest.approx(7.5)
    rest = sim.run()
    assert rest.summary == whole.summary
    assert np.array_equal(rest.trajectory, whole.trajectory)
    assert sim.step(10) == 0


def test_trajectory_fields_shapes_and_units():
    r = skein.run(skein.Scenario.load(PAIR))
    t = r.trajectory
    assert t.dtype.names == tuple(skein.TRAJECTORY_COLUMNS)
    assert t.dtype["uav"] == np.uint32
    # 100 s at 50 Hz, both ends, two UAVs.
    assert t.shape == (2 * 5001,)
    assert set(t["uav"]) == {1, 2}
    one = r.uav(1)
    assert np.allclose(np.diff(one["t_s"]), 0.02)
    # Hovering at 10 m with offsets of 1.5 m: metres, not millimetres.
    assert one["z_m"][-1] == pytest.approx(10.0, abs=0.1)
    assert one["ref_x_m"][-1] == pytest.approx(-1.5)
    # Rotor speeds of an iris in hover are hundreds of rad/s.
    assert 300 < one["rotor1_radps"][-1] < 1500
    cols = r.trajectory_columns()
    assert set(cols) == set(skein.TRAJECTORY_COLUMNS)
    e = r.events
    assert e.dtype.names[:5] == ("t_s", "sender", "kind", "receivers", "lost")
    assert len(e) == r.summary["formation"]["transmissions_total"]
    assert set(e["kind"]) <= {"trigger", "monitor"}


def test_state_arrays_have_units_in_their_names_and_one_row_per_uav():
    sim = skein.Simulation(skein.Scenario.load(PAIR))
    sim.run_until(30.0)
    st = sim.state()
    assert list(st["uav"]) == [1, 2]
    for name, shape in {
        "position_m": (2, 3),
        "velocity_mps": (2, 3),
        "attitude_rpy_rad": (2, 3),
        "world_from_body_wxyz": (2, 4),
        "body_rates_radps": (2, 3),
        "rotor_speeds_radps": (2, 4),
        "measured_position_m": (2, 3),
        "reference_position_m": (2, 3),
        "accel_cmd_mps2": (2, 3),
        "formation_error_m": (2,),
        "energy_j": (2,),
    }.items():
        assert st[name].shape == shape, name
    assert np.allclose(np.linalg.norm(st["world_from_body_wxyz"], axis=1), 1.0)
    assert np.all(st["formation_error_m"] < 0.1)
    assert np.allclose(st["position_m"][:, 2], 10.0, atol=0.2)
    assert sim.summary()["simulated_s"] == pytest.approx(30.0)


def test_dataframes(tmp_path):
    pd = need("pandas", "pandas")
    r = skein.run(skein.Scenario.load(scenario_path("hover-yaw.toml")))
    df = r.to_pandas()
    assert list(df.columns) == skein.TRAJECTORY_COLUMNS
    assert len(df) == len(r.trajectory)
    assert isinstance(df, pd.DataFrame)


def test_plot_writes_the_figures_and_the_report(tmp_path):
    r = skein.run(skein.Scenario.load(scenario_path("hover-yaw.toml")))
    report = r.plot(tmp_path / "run")
    assert report.exists()
    assert (tmp_path / "run" / "trajectory.csv").exists()
    assert any((tmp_path / "run" / "figures").iterdir())


def test_help_shows_units():
    doc = skein.run.__doc__
    for unit in ("t_s", "x_m", "vx_mps", "roll_rad", "rotor1_radps"):
        assert unit in doc


def test_a_policy_command_is_refused_for_an_unknown_uav_or_nan():
    sim = skein.Simulation(skein.Scenario.load(PAIR))
    with pytest.raises(ValueError, match="no UAV 7"):
        sim.set_policy_command(7, [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match="finite"):
        sim.set_policy_command(1, [float("nan"), 0.0, 0.0])
