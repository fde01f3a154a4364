"""Shared fixtures: the repository's scenarios and the `skein` command line."""

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


def scenario_path(name: str) -> Path:
    return SCENARIOS / name


@pytest.fixture
def scenarios() -> Path:
    return SCENARIOS


@pytest.fixture(scope="session")
def skein_cli() -> str:
    """The `skein` binary: $SKEIN_CLI, else target/{release,debug}/skein, else PATH.
    .ci/run sets SKEIN_CLI, so CI never skips."""
    env = os.environ.get("SKEIN_CLI")
    if env:
        return env
    for profile in ("release", "debug"):
        p = ROOT / "target" / profile / "skein"
        if p.exists():
            return str(p)
    found = shutil.which("skein")
    if found:
        return found
    pytest.skip("SKIPPED: no skein binary (build it with cargo build -p skein-cli, or set SKEIN_CLI)")
