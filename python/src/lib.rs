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
use skein_io::{
    trajectory_values, write_summary_atomic, CsvTrajectoryWriter, IoError, TRAJECTORY_COLUMNS,
    TRAJECTORY_COLUMN_COUNT,
};
use skein_sim::{EventRow, MemoryRecorder, Recorder, Summary, TrajectoryRow};
use std::path::{Path, PathBuf};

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
    scenario_error(origin, &e.field, &e.message)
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

/// TOML text from a JSON document of a table (what `Scenario.from_dict` passes).
#[pyfunction]
fn toml_from_json(json: &str) -> PyResult<String> {
    let value: serde_json::Value =
        serde_json::from_str(json).map_err(|e| PyValueError::new_err(e.to_string()))?;
    let table: toml::Table = serde_json::from_value(value)
        .map_err(|e| scenario_error("<dict>", "", &format!("not a TOML table: {e}")))?;
    toml::to_string(&table).map_err(|e| scenario_error("<dict>", "", &e.to_string()))
}

/// Rows and events in memory, and optionally the CSV files as `skein run` writes
/// them (the same writer, so the same bytes).
struct Tee {
    memory: MemoryRecorder,
    csv: Option<CsvTrajectoryWriter>,
}

impl Recorder for Tee {
    type Error = IoError;
    fn record(&mut self, row: &TrajectoryRow) -> Result<(), IoError> {
        self.memory.rows.push(*row);
        self.csv.as_mut().map_or(Ok(()), |w| w.record(row))
    }
    fn event(&mut self, event: &EventRow) -> Result<(), IoError> {
        self.memory.events.push(event.clone());
        self.csv.as_mut().map_or(Ok(()), |w| w.event(event))
    }
}

/// The run directory's files before the run: the scenario copy and the CSV writer.
fn open_run_dir(out: &Path, text: &str) -> Result<CsvTrajectoryWriter, IoError> {
    std::fs::create_dir_all(out).map_err(|source| IoError::Write {
        path: out.to_path_buf(),
        source,
    })?;
    let copy = out.join("scenario.toml");
    std::fs::write(&copy, text).map_err(|source| IoError::Write { path: copy, source })?;
    CsvTrajectoryWriter::create_with_events(&out.join("trajectory.csv"), &out.join("events.csv"))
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
        .map(|e| (e.t_s, e.sender, e.kind, e.receivers.clone(), e.lost.clone()))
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
        py.detach(|| -> Result<(), IoError> {
            let mut w = open_run_dir(&out, &self.text)?;
            for r in &self.memory.rows {
                w.record(r)?;
            }
            for e in &self.memory.events {
                w.event(e)?;
            }
            w.finish()?;
            write_summary_atomic(&out.join("summary.json"), &self.summary)
        })
        .map_err(io_error)
    }
}

/// Runs `scenario` to the end (the GIL released), keeping everything in memory and,
/// with `out`, writing the run directory as `skein run` does.
#[pyfunction]
#[pyo3(signature = (scenario, seed=None, out=None))]
fn run(
    py: Python<'_>,
    scenario: &ParsedScenario,
    seed: Option<u64>,
    out: Option<PathBuf>,
) -> PyResult<RunData> {
    let mut sim = skein_sim::Simulation::new(scenario.with_seed(seed))
        .map_err(|e| engine_error(&scenario.origin, e))?;
    let text = scenario.text.clone();
    py.detach(move || -> Result<RunData, IoError> {
        let csv = match &out {
            Some(dir) => Some(open_run_dir(dir, &text)?),
            None => None,
        };
        let mut tee = Tee {
            memory: MemoryRecorder::default(),
            csv,
        };
        let result = sim.run(&mut tee, |_| true);
        let summary = match result {
            Ok(s) => s,
            Err(e) => {
                // Keep what was written and say why the run stopped.
                let mut s = sim.summary();
                s.status = skein_sim::Outcome::Aborted;
                s.status_detail = Some(e.to_string());
                if let (Some(dir), Some(w)) = (&out, tee.csv.take()) {
                    let _ = w.finish();
                    write_summary_atomic(&dir.join("summary.json"), &s)?;
                }
                return Err(e);
            }
        };
        if let (Some(dir), Some(w)) = (&out, tee.csv.take()) {
            w.finish()?;
            write_summary_atomic(&dir.join("summary.json"), &summary)?;
        }
        Ok(RunData {
            summary,
            memory: tee.memory,
            text,
        })
    })
    .map_err(io_error)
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
    /// m/s), next_due_s.
    fn latest_received(&self, uav: u32) -> PyResult<Vec<[f64; 10]>> {
        let msgs = self
            .sim
            .latest_received(uav)
            .ok_or_else(|| PyValueError::new_err(format!("no UAV {uav} in this scenario")))?;
        Ok(msgs
            .iter()
            .map(|m| {
                let d = m.delta_hat;
                let kind = match m.kind {
                    skein_formation::message::MessageKind::Trigger => 0.0,
                    skein_formation::message::MessageKind::Monitor => 1.0,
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
    m.add_function(wrap_pyfunction!(toml_from_json, m)?)?;
    m.add_function(wrap_pyfunction!(run, m)?)?;
    m.add_function(wrap_pyfunction!(design, m)?)?;
    m.add_function(wrap_pyfunction!(sweep, m)?)?;
    m.add_function(wrap_pyfunction!(vary_names, m)?)?;
    m.add_function(wrap_pyfunction!(vehicles, m)?)?;
    m.add_function(wrap_pyfunction!(plot, m)?)?;
    m.add_function(wrap_pyfunction!(bundled_scenario, m)?)?;
    Ok(())
}
