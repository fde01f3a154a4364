//! Laws written in Python (`skein.Controller`), registered by name into the
//! process's law registry, so that `skein.run`, `skein.Simulation`, `skein.sweep`
//! and `skein.compare` fly them as they fly a Rust law (docs/controllers.md).
//!
//! A Python law sees exactly what a Rust law sees: an [`Observation`] (as
//! `skein.Observation`), the messages of its in-neighbours (`receive`), and
//! returns an acceleration and, when it chooses, a message: a sequence of at
//! most 32 floats, sent as little-endian f64 (the payload of a Rust law sending
//! `[f64; N]` is the same bytes).

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyTuple};
use skein_law::{
    Avoid, DecodeError, Flown, FlownLaw, Header, Law, LawMessage, MessageKind, Observation,
    Outgoing, PayloadReader, PayloadWriter, Received, Step,
};
use skein_sim::laws::{LawContext, LawFactory, LawSetup};
use skein_sim::named::FlownTrigger;
use skein_sim::{Scenario, ScenarioError};
use std::sync::Arc;

type V3 = (f64, f64, f64);

fn v3(v: &nalgebra::Vector3<f64>) -> V3 {
    (v.x, v.y, v.z)
}

/// What a Python law is given at a control step (`skein.Observation`): the
/// fields of the Rust `Observation`, vectors as (x, y, z) tuples.
#[pyclass(module = "skein._skein", name = "Observation", frozen, get_all)]
pub struct PyObservation {
    uav_id: u32,
    t_s: f64,
    dt_s: f64,
    measured_position_m: V3,
    position_estimate_m: V3,
    velocity_estimate_mps: V3,
    disturbance_estimate_mps2: V3,
    slot_position_m: V3,
    slot_velocity_mps: V3,
    slot_accel_mps2: V3,
    leader_position_m: V3,
    leader_velocity_mps: V3,
    leader_accel_mps2: V3,
    leader_accel_ahead_mps2: V3,
    landing_spot_m: Option<V3>,
}

impl PyObservation {
    fn of(o: &Observation<'_>) -> Self {
        Self {
            uav_id: o.uav_id,
            t_s: o.t_s,
            dt_s: o.dt_s,
            measured_position_m: v3(&o.measured_position_m),
            position_estimate_m: v3(&o.position_estimate_m),
            velocity_estimate_mps: v3(&o.velocity_estimate_mps),
            disturbance_estimate_mps2: v3(&o.disturbance_estimate_mps2),
            slot_position_m: v3(&o.slot.position_m),
            slot_velocity_mps: v3(&o.slot.velocity_mps),
            slot_accel_mps2: v3(&o.slot.accel_mps2),
            leader_position_m: v3(&o.leader.position_m),
            leader_velocity_mps: v3(&o.leader.velocity_mps),
            leader_accel_mps2: v3(&o.leader.accel_mps2),
            leader_accel_ahead_mps2: v3(&o.leader_accel_ahead_mps2),
            landing_spot_m: o.landing_spot_m.as_ref().map(v3),
        }
    }
}

/// A message a Python law was handed (`skein.Message`).
#[pyclass(module = "skein._skein", name = "Message", frozen, get_all)]
pub struct PyMessage {
    sender: u32,
    seq: u64,
    stamp_s: f64,
    kind: &'static str,
    data: Vec<f64>,
}

/// A Python law's message: its floats.
#[derive(Debug, Clone, PartialEq)]
pub struct Floats(pub Vec<f64>);

impl LawMessage for Floats {
    fn encode(&self, w: &mut PayloadWriter) {
        w.f64s(&self.0);
    }

    fn decode(_header: &Header, r: &mut PayloadReader<'_>) -> Result<Self, DecodeError> {
        let mut v = Vec::new();
        while r.f64().map(|x| v.push(x)).is_ok() {}
        Ok(Floats(v))
    }
}

/// A Python law object flying one UAV. A clone is a deep copy (`copy.deepcopy`).
pub struct PyLaw {
    obj: Py<PyAny>,
    /// The first error the law raised: the run stops there (see `fault`).
    error: Option<String>,
}

impl Clone for PyLaw {
    fn clone(&self) -> Self {
        Python::attach(|py| {
            let copy = py
                .import("copy")
                .and_then(|m| m.call_method1("deepcopy", (self.obj.bind(py),)))
                .map(|c| c.unbind())
                .unwrap_or_else(|_| self.obj.clone_ref(py));
            Self {
                obj: copy,
                error: self.error.clone(),
            }
        })
    }
}

/// (accel, message) from what `step` returned: an acceleration, or a pair of one
/// and a message (None: nothing sent).
fn parse_step(r: &Bound<'_, PyAny>) -> PyResult<(V3, Option<Vec<f64>>)> {
    if let Ok(t) = r.cast::<PyTuple>() {
        if t.len() == 2 {
            if let Ok(accel) = t.get_item(0)?.extract::<V3>() {
                let msg = t.get_item(1)?;
                let msg = if msg.is_none() {
                    None
                } else {
                    Some(msg.extract::<Vec<f64>>()?)
                };
                return Ok((accel, msg));
            }
        }
    }
    Ok((r.extract::<V3>()?, None))
}

impl Law for PyLaw {
    type Message = Floats;

