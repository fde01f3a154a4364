"""Shared fixtures: the repository's scenarios and the `skein` command line."""

import os
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENARIOS = ROOT / "scenarios"


def strict() -> bool:
    """True in CI (`CI` or `SKEIN_STRICT` set, as .ci/run and CI services set them):
    there a test whose prerequisite is missing fails instead of skipping."""
    return any(os.environ.get(v, "").strip() not in ("", "0", "false", "FALSE") for v in ("CI", "SKEIN_STRICT"))


def need(module: str, extra: str = "test"):
    """`module` imported, or the test skipped with what to install; in CI (strict())
    a missing module is an ImportError, never a skip."""
    if strict():
        import importlib

        return importlib.import_module(module)
    return pytest.importorskip(module, reason=f"SKIPPED: no {module} (pip install './python[{extra}]')")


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
    message = "no skein binary (build it with cargo build -p skein-cli, or set SKEIN_CLI)"
    if strict():
        pytest.fail(message)
    pytest.skip(f"SKIPPED: {message}")
