"""design, sweep and vehicles: the command line's documents."""

import json
import subprocess

import pytest

import skein
from conftest import scenario_path

PAIR = scenario_path("pair-hover-self.toml")


def test_design_is_skein_design(skein_cli):
    d = skein.design(PAIR)
    out = subprocess.run([skein_cli, "design", str(PAIR)], check=True, capture_output=True, text=True)
    assert d == json.loads(out.stdout)
    assert d["uavs"] == [1, 2]
    assert len(d["K1"]) == 3 and len(d["P"]) == 6
    assert d["gain_condition_holds"] is True
    assert d["refused"] is None


def test_design_without_a_formation_controller_names_the_field():
    with pytest.raises(skein.ScenarioError):
        skein.design(scenario_path("hover-yaw.toml"))


def test_a_twenty_seed_sweep_over_eta1_is_skein_sweep(tmp_path, skein_cli):
    s = skein.Scenario.load(PAIR).with_(duration_s=50.0, **{"sim.settle_s": 30.0})
    agg = skein.sweep(s, seeds=20, vary={"eta1": [1.5, 2.5]}, out=tmp_path / "c")
    assert agg["runs"] == 40
    assert agg["completed"] == 40
    rows = (tmp_path / "c" / "runs.csv").read_text().splitlines()
    assert len(rows) == 41
    # The same campaign again gives the same document (seeded, deterministic).
    assert skein.sweep(s, seeds=20, vary={"eta1": (1.5, 2.5, 2)}) == agg
    # And the command line's campaign on the same file writes the same bytes.
    (tmp_path / "s.toml").write_text(s.to_toml())
    subprocess.run(
        [skein_cli, "sweep", str(tmp_path / "s.toml"), "--seeds", "20", "--vary", "eta1=1.5:2.5:2",
         "--out", str(tmp_path / "cli"), "--quiet"],
        check=True, capture_output=True,
    )
    for f in ("runs.csv", "aggregate.json", "aggregate.csv"):
        assert (tmp_path / "c" / f).read_bytes() == (tmp_path / "cli" / f).read_bytes(), f


def test_sweep_refuses_an_unknown_parameter_by_listing_the_known():
    with pytest.raises(ValueError, match="known: .*eta1"):
        skein.sweep(PAIR, seeds=1, vary={"eta_one": [1.0]})
    assert "mass_scale" in skein.vary_names()


def test_vehicles_lists_every_preset_with_sources(skein_cli):
    v = skein.vehicles()
    names = [p["name"] for p in v]
    out = subprocess.run([skein_cli, "vehicles"], check=True, capture_output=True, text=True).stdout
    for n in names:
        assert f"{n} — " in out
    iris = next(p for p in v if p["name"] == "iris")
    # What the iris can give (skein_vehicle::envelope): m g tan 35° / K1 = 40.1 m/s.
    assert abs(iris["envelope"]["max_airspeed_mps"] - 40.14) < 0.01
    mass = next(c for c in iris["constants"] if c["field"] == "mass_kg")
    assert mass["value"] > 0 and mass["unit"] and mass["source"]
