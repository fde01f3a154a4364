"""Skein from Python: cooperative formation flight of UAVs with distributed
self-triggered control (the Rust toolkit's simulator, driven from a notebook).

Units are in the names, as everywhere in Skein: ``t_s`` seconds, ``x_m`` metres,
``vx_mps`` metres per second, ``roll_rad`` radians, ``rotor1_radps`` radians per
second, ``energy_j`` joules. The world frame is ENU (x east, y north, z up), the
body frame FLU.

    >>> import skein
    >>> s = skein.Scenario.load("scenarios/pair-hover-self.toml")
    >>> r = skein.run(s)
    >>> r.summary["formation"]["formation_error_ss_max_m"]

Everything here is a thin wrapper over the extension module ``skein._skein``,
which runs the same engine as the ``skein`` command line.
"""

from __future__ import annotations

import copy
import json
import os
import re
import tempfile
from pathlib import Path
from typing import Any, Dict, Iterable, List, Mapping, Optional, Sequence, Union

import numpy as np

from . import _skein
from ._skein import ScenarioError
from .controllers import Controller, Message, Observation, law_names, register
from . import controllers as _controllers

__version__ = _skein.__version__

__all__ = [
    "Scenario",
    "ScenarioError",
    "Run",
    "Simulation",
    "run",
    "design",
    "sweep",
    "vehicles",
    "vary_names",
    "compare",
    "Controller",
    "Observation",
    "Message",
    "register",
    "law_names",
    "TRAJECTORY_COLUMNS",
    "EVENT_COLUMNS",
]

#: trajectory.csv's columns, in order (a public contract, docs/outputs.md).
TRAJECTORY_COLUMNS: List[str] = list(_skein.TRAJECTORY_COLUMNS)
#: events.csv's columns, in order.
EVENT_COLUMNS: List[str] = list(_skein.EVENT_COLUMNS)

#: The trajectory's NumPy record type: the UAV id as uint32, everything else float64.
TRAJECTORY_DTYPE = np.dtype(
    [(c, np.uint32 if c == "uav" else np.float64) for c in TRAJECTORY_COLUMNS]
)
#: The events' record type; receivers and lost are ``;``-separated ids, as in events.csv.
EVENT_DTYPE = np.dtype(
    [
        ("t_s", np.float64),
        ("sender", np.uint32),
        ("kind", "U7"),
        ("receivers", object),
        ("lost", object),
        ("n_receivers", np.uint32),
        ("n_lost", np.uint32),
    ]
)

PathLike = Union[str, "os.PathLike[str]"]


