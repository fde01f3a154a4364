//! `skein._skein`: the extension module under the `skein` Python package. A thin
//! edge over the core crates: scenario text in (parsed by skein-io, errors naming
//! the field), runs and steps of `skein_sim::Simulation` out as NumPy arrays and
//! JSON documents with the command line's contracts. No flight logic lives here;
//! the Python wrappers (python/skein/*.py) only reshape what this returns.

use numpy::{IntoPyArray, PyArray2, PyArrayMethods};
use pyo3::create_exception;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use skein_cli::commands::campaign::{run_campaign, CampaignPlan, Vary};
use skein_cli::ops::RunDir;
use skein_io::{trajectory_values, IoError, TRAJECTORY_COLUMNS, TRAJECTORY_COLUMN_COUNT};
use skein_sim::{EventRow, MemoryRecorder, Summary, TrajectoryRow};
use std::path::{Path, PathBuf};

mod laws;
mod member;

create_exception!(
    _skein,
    ScenarioError,
    PyValueError,
    "A scenario the parser or the engine refuses; `field` names the field."
);

/// The scenario files the environments of `skein.gym` start from, bundled so an
/// installed package needs no checkout.
const BUNDLED: [(&str, &str); 3] = [
    (
        "pair-hover-self",
        include_str!("../../scenarios/pair-hover-self.toml"),
    ),
    ("hover-yaw", include_str!("../../scenarios/hover-yaw.toml")),
    (
        "ring5-hover-self",
        include_str!("../../scenarios/ring5-hover-self.toml"),
    ),
];

fn scenario_error(path: &str, field: &str, message: &str) -> PyErr {
    let text = if field.is_empty() {
        format!("{path}: {message}")
    } else {
        format!("{path}: field `{field}`: {message}")
    };
    Python::attach(|py| {
        let err = ScenarioError::new_err(text);
        let value = err.value(py);
        // Attributes on a fresh exception object cannot fail.
        let _ = value.setattr("field", field);
        let _ = value.setattr("path", path);
        err
    })
}

fn io_error(e: IoError) -> PyErr {
    match e {
        IoError::Invalid {
            path,
            field,
            message,
        } => scenario_error(&path.display().to_string(), &field, &message),
        IoError::Parse { path, message } => {
            scenario_error(&path.display().to_string(), "", &message)
        }
        other => PyRuntimeError::new_err(other.to_string()),
    }
}

fn engine_error(origin: &str, e: skein_sim::ScenarioError) -> PyErr {
    io_error(skein_cli::ops::pipeline::refusal(Path::new(origin), e))
}

/// A failed run or write: the file edge's errors as ScenarioError or
/// RuntimeError (as `io_error`), anything else as RuntimeError with its causes.
fn run_error(e: anyhow::Error) -> PyErr {
    match e.downcast::<IoError>() {
        Ok(io) => io_error(io),
        Err(other) => PyRuntimeError::new_err(format!("{other:#}")),
    }
}

/// A parsed, validated scenario: its text and where it came from.
#[pyclass(module = "skein._skein", frozen)]
struct ParsedScenario {
    text: String,
    origin: String,
    scenario: skein_sim::Scenario,
}

#[pymethods]
impl ParsedScenario {
    /// Parses and validates TOML scenario text (`schema = 1`); `origin` names it in
    /// errors (ScenarioError naming the field).
    #[new]
    fn new(text: String, origin: String) -> PyResult<Self> {
        let scenario = skein_io::parse_scenario(&text, Path::new(&origin)).map_err(io_error)?;
        Ok(Self {
            text,
            origin,
            scenario,
        })
    }

    /// Validates a scenario given as a dict with the file's structure (what
    /// `Scenario.from_dict` and `with_` pass): errors name the field by its dotted
    /// path, and the text kept for the run directory is the table as TOML.
    #[staticmethod]
    fn from_dict(table: &Bound<'_, pyo3::types::PyDict>, origin: String) -> PyResult<Self> {
        let table =
            toml_table(table, "").map_err(|(field, why)| scenario_error(&origin, &field, &why))?;
        let scenario =
            skein_io::parse_scenario_table(table.clone(), Path::new(&origin)).map_err(io_error)?;
        let text =
            toml::to_string(&table).map_err(|e| scenario_error(&origin, "", &e.to_string()))?;
        Ok(Self {
            text,
            origin,
            scenario,
        })
    }

