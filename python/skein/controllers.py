"""Formation laws written in Python: the same contract as Skein's Rust
``skein_law::Law`` (docs/controllers.md).

A law is a class deriving :class:`Controller`. Skein builds one object per UAV
with ``cls(setup, params)`` and, each control step, calls ``step(obs)`` with an
:class:`Observation` (only what that UAV has: its measured and estimated
position, its velocity and disturbance estimates, its slot and the leader's
plan, its time and step). ``step`` returns the world-frame acceleration command
(ENU, m/s², gravity excluded) as three floats, or a pair ``(accel, message)``
where ``message`` is a sequence of at most 32 floats broadcast to the UAV's
receivers (``None``: nothing sent). Messages from in-neighbours arrive through
``receive(msg)`` before the step that follows their arrival, after the
scenario's loss, latency and attacks. Nothing here reaches another UAV's state.

    class Hold(skein.Controller):
        def step(self, obs):
            e = [p - s for p, s in zip(obs.position_estimate_m, obs.slot_position_m)]
            return tuple(-1.5 * x - 2.5 * v for x, v in zip(e, obs.velocity_estimate_mps))

    skein.register("hold", Hold)
    skein.run(scenario, controller="hold")

A law must be deterministic (seed any randomness from ``setup``) and must not
keep references to other UAVs' objects; a clone of a law is ``copy.deepcopy``.
"""

from __future__ import annotations

from typing import Any, Dict, Mapping, Optional, Sequence, Tuple, Union

from . import _skein

#: What a law is given at a control step (fields in docs/controllers.md).
Observation = _skein.Observation
#: A message delivered to a law: ``sender``, ``seq``, ``stamp_s``, ``kind``, ``data``.
Message = _skein.Message


class Controller:
    """Base class of a formation law written in Python.

    ``setup`` (dict): ``uav_id``, ``index``, ``offset_m``, ``start_m``,
    ``leader_gain``, ``in_neighbours`` and ``receivers`` (UAV ids),
    ``control_dt_s``, ``measurement_delay_steps``, ``max_horizontal_accel_mps2``,
    ``max_vertical_accel_mps2``, ``inner_lag_s``. ``params`` (dict): the scenario's
    ``[controller.params]``.
    """

    #: Whether the UAVs talk over the scenario's network (then it needs links).
    uses_network: bool = True

    def __init__(self, setup: Dict[str, Any], params: Dict[str, Any]):
        self.setup = setup
        self.params = params

    def step(self, obs: "_skein.Observation") -> Union[Sequence[float], Tuple[Sequence[float], Optional[Sequence[float]]]]:
        raise NotImplementedError("a Controller defines step(obs)")

    def receive(self, msg: "_skein.Message") -> None:
        """A message from an in-neighbour (ignored unless overridden)."""


def register(name: str, cls: type, uses_network: Optional[bool] = None) -> str:
    """Registers ``cls`` as the law ``name`` in this process: any scenario with
    ``[controller] kind = name`` is flown by it, in :func:`skein.run`,
    :class:`skein.Simulation`, :func:`skein.sweep` and :func:`skein.compare`."""
    if not isinstance(cls, type) or not hasattr(cls, "step"):
        raise TypeError(f"{cls!r} is not a law class (it needs a step(obs) method)")
    net = getattr(cls, "uses_network", True) if uses_network is None else uses_network
    _skein.register_law(name, cls, bool(net))
    return name


def law_names() -> list:
    """The laws this process can fly (built-in, Rust and Python)."""
    return list(_skein.law_names())


def law_name(controller: Union[str, type]) -> str:
    """The registered name of ``controller``: a name as it is, a class registered
    under its ``name`` attribute or its class name."""
    if isinstance(controller, str):
        return controller
    name = getattr(controller, "name", None) or controller.__name__
    if name not in law_names():
        register(name, controller)
    return name


def overrides(controller: Union[str, type, None],
              params: Optional[Mapping[str, Any]] = None) -> Dict[str, Any]:
    """The scenario overrides that make ``controller`` (with ``params``) fly it."""
    out: Dict[str, Any] = {}
    if controller is not None:
        out["controller.kind"] = law_name(controller)
    if params is not None:
        out["controller.params"] = dict(params)
    return out