class Scenario:
    """A validated scenario (TOML, ``schema = 1``; docs/scenario.md).

    Build one with :meth:`load`, :meth:`from_toml` or :meth:`from_dict`; change
    fields with :meth:`with_`. A scenario the engine would refuse raises
    :class:`ScenarioError` whose message, and ``field`` attribute, name the field.
    """

    __slots__ = ("_parsed",)

    def __init__(self, parsed: "_skein.ParsedScenario"):
        self._parsed = parsed

    @classmethod
    def load(cls, path: PathLike) -> "Scenario":
        """Reads and validates the scenario file at ``path``."""
        p = Path(path)
        try:
            text = p.read_text(encoding="utf-8")
        except OSError as e:
            raise ScenarioError(f"{p}: cannot read: {e}") from e
        return cls(_skein.ParsedScenario(text, str(p)))

    @classmethod
    def from_toml(cls, text: str, origin: str = "<toml>") -> "Scenario":
        """Parses and validates scenario text; ``origin`` names it in errors."""
        return cls(_skein.ParsedScenario(text, origin))

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], origin: str = "<dict>") -> "Scenario":
        """A scenario from a dict with the file's structure (what :meth:`to_dict` gives)."""
        return cls(_skein.ParsedScenario.from_dict(dict(d), origin))

    def to_dict(self) -> Dict[str, Any]:
        """The file's table as a dict (the keys as written; defaults not filled in)."""
        return json.loads(self._parsed.table_json())

    def to_toml(self) -> str:
        """The scenario's TOML text."""
        return self._parsed.text

    def with_(self, overrides: Optional[Mapping[str, Any]] = None, **kw: Any) -> "Scenario":
        """A copy with fields set by dotted keys, e.g.
        ``s.with_({"controller.eta1": 3.0, "disturbance.mass_scale": 0.9})`` or
        ``s.with_(seed=7)``. Keys may index arrays: ``"uav[1].offset_m"``,
        ``"disturbance.wind_mps[0]"``. The result is validated like a file."""
        d = self.to_dict()
        for key, value in {**(overrides or {}), **kw}.items():
            _set_dotted(d, key, value)
        suffix = " (with overrides)"
        origin = self.origin if self.origin.endswith(suffix) else self.origin + suffix
        return Scenario.from_dict(d, origin=origin)

    @property
    def name(self) -> str:
        return self._parsed.name

    @property
    def seed(self) -> int:
        return self._parsed.seed

    @property
    def duration_s(self) -> float:
        return self._parsed.duration_s

    @property
    def plant_rate_hz(self) -> int:
        return self._parsed.plant_rate_hz

    @property
    def control_rate_hz(self) -> int:
        return self._parsed.control_rate_hz

    @property
    def origin(self) -> str:
        """The file (or ``<toml>``, ``<dict>``) the scenario came from."""
        return self._parsed.origin

    @property
    def uav_ids(self) -> List[int]:
        return list(self._parsed.uav_ids())

    def __repr__(self) -> str:
        return f"Scenario({self.name!r}, seed={self.seed}, uavs={self.uav_ids}, from {self.origin!r})"


_PART = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


def _set_dotted(d: Dict[str, Any], key: str, value: Any) -> None:
    """Sets ``key`` (``a.b[2].c``) in the nested dict ``d``, creating tables."""
    node: Any = d
    parts = key.split(".")
    for i, part in enumerate(parts):
        m = _PART.match(part)
        if not m:
            raise ScenarioError(f"override {key!r}: {part!r} is not a field name")
        name, indices = m.group(1), [int(x) for x in re.findall(r"\[(\d+)\]", m.group(2))]
        last = i == len(parts) - 1
        if not isinstance(node, dict):
            raise ScenarioError(f"override {key!r}: {'.'.join(parts[:i])!r} is not a table")
        if last and not indices:
            node[name] = value
            return
        if name not in node:
            if indices:
                raise ScenarioError(f"override {key!r}: no array {name!r} to index")
            node[name] = {}
        node = node[name]
        for j, idx in enumerate(indices):
            if not isinstance(node, list) or idx >= len(node):
                raise ScenarioError(f"override {key!r}: index {idx} out of range")
            if last and j == len(indices) - 1:
                node[idx] = value
                return
            node = node[idx]


def _structured_trajectory(a: np.ndarray) -> np.ndarray:
    out = np.empty(a.shape[0], dtype=TRAJECTORY_DTYPE)
    for k, c in enumerate(TRAJECTORY_COLUMNS):
        out[c] = a[:, k]
    return out


def _structured_events(tuples: Sequence[tuple]) -> np.ndarray:
    out = np.empty(len(tuples), dtype=EVENT_DTYPE)
    for k, (t, sender, kind, rx, lost) in enumerate(tuples):
        out[k] = (
            t,
            sender,
            kind,
            ";".join(map(str, rx)),
            ";".join(map(str, lost)),
            len(rx),
            len(lost),
        )
    return out