    #[getter]
    fn text(&self) -> &str {
        &self.text
    }

    #[getter]
    fn origin(&self) -> &str {
        &self.origin
    }

    #[getter]
    fn name(&self) -> &str {
        &self.scenario.name
    }

    #[getter]
    fn seed(&self) -> u64 {
        self.scenario.seed
    }

    #[getter]
    fn duration_s(&self) -> f64 {
        self.scenario.duration_s
    }

    #[getter]
    fn plant_rate_hz(&self) -> u32 {
        self.scenario.sim.plant_rate_hz
    }

    #[getter]
    fn control_rate_hz(&self) -> u32 {
        self.scenario.sim.control_rate_hz
    }

    /// The UAV ids in scenario order.
    fn uav_ids(&self) -> Vec<u32> {
        self.scenario.uavs.iter().map(|u| u.id).collect()
    }

    /// The file's TOML table as JSON text (the keys as written, for `to_dict`).
    fn table_json(&self) -> PyResult<String> {
        let table: toml::Table =
            toml::from_str(&self.text).map_err(|e| PyValueError::new_err(e.to_string()))?;
        serde_json::to_string(&table).map_err(|e| PyValueError::new_err(e.to_string()))
    }
}

impl ParsedScenario {
    fn with_seed(&self, seed: Option<u64>) -> skein_sim::Scenario {
        let mut s = self.scenario.clone();
        if let Some(seed) = seed {
            s.seed = seed;
        }
        s
    }
}

/// A value that cannot be a scenario value: its dotted path and why.
type Unfit = (String, String);

/// A Python dict as a TOML table; `at` is its dotted path, for errors.
fn toml_table(d: &Bound<'_, pyo3::types::PyDict>, at: &str) -> Result<toml::Table, Unfit> {
    let mut table = toml::Table::new();
    for (k, v) in d.iter() {
        let key: String = k
            .extract()
            .map_err(|_| (at.to_string(), format!("keys must be strings, got {k}")))?;
        let path = if at.is_empty() {
            key.clone()
        } else {
            format!("{at}.{key}")
        };
        table.insert(key, toml_value(&v, &path)?);
    }
    Ok(table)
}

/// A Python value as a TOML value (bool, int, float, str, list or tuple, dict;
/// NumPy scalars through int() and float()).
fn toml_value(v: &Bound<'_, PyAny>, at: &str) -> Result<toml::Value, Unfit> {
    use pyo3::types::{PyBool, PyDict, PyFloat, PyInt, PyList, PyString, PyTuple};
    let unfit = |why: String| (at.to_string(), why);
    if v.is_instance_of::<PyBool>() {
        return Ok(toml::Value::Boolean(
            v.is_truthy().map_err(|e| unfit(e.to_string()))?,
        ));
    }
    if v.is_instance_of::<PyInt>() {
        return v
            .extract::<i64>()
            .map(toml::Value::Integer)
            .map_err(|_| unfit(format!("{v} does not fit a 64-bit integer")));
    }
    if v.is_instance_of::<PyString>() {
        return v
            .extract::<String>()
            .map(toml::Value::String)
            .map_err(|e| unfit(e.to_string()));
    }
    if let Ok(d) = v.cast::<PyDict>() {
        return Ok(toml::Value::Table(toml_table(d, at)?));
    }
    if v.is_instance_of::<PyList>() || v.is_instance_of::<PyTuple>() {
        let mut items = Vec::new();
        for (i, x) in v.try_iter().map_err(|e| unfit(e.to_string()))?.enumerate() {
            let x = x.map_err(|e| unfit(e.to_string()))?;
            items.push(toml_value(&x, &format!("{at}[{i}]"))?);
        }
        return Ok(toml::Value::Array(items));
    }
    if !v.is_instance_of::<PyFloat>() {
        if let Ok(i) = v.extract::<i64>() {
            return Ok(toml::Value::Integer(i));
        }
    }
    if let Ok(f) = v.extract::<f64>() {
        return Ok(toml::Value::Float(f));
    }
    let kind = v
        .get_type()
        .name()
        .map_or_else(|_| "?".to_string(), |n| n.to_string());
    Err(unfit(format!(
        "a {kind} is not a scenario value (numbers, strings, booleans, lists and dicts are)"
    )))
}