    fn step(&mut self, obs: &Observation<'_>, _avoid: &mut Avoid<'_, '_>) -> Step<Floats> {
        if self.error.is_some() {
            return Step::command(nalgebra::Vector3::zeros());
        }
        let r = Python::attach(|py| -> PyResult<(V3, Option<Vec<f64>>)> {
            let o = Py::new(py, PyObservation::of(obs))?;
            let r = self.obj.bind(py).call_method1("step", (o,))?;
            parse_step(&r)
        });
        match r {
            Ok(((x, y, z), msg)) => {
                let step = Step::command(nalgebra::Vector3::new(x, y, z));
                match msg {
                    Some(m) => Step {
                        broadcast: Some(Outgoing::trigger(Floats(m))),
                        triggered: true,
                        ..step
                    },
                    None => step,
                }
            }
            Err(e) => {
                self.error = Some(format!("step: {e}"));
                Step::command(nalgebra::Vector3::zeros())
            }
        }
    }

    fn fault(&self) -> Option<String> {
        self.error.clone()
    }

    fn receive(&mut self, msg: &Received<Floats>) {
        if self.error.is_some() {
            return;
        }
        let r = Python::attach(|py| -> PyResult<()> {
            let m = Py::new(
                py,
                PyMessage {
                    sender: msg.header.sender,
                    seq: msg.header.seq,
                    stamp_s: msg.header.stamp_s,
                    kind: match msg.header.kind {
                        MessageKind::Trigger => "trigger",
                        MessageKind::Monitor => "monitor",
                    },
                    data: msg.message.0.clone(),
                },
            )?;
            self.obj.bind(py).call_method1("receive", (m,))?;
            Ok(())
        });
        if let Err(e) = r {
            self.error = Some(format!("receive: {e}"));
        }
    }
}

/// A Python class registered as a law.
pub struct PyFactory {
    cls: Py<PyAny>,
    uses_network: bool,
}

fn params_dict<'py>(py: Python<'py>, scenario: &Scenario) -> PyResult<Bound<'py, PyAny>> {
    let json = serde_json::to_string(&scenario.controller.params)
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
    py.import("json")?.call_method1("loads", (json,))
}

fn setup_dict<'py>(py: Python<'py>, setup: &LawSetup<'_>) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("uav_id", setup.id())?;
    d.set_item("index", setup.index)?;
    d.set_item("offset_m", v3(&setup.uav.offset_m))?;
    d.set_item("start_m", v3(&setup.uav.start_m))?;
    d.set_item("leader_gain", setup.uav.leader_gain)?;
    d.set_item("in_neighbours", setup.in_neighbours.clone())?;
    d.set_item("receivers", setup.receivers.clone())?;
    d.set_item("control_dt_s", setup.control_dt_s)?;
    d.set_item("measurement_delay_steps", setup.measurement_delay_steps)?;
    d.set_item("max_horizontal_accel_mps2", setup.max_horizontal_accel_mps2)?;
    d.set_item("max_vertical_accel_mps2", setup.max_vertical_accel_mps2)?;
    d.set_item("inner_lag_s", setup.inner_lag_s)?;
    Ok(d)
}

/// A Python error raised while building, as the field it is about.
fn params_error(e: PyErr) -> ScenarioError {
    ScenarioError::new(skein_sim::scenario::keys::CONTROLLER_PARAMS, e.to_string())
}

impl PyFactory {
    fn construct(
        &self,
        scenario: &Scenario,
        setup: &LawSetup<'_>,
    ) -> Result<Py<PyAny>, ScenarioError> {
        Python::attach(|py| {
            let params = params_dict(py, scenario).map_err(params_error)?;
            let s = setup_dict(py, setup).map_err(params_error)?;
            let obj = self.cls.bind(py).call1((s, params)).map_err(|e| {
                ScenarioError::new(
                    skein_sim::scenario::keys::CONTROLLER_PARAMS,
                    format!("UAV {}: {e}", setup.id()),
                )
            })?;
            Ok(obj.unbind())
        })
    }
}

impl LawFactory for PyFactory {
    fn uses_network(&self) -> bool {
        self.uses_network
    }

    fn check(&self, scenario: &Scenario) -> Result<(), ScenarioError> {
        // The class's own `check_params(params)`, when it has one.
        Python::attach(|py| {
            let cls = self.cls.bind(py);
            if cls.hasattr("check_params").map_err(params_error)? {
                let params = params_dict(py, scenario).map_err(params_error)?;
                cls.call_method1("check_params", (params,))
                    .map_err(params_error)?;
            }
            Ok(())
        })
    }

    fn build(
        &self,
        cx: &LawContext<'_>,
        setup: &LawSetup<'_>,
    ) -> Result<Box<dyn FlownLaw>, ScenarioError> {
        let obj = self.construct(cx.scenario, setup)?;
        Ok(Flown::boxed(PyLaw { obj, error: None }, setup.id()))
    }

    fn trigger(&self, _scenario: &Scenario) -> FlownTrigger {
        FlownTrigger::Own
    }
}

/// Registers the Python class `cls` as the law `name` in this process.
#[pyfunction]
#[pyo3(signature = (name, cls, uses_network=true))]
pub fn register_law(name: &str, cls: Py<PyAny>, uses_network: bool) -> PyResult<()> {
    if name.is_empty() {
        return Err(PyValueError::new_err("a law needs a name"));
    }
    let mut r = (*skein_sim::laws::registry()).clone();
    r.register_factory(name, Arc::new(PyFactory { cls, uses_network }));
    skein_sim::laws::install(r);
    Ok(())
}

/// The names of the registered laws.
#[pyfunction]
pub fn law_names() -> Vec<&'static str> {
    skein_sim::laws::registry().names()
}