class Run:
    """A finished run: ``summary`` (summary.json's document), ``trajectory`` and
    ``events`` (NumPy structured arrays with trajectory.csv's and events.csv's
    columns), and ``out`` (its directory, when it was written)."""

    def __init__(self, data: "_skein.RunData", out: Optional[Path] = None):
        self._data = data
        self.out = out
        self.summary: Dict[str, Any] = json.loads(data.summary_json())
        self._trajectory: Optional[np.ndarray] = None
        self._events: Optional[np.ndarray] = None

    @property
    def trajectory(self) -> np.ndarray:
        """One record per UAV per logged instant; fields as trajectory.csv's columns."""
        if self._trajectory is None:
            self._trajectory = _structured_trajectory(self._data.trajectory())
        return self._trajectory

    @property
    def events(self) -> np.ndarray:
        """One record per transmission (t_s, sender, kind, receivers, lost, counts)."""
        if self._events is None:
            self._events = _structured_events(self._data.events())
        return self._events

    def trajectory_columns(self) -> Dict[str, np.ndarray]:
        """The trajectory as a dict of column arrays."""
        return {c: self.trajectory[c] for c in TRAJECTORY_COLUMNS}

    def uav(self, uav_id: int) -> np.ndarray:
        """The trajectory records of one UAV."""
        t = self.trajectory
        return t[t["uav"] == uav_id]

    def to_pandas(self) -> Any:
        """The trajectory as a pandas DataFrame (needs pandas)."""
        try:
            import pandas as pd
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("Run.to_pandas needs pandas: pip install pandas") from e
        return pd.DataFrame(self.trajectory_columns())

    def events_to_pandas(self) -> Any:
        """The events as a pandas DataFrame (needs pandas)."""
        import pandas as pd

        e = self.events
        return pd.DataFrame({n: e[n] for n in e.dtype.names})

    def to_polars(self) -> Any:
        """The trajectory as a polars DataFrame (needs polars)."""
        try:
            import polars as pl
        except ImportError as e:  # pragma: no cover - depends on the environment
            raise ImportError("Run.to_polars needs polars: pip install polars") from e
        return pl.DataFrame(self.trajectory_columns())

    def write(self, out: PathLike) -> Path:
        """Writes the run directory ``skein run`` writes (scenario.toml,
        trajectory.csv, events.csv, summary.json), byte for byte the same."""
        p = Path(out)
        self._data.write(str(p))
        self.out = p
        return p

    def plot(self, dir: Optional[PathLike] = None) -> Path:
        """Draws the figures into DIR/figures and writes DIR/report.html, as
        ``skein run --plots`` does; returns the report's path. Without ``dir``, the
        run's own directory (it must have been run with ``out=``)."""
        if dir is None:
            if self.out is None:
                raise ValueError("Run.plot: give a directory (the run was not written)")
            target = self.out
        else:
            target = Path(dir)
            if self.out is None or Path(self.out).resolve() != target.resolve():
                self._data.write(str(target))
        _skein.plot(str(target))
        return target / "report.html"

    def __repr__(self) -> str:
        s = self.summary
        return f"Run({s['scenario']!r}, seed={s['seed']}, status={s['status']!r})"


def run(scenario: Union[Scenario, PathLike], seed: Optional[int] = None,
        out: Optional[PathLike] = None, controller: Union[str, type, None] = None,
        params: Optional[Mapping[str, Any]] = None) -> Run:
    """Runs ``scenario`` to the end, the same run as ``skein run``.

    Parameters
    ----------
    scenario : Scenario or path of a scenario file.
    seed : int, optional
        In place of the scenario's seed (``skein run --seed``).
    out : path, optional
        Also write the run directory there (scenario.toml, trajectory.csv,
        events.csv, summary.json), byte for byte what ``skein run --out`` writes.
    controller : str or Controller class, optional
        The law to fly instead of the file's (a registered name, or a class,
        registered on the way; :mod:`skein.controllers`), with ``params`` as its
        ``[controller.params]``.

    Returns
    -------
    Run
        ``summary`` (dict, summary.json's contract; errors in m, times in s),
        ``trajectory`` and ``events`` (NumPy structured arrays; columns with
        their units in the names: ``t_s``, ``x_m``, ``vx_mps``, ``roll_rad``,
        ``rotor1_radps``, ``energy_j``…).
    """
    s = _with_law(_as_scenario(scenario), controller, params)
    data = _skein.run(s._parsed, seed, None if out is None else str(out))
    return Run(data, None if out is None else Path(out))


def _as_scenario(s: Union[Scenario, PathLike]) -> Scenario:
    return s if isinstance(s, Scenario) else Scenario.load(s)