fn summary_json(s: &Summary) -> PyResult<String> {
    serde_json::to_string(s).map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

fn rows_array<'py>(py: Python<'py>, rows: &[TrajectoryRow]) -> PyResult<Bound<'py, PyArray2<f64>>> {
    let mut flat = Vec::with_capacity(rows.len() * TRAJECTORY_COLUMN_COUNT);
    for r in rows {
        flat.extend_from_slice(&trajectory_values(r));
    }
    flat.into_pyarray(py)
        .reshape([rows.len(), TRAJECTORY_COLUMN_COUNT])
}

type EventTuple = (f64, u32, &'static str, Vec<u32>, Vec<u32>);

fn event_tuples(events: &[EventRow]) -> Vec<EventTuple> {
    events
        .iter()
        .map(|e| {
            (
                e.t_s,
                e.sender,
                e.kind.name(),
                e.receivers.clone(),
                e.lost.clone(),
            )
        })
        .collect()
}

/// A finished run: its summary, trajectory and events, in memory.
#[pyclass(module = "skein._skein", frozen)]
struct RunData {
    summary: Summary,
    memory: MemoryRecorder,
    text: String,
}

#[pymethods]
impl RunData {
    /// summary.json's document as JSON text.
    fn summary_json(&self) -> PyResult<String> {
        summary_json(&self.summary)
    }

    /// The trajectory as an (rows, 39) array in trajectory.csv's column order.
    fn trajectory<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows_array(py, &self.memory.rows)
    }

    /// The transmissions: (t_s, sender, kind, receivers, lost) per message.
    fn events(&self) -> Vec<EventTuple> {
        event_tuples(&self.memory.events)
    }

    /// Writes the run directory `skein run` writes (scenario.toml, trajectory.csv,
    /// events.csv, summary.json) from memory, byte for byte the same.
    fn write(&self, py: Python<'_>, out: PathBuf) -> PyResult<()> {
        py.detach(|| skein_cli::ops::write_run(&out, &self.text, &self.memory, &self.summary))
            .map_err(run_error)
    }
}

/// Runs `scenario` to the end (the GIL released), keeping everything in memory and,
/// with `out`, writing the run directory as `skein run` does (the same pipeline:
/// `skein_cli::ops::execute`).
#[pyfunction]
#[pyo3(signature = (scenario, seed=None, out=None))]
fn run(
    py: Python<'_>,
    scenario: &ParsedScenario,
    seed: Option<u64>,
    out: Option<PathBuf>,
) -> PyResult<RunData> {
    let mut sim = skein_cli::ops::simulation(scenario.with_seed(seed), Path::new(&scenario.origin))
        .map_err(io_error)?;
    let text = scenario.text.clone();
    py.detach(move || -> anyhow::Result<RunData> {
        let dir = out
            .as_deref()
            .map(|d| RunDir::create(d, &text))
            .transpose()?;
        let mut memory = MemoryRecorder::default();
        let summary = skein_cli::ops::execute(&mut sim, dir.as_ref(), &mut memory, |_| true)?;
        Ok(RunData {
            summary,
            memory,
            text,
        })
    })
    .map_err(run_error)
}

/// A simulation stepped from Python; it keeps its trajectory and events.
#[pyclass(module = "skein._skein")]
struct Stepper {
    sim: skein_sim::Simulation,
    memory: MemoryRecorder,
    text: String,
}

fn infallible<T>(r: Result<T, std::convert::Infallible>) -> T {
    match r {
        Ok(v) => v,
    }
}

#[pymethods]
impl Stepper {
    #[new]
    #[pyo3(signature = (scenario, seed=None))]
    fn new(scenario: &ParsedScenario, seed: Option<u64>) -> PyResult<Self> {
        let sim = skein_sim::Simulation::new(scenario.with_seed(seed))
            .map_err(|e| engine_error(&scenario.origin, e))?;
        Ok(Self {
            sim,
            memory: MemoryRecorder::default(),
            text: scenario.text.clone(),
        })
    }

