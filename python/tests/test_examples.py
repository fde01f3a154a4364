"""The examples docs/python.md is written from run, and say what they should."""

import json
import subprocess
import sys

import pytest

from conftest import ROOT, need


def test_the_walkthrough_runs_and_its_policy_reaches_the_slot(tmp_path):
    need("matplotlib", "plot")
    out = subprocess.run(
        [sys.executable, str(ROOT / "python/examples/walkthrough.py"), str(tmp_path)],
        check=True, capture_output=True, text=True,
    ).stdout
    assert (tmp_path / "formation_error.png").stat().st_size > 10_000
    assert out.count("8/8 completed") == 3
    final = float(out.rsplit("final formation error", 1)[1].split()[0])
    # docs/python.md: 0.012 m; the bound is within 3x of it.
    assert final < 0.035, out


def test_the_overhead_script_measures_every_way(skein_cli):
    out = subprocess.run(
        [sys.executable, str(ROOT / "python/examples/overhead.py"), "--repeats", "1", "--json",
         "--cli", skein_cli, "--scenario", str(ROOT / "scenarios/hover-yaw.toml")],
        check=True, capture_output=True, text=True,
    ).stdout
    doc = json.loads(out)
    assert doc["agent_steps"] == 20_001
    assert len(doc["rows"]) == 5
    assert all(r["agent_steps_per_s"] > 0 for r in doc["rows"])
