"""Loading, errors that name the field, dicts and overrides."""

import pytest

import skein
from conftest import scenario_path


def test_load_gives_the_file_name_seed_and_uavs():
    s = skein.Scenario.load(scenario_path("pair-hover-self.toml"))
    assert s.name == "pair-hover-self"
    assert s.seed == 3
    assert s.uav_ids == [1, 2]
    assert s.plant_rate_hz == 1000
    assert s.duration_s == 100.0


def test_a_missing_file_names_the_path():
    with pytest.raises(skein.ScenarioError, match="no-such.toml: cannot read"):
        skein.Scenario.load("no-such.toml")


def test_a_bad_value_names_the_file_and_the_field():
    text = scenario_path("pair-hover-self.toml").read_text().replace(
        "mass_scale = 1.05", "mass_scale = -1.0"
    )
    with pytest.raises(skein.ScenarioError) as e:
        skein.Scenario.from_toml(text, origin="mine.toml")
    assert "mine.toml" in str(e.value)
    assert e.value.field == "disturbance.mass_scale"
    assert "disturbance.mass_scale" in str(e.value)


def test_a_missing_schema_says_how_to_fix_it():
    with pytest.raises(skein.ScenarioError) as e:
        skein.Scenario.from_toml('name = "x"\nduration_s = 1.0\n')
    assert e.value.field == "schema"
    assert "schema = 1" in str(e.value)


def test_an_unknown_key_is_refused_by_name():
    text = scenario_path("hover-yaw.toml").read_text() + "\n[controller]\neta_one = 3.0\n"
    with pytest.raises(skein.ScenarioError, match="eta_one"):
        skein.Scenario.from_toml(text)


def test_a_disconnected_graph_is_refused():
    s = skein.Scenario.load(scenario_path("pair-hover-self.toml"))
    with pytest.raises(skein.ScenarioError) as e:
        skein.run(s.with_({"network.links": []}))
    assert "network" in str(e.value) or "leader" in str(e.value)


def test_to_dict_and_from_dict_round_trip():
    s = skein.Scenario.load(scenario_path("pair-hover-self.toml"))
    d = s.to_dict()
    assert d["controller"]["eta1"] == 2.0
    assert d["uav"][1]["offset_m"] == [-1.5, -1.5, 0.0]
    again = skein.Scenario.from_dict(d)
    assert skein.run(again).summary == skein.run(s).summary


def test_overrides_set_dotted_and_indexed_keys():
    s = skein.Scenario.load(scenario_path("pair-hover-self.toml"))
    t = s.with_(**{"controller.eta1": 3.0, "disturbance.mass_scale": 0.9})
    assert t.to_dict()["controller"]["eta1"] == 3.0
    assert t.to_dict()["disturbance"]["mass_scale"] == 0.9
    u = s.with_({"disturbance.wind_mps[1]": 2.0, "uav[1].offset_m": [-2.0, -2.0, 0.0]}, seed=9)
    d = u.to_dict()
    assert d["disturbance"]["wind_mps"] == [1.0, 2.0, 0.0]
    assert d["uav"][1]["offset_m"] == [-2.0, -2.0, 0.0]
    assert u.seed == 9
    # The original is untouched.
    assert s.to_dict()["controller"]["eta1"] == 2.0


def test_an_override_that_breaks_validation_names_the_field():
    s = skein.Scenario.load(scenario_path("pair-hover-self.toml"))
    with pytest.raises(skein.ScenarioError) as e:
        s.with_({"network.loss": 1.5})
    assert e.value.field == "network.loss"


def test_an_override_through_a_non_table_is_refused():
    s = skein.Scenario.load(scenario_path("pair-hover-self.toml"))
    with pytest.raises(skein.ScenarioError, match="not a table"):
        s.with_({"seed.x": 1})
    with pytest.raises(skein.ScenarioError, match="out of range"):
        s.with_({"uav[5].id": 1})


def test_bad_overrides_get_the_field_errors_a_file_would():
    # Named by the field, never by a line and column of a document the user never wrote.
    s = skein.Scenario.load(scenario_path("pair-hover-self.toml"))
    for value, shown in ((float("nan"), "NaN"), (float("inf"), "inf")):
        with pytest.raises(skein.ScenarioError) as e:
            s.with_({"disturbance.mass_scale": value})
        assert e.value.field == "disturbance.mass_scale"
        assert f"must be a finite number, got {shown}" in str(e.value)
    with pytest.raises(skein.ScenarioError) as e:
        s.with_({"controller.eta1": "fast"})
    assert e.value.field == "controller.eta1"
    assert 'expected a number, got "fast"' in str(e.value)
    with pytest.raises(skein.ScenarioError) as e:
        s.with_({"controller.etaa1": 3.0})
    assert e.value.field == "controller.etaa1"
    assert "did you mean `eta1`?" in str(e.value)
    for bad in (e.value,):
        assert "line" not in str(bad) and "column" not in str(bad), str(bad)