    /// Up to `n` plant ticks (the GIL released); the ticks taken. Fewer when the
    /// run ends.
    fn step(&mut self, py: Python<'_>, n: u64) -> u64 {
        let (sim, memory) = (&mut self.sim, &mut self.memory);
        if n == 1 {
            // One tick: not worth releasing the GIL for.
            return u64::from(infallible(sim.step(memory)));
        }
        py.detach(|| {
            let mut taken = 0;
            while taken < n && infallible(sim.step(memory)) {
                taken += 1;
            }
            taken
        })
    }

    /// Steps until the simulated time reaches `t_s` (or the run ends); the ticks.
    fn run_until(&mut self, py: Python<'_>, t_s: f64) -> u64 {
        let (sim, memory) = (&mut self.sim, &mut self.memory);
        let dt = 1.0 / f64::from(sim.scenario().sim.plant_rate_hz);
        py.detach(|| {
            let mut taken = 0;
            while sim.time_s() < t_s - 0.5 * dt && infallible(sim.step(memory)) {
                taken += 1;
            }
            taken
        })
    }

    #[getter]
    fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    #[getter]
    fn is_finished(&self) -> bool {
        self.sim.is_finished()
    }

    #[getter]
    fn status(&self) -> Option<&'static str> {
        self.sim.status().map(|s| s.name())
    }

    #[getter]
    fn total_ticks(&self) -> u64 {
        self.sim.total_ticks()
    }

    fn uav_ids(&self) -> Vec<u32> {
        self.sim.uav_ids()
    }

    /// Every UAV's state now as an (uavs, 39) array in trajectory.csv's columns.
    fn snapshot<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows_array(py, &self.sim.snapshot())
    }

    fn summary_json(&self) -> PyResult<String> {
        summary_json(&self.sim.summary())
    }

    fn trajectory<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f64>>> {
        rows_array(py, &self.memory.rows)
    }

    fn events(&self) -> Vec<EventTuple> {
        event_tuples(&self.memory.events)
    }

    /// What has run so far, as a finished run's data.
    fn run_data(&self) -> RunData {
        RunData {
            summary: self.sim.summary(),
            memory: self.memory.clone(),
            text: self.text.clone(),
        }
    }

    /// A policy's world-frame acceleration (ENU, m/s²) for UAV `uav` from the next
    /// control step, or None to hand it back to the scenario's controller.
    fn set_policy_command(&mut self, uav: u32, accel_mps2: Option<[f64; 3]>) -> PyResult<()> {
        let a = accel_mps2.map(|a| nalgebra::Vector3::new(a[0], a[1], a[2]));
        if self.sim.set_policy_command(uav, a) {
            Ok(())
        } else if a.is_some_and(|a| !a.iter().all(|x| x.is_finite())) {
            Err(PyValueError::new_err(format!(
                "UAV {uav}: the acceleration command must be finite, got {accel_mps2:?}"
            )))
        } else {
            Err(PyValueError::new_err(format!(
                "no UAV {uav} in this scenario"
            )))
        }
    }

    /// The newest message UAV `uav` has from each in-neighbour, one row each:
    /// sender, stamp_s, kind (0 trigger, 1 monitor), δ̂ (x, y, z m; vx, vy, vz
    /// m/s), next_due_s. Only the paper's law's messages have this form; a
    /// law of another message type gives no rows here.
    fn latest_received(&self, uav: u32) -> PyResult<Vec<[f64; 10]>> {
        let msgs = self
            .sim
            .latest_received(uav)
            .ok_or_else(|| PyValueError::new_err(format!("no UAV {uav} in this scenario")))?;
        Ok(msgs
            .iter()
            .filter_map(|e| e.open::<skein_formation::StateMessage>().ok())
            .map(|m| {
                let d = m.delta_hat;
                let kind = match m.kind {
                    skein_sim::MessageKind::Trigger => 0.0,
                    skein_sim::MessageKind::Monitor => 1.0,
                };
                [
                    f64::from(m.sender),
                    m.stamp_s,
                    kind,
                    d[0],
                    d[1],
                    d[2],
                    d[3],
                    d[4],
                    d[5],
                    m.next_due_s,
                ]
            })
            .collect())
    }

    /// In-neighbours of UAV `uav` (whose messages it receives), in order.
    fn sources(&self, uav: u32) -> Vec<u32> {
        self.sim.sources_of(uav)
    }
}