def _with_law(s: Scenario, controller: Union[str, type, None],
              params: Optional[Mapping[str, Any]]) -> Scenario:
    o = _controllers.overrides(controller, params)
    return s.with_(o) if o else s


class Simulation:
    """A run stepped from Python, one plant tick (``1 / plant_rate_hz`` s) at a
    time or many; the GIL is released while it steps. It keeps its trajectory and
    events as the run goes; :meth:`to_run` gives them as a :class:`Run`."""

    def __init__(self, scenario: Union[Scenario, PathLike], seed: Optional[int] = None,
                 controller: Union[str, type, None] = None,
                 params: Optional[Mapping[str, Any]] = None):
        self.scenario = _with_law(_as_scenario(scenario), controller, params)
        self._sim = _skein.Stepper(self.scenario._parsed, seed)
        self.dt_s = 1.0 / self.scenario.plant_rate_hz
        self.uav_ids: List[int] = list(self._sim.uav_ids())

    def step(self, n: int = 1) -> int:
        """Up to ``n`` plant ticks; returns the ticks taken (fewer once the run ends)."""
        return self._sim.step(int(n))

    def run_until(self, t_s: float) -> int:
        """Steps until the simulated time reaches ``t_s`` seconds (or the run ends)."""
        return self._sim.run_until(float(t_s))

    def run(self) -> Run:
        """Steps to the end and returns the run."""
        self._sim.run_until(float("inf"))
        return self.to_run()

    @property
    def time_s(self) -> float:
        """Simulated time, s."""
        return self._sim.time_s

    @property
    def is_finished(self) -> bool:
        return self._sim.is_finished

    @property
    def status(self) -> Optional[str]:
        """None while running; then ``completed``, ``collision``, ``diverged``…"""
        return self._sim.status

    def state(self) -> Dict[str, np.ndarray]:
        """Every UAV's state now, one row per UAV in ``uav`` order (ENU world, FLU
        body): ``position_m`` (n, 3), ``velocity_mps`` (n, 3), ``attitude_rpy_rad``
        (n, 3, ZYX roll, pitch, yaw), ``world_from_body_wxyz`` (n, 4, unit
        quaternion), ``body_rates_radps`` (n, 3), ``rotor_speeds_radps`` (n, 4; NaN on
        the point-mass plant), ``measured_position_m``, ``reference_position_m``,
        ``accel_cmd_mps2`` (n, 3), ``formation_error_m`` (n), ``energy_j`` (n)."""
        return _state_from_snapshot(self._sim.snapshot())

    def summary(self) -> Dict[str, Any]:
        """The summary as of now (summary.json's document; complete at the end)."""
        return json.loads(self._sim.summary_json())

    def to_run(self) -> Run:
        """What has run so far as a :class:`Run`."""
        return Run(self._sim.run_data())

    def set_policy_command(self, uav: int, accel_mps2: Optional[Sequence[float]]) -> None:
        """From the next control step, UAV ``uav`` flies the world-frame
        acceleration ``accel_mps2`` (ENU, m/s², gravity excluded) through its inner
        loops instead of its controller's command; its observer, trigger and
        messages go on. ``None`` hands it back to the controller."""
        self._sim.set_policy_command(
            int(uav), None if accel_mps2 is None else [float(x) for x in accel_mps2]
        )

    def latest_received(self, uav: int) -> np.ndarray:
        """The newest message UAV ``uav`` holds from each in-neighbour, one row
        each: ``sender, stamp_s, kind (0 trigger, 1 monitor), dx_m, dy_m, dz_m,
        dvx_mps, dvy_mps, dvz_mps`` (the sender's estimated formation error δ̂),
        ``next_due_s``. Shape (k, 10)."""
        rows = self._sim.latest_received(int(uav))
        return np.asarray(rows, dtype=np.float64).reshape(-1, 10)

    def sources(self, uav: int) -> List[int]:
        """The UAVs whose messages UAV ``uav`` receives (its in-neighbours)."""
        return list(self._sim.sources(int(uav)))

    def __repr__(self) -> str:
        return f"Simulation({self.scenario.name!r}, t={self.time_s:.3f} s, status={self.status!r})"