/// `skein design`'s JSON document for `scenario`.
#[pyfunction]
fn design(scenario: &ParsedScenario) -> PyResult<String> {
    let doc = skein_cli::commands::design::design_json(&scenario.scenario)
        .map_err(|e| engine_error(&scenario.origin, e))?;
    Ok(doc.to_string())
}

/// A campaign (`skein sweep --seeds`) on all cores, the GIL released; writes its
/// files into `out` and returns aggregate.json's document as JSON text.
#[pyfunction]
#[pyo3(signature = (scenario, seeds, first_seed, vary, out))]
fn sweep(
    py: Python<'_>,
    scenario: &ParsedScenario,
    seeds: u64,
    first_seed: u64,
    vary: Vec<(String, Vec<f64>)>,
    out: PathBuf,
) -> PyResult<String> {
    let vary = vary
        .into_iter()
        .map(|(name, values)| Vary::new(&name, values))
        .collect::<Result<Vec<_>, _>>()
        .map_err(PyValueError::new_err)?;
    let base = scenario.scenario.clone();
    let origin = PathBuf::from(&scenario.origin);
    let done = py
        .detach(|| {
            run_campaign(
                &origin,
                &base,
                CampaignPlan {
                    first_seed,
                    count: seeds,
                    vary,
                    shard: None,
                    resume: false,
                },
                Some(out),
                true,
            )
        })
        .map_err(|e| PyValueError::new_err(format!("{e:#}")))?;
    Ok(done.aggregate.to_string())
}

/// The parameters a campaign can vary.
#[pyfunction]
fn vary_names() -> Vec<&'static str> {
    Vary::names()
}

/// `skein vehicles` as JSON text: every preset with its constants and sources.
#[pyfunction]
fn vehicles() -> PyResult<String> {
    serde_json::to_string(&skein_cli::commands::vehicles::preset_tables())
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

/// Draws the figures of the run directory `dir` (DIR/figures) and DIR/report.html,
/// as `skein plot` does.
#[pyfunction]
fn plot(py: Python<'_>, dir: PathBuf) -> PyResult<()> {
    py.detach(|| skein_cli::commands::plots::report(&dir))
        .map(|_| ())
        .map_err(|e| PyRuntimeError::new_err(format!("{e:#}")))
}

/// The text of a bundled scenario (`pair-hover-self`, `hover-yaw`,
/// `ring5-hover-self`).
#[pyfunction]
fn bundled_scenario(name: &str) -> PyResult<&'static str> {
    BUNDLED
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .ok_or_else(|| {
            let known: Vec<&str> = BUNDLED.iter().map(|(n, _)| *n).collect();
            PyValueError::new_err(format!("no bundled scenario {name:?}; known: {known:?}"))
        })
}

#[pymodule]
fn _skein(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("TRAJECTORY_COLUMNS", TRAJECTORY_COLUMNS.to_vec())?;
    m.add("EVENT_COLUMNS", skein_io::EVENT_COLUMNS.to_vec())?;
    m.add("ScenarioError", m.py().get_type::<ScenarioError>())?;
    m.add_class::<ParsedScenario>()?;
    m.add_class::<RunData>()?;
    m.add_class::<Stepper>()?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(design, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(vary_names, m)?)?;
    m.add_function(wrap_pyfunction!(vehicles, m)?)?;
    m.add_function(wrap_pyfunction!(plot, m)?)?;
    m.add_function(wrap_pyfunction!(bundled_scenario, m)?)?;
    m.add_class::<laws::PyObservation>()?;
    m.add_class::<member::Member>()?;
    m.add_class::<laws::PyMessage>()?;
    m.add_function(wrap_pyfunction!(laws::register_law, m)?)?;
    m.add_function(wrap_pyfunction!(laws::law_names, m)?)?;
    Ok(())
}