_COL = {c: k for k, c in enumerate(TRAJECTORY_COLUMNS)}


def _cols(a: np.ndarray, *names: str) -> np.ndarray:
    return a[:, [_COL[n] for n in names]]


def _state_from_snapshot(a: np.ndarray) -> Dict[str, np.ndarray]:
    rpy = _cols(a, "roll_rad", "pitch_rad", "yaw_rad")
    return {
        "uav": a[:, _COL["uav"]].astype(np.uint32),
        "t_s": a[:, _COL["t_s"]],
        "position_m": _cols(a, "x_m", "y_m", "z_m"),
        "velocity_mps": _cols(a, "vx_mps", "vy_mps", "vz_mps"),
        "attitude_rpy_rad": rpy,
        "world_from_body_wxyz": _quaternion_wxyz(rpy),
        "body_rates_radps": _cols(a, "p_radps", "q_radps", "r_radps"),
        "rotor_speeds_radps": _cols(a, "rotor1_radps", "rotor2_radps", "rotor3_radps", "rotor4_radps"),
        "measured_position_m": _cols(a, "meas_x_m", "meas_y_m", "meas_z_m"),
        "reference_position_m": _cols(a, "ref_x_m", "ref_y_m", "ref_z_m"),
        "accel_cmd_mps2": _cols(a, "ax_cmd_mps2", "ay_cmd_mps2", "az_cmd_mps2"),
        "formation_error_m": a[:, _COL["formation_error_m"]],
        "energy_j": a[:, _COL["energy_j"]],
    }


def _quaternion_wxyz(rpy: np.ndarray) -> np.ndarray:
    """world_from_body for ZYX Euler angles (yaw, then pitch, then roll)."""
    hr, hp, hy = (rpy[:, 0] / 2, rpy[:, 1] / 2, rpy[:, 2] / 2)
    cr, sr, cp, sp, cy, sy = np.cos(hr), np.sin(hr), np.cos(hp), np.sin(hp), np.cos(hy), np.sin(hy)
    return np.stack(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ],
        axis=1,
    )


def design(scenario: Union[Scenario, PathLike]) -> Dict[str, Any]:
    """The formation design, as ``skein design`` prints it: P, K1, H, the
    eigenvalues of M, η1 and its bound, τ2 (s), the inner-loop and consensus
    bandwidths (rad/s) and margins; ``refused`` says why ``skein run`` would refuse
    it (None when it would run)."""
    return json.loads(_skein.design(_as_scenario(scenario)._parsed))


def sweep(scenario: Union[Scenario, PathLike], seeds: int = 10, vary: Optional[Mapping[str, Any]] = None,
          first_seed: int = 1, out: Optional[PathLike] = None,
          controller: Union[str, type, None] = None,
          params: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """A Monte Carlo campaign on all cores (``skein sweep --seeds``): ``seeds``
    seeds from ``first_seed`` for every combination of ``vary``'s values, e.g.
    ``vary={"eta1": [1.0, 2.0, 3.0], "wind_x_mps": (0, 3, 4)}`` (a list of values,
    or ``(lo, hi, count)`` evenly spaced, ends included). Returns aggregate.json's
    document; with ``out`` the campaign's files (runs.csv, aggregate.*) are kept
    there. Names: :func:`vary_names`, and ``params.NAME`` for a law's own
    parameter. ``controller``/``params`` as in :func:`run`."""
    s = _with_law(_as_scenario(scenario), controller, params)
    pairs = [(name, _values(name, v)) for name, v in (vary or {}).items()]
    if out is None:
        with tempfile.TemporaryDirectory(prefix="skein-sweep-") as d:
            return json.loads(_skein.sweep(s._parsed, int(seeds), int(first_seed), pairs, d))
    return json.loads(_skein.sweep(s._parsed, int(seeds), int(first_seed), pairs, str(out)))


def _values(name: str, v: Any) -> List[float]:
    if isinstance(v, (int, float)):
        return [float(v)]
    if isinstance(v, tuple) and len(v) == 3 and isinstance(v[2], int):
        lo, hi, n = float(v[0]), float(v[1]), v[2]
        if n < 1:
            raise ValueError(f"vary {name!r}: count must be at least 1")
        return [lo] if n == 1 else [lo + (hi - lo) * i / (n - 1) for i in range(n)]
    return [float(x) for x in v]


#: The paper's law under each trigger rule, as :func:`compare` (and ``skein
#: compare``) name them.
_PAPER_TRIGGERS = {
    "self": {"controller.trigger": "self", "controller.self_trigger_rule": "predictive"},
    "self-paper": {"controller.trigger": "self", "controller.self_trigger_rule": "paper"},
    "self-model": {"controller.trigger": "self", "controller.self_trigger_rule": "model"},
    "event": {"controller.trigger": "event"},
    "periodic": {"controller.trigger": "periodic"},
    "continuous": {"controller.trigger": "continuous"},
}


def compare(scenario: Union[Scenario, PathLike],
            controllers: Sequence[Union[str, type]] = ("self", "leader-follower"),
            seed: Optional[int] = None,
            params: Optional[Mapping[str, Mapping[str, Any]]] = None) -> List[Dict[str, Any]]:
    """The same scenario, seed, disturbances and network under several laws, side
    by side (what ``skein compare`` tabulates): one row per law with
    ``controller``, ``formation_error_ss_max_m``, ``formation_error_ss_rms_m``,
    ``messages_per_uav_per_s``, ``energy_j`` and ``energy_radio_j`` (every UAV),
    ``collisions`` and ``status``. ``controllers``: the paper's law under a
    trigger (``self``, ``self-paper``, ``self-model``, ``event``, ``periodic``,
    ``continuous``),
    any registered law's name, or a Controller class; ``params`` maps a law's
    name to its ``[controller.params]`` (a law not in it keeps the file's when
    the file names it, else its defaults)."""
    base = _as_scenario(scenario)
    file_kind = base.to_dict().get("controller", {}).get("kind", "pid")
    rows = []
    for c in controllers:
        if isinstance(c, str) and c in _PAPER_TRIGGERS:
            name, o = c, {"controller.kind": "formation", **_PAPER_TRIGGERS[c]}
        else:
            name = _controllers.law_name(c)
            o = {"controller.kind": name}
        d = base.with_(o).to_dict()
        given = (params or {}).get(name)
        if given is not None:
            d["controller"]["params"] = dict(given)
        elif name != file_kind:
            d["controller"].pop("params", None)
        r = run(Scenario.from_dict(d, origin=base.origin), seed=seed)
        s, f = r.summary, r.summary.get("formation") or {}
        rows.append({
            "controller": name,
            "status": s["status"],
            "formation_error_ss_max_m": f.get("formation_error_ss_max_m"),
            "formation_error_ss_rms_m": f.get("formation_error_ss_rms_m"),
            "messages_per_uav_per_s": f.get("transmissions_per_uav_per_s", 0.0),
            "energy_j": sum(u["energy_j"] for u in s["uavs"]),
            "energy_radio_j": sum(u["energy_radio_tx_j"] + u["energy_radio_rx_j"] for u in s["uavs"]),
            "collisions": 0 if s.get("collision") is None else 1,
        })
    return rows


def vary_names() -> List[str]:
    """The parameters :func:`sweep` can vary."""
    return list(_skein.vary_names())


def vehicles() -> List[Dict[str, Any]]:
    """Every vehicle preset with its constants, units and sources (``skein vehicles``)."""
    return json.loads(_skein.vehicles())


def bundled_scenario(name: str) -> Scenario:
    """A scenario bundled with the package (``pair-hover-self``, ``hover-yaw``,
    ``ring5-hover-self``), for the environments in :mod:`skein.gym`."""
    return Scenario.from_toml(_skein.bundled_scenario(name), origin=f"<bundled {name}.toml>")
