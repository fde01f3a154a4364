//! One UAV of a distributed formation, for `python -m skein.agent`: the member
//! simulation `skein agent` steps (skein_sim's member mode), its messages in and
//! out as the runtime's authenticated wire frames (skein-wire: versioned,
//! HMAC-SHA256, replay-protected). The Python side owns the Zenoh session and
//! the real-time pacing; everything that decides the flight is here, the same
//! code as the Rust agent's.

use pyo3::exceptions::PyValueError;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use skein_law::Envelope;
use skein_sim::MemoryRecorder;
use skein_wire::{formation_id, Codec, Receiver};
use std::path::PathBuf;

/// A member simulation and its wire.
#[pyclass(module = "skein._skein")]
pub struct Member {
    sim: skein_sim::Simulation,
    memory: MemoryRecorder,
    text: String,
    codec: Codec,
    receiver: Receiver,
    seq_base: u64,
    published: u64,
    delivered: u64,
    refused: u64,
}

fn infallible<T>(r: Result<T, std::convert::Infallible>) -> T {
    match r {
        Ok(v) => v,
    }
}

#[pymethods]
impl Member {
    /// UAV `uav` of `scenario` (a `ParsedScenario`), messages under the
    /// formation's `key`; sequence numbers start above `seq_base` (the process's
    /// start in µs since the Unix epoch, as the Rust agent's).
    #[new]
    fn new(
        scenario: &crate::ParsedScenario,
        uav: u32,
        key: &[u8],
        seq_base: u64,
    ) -> PyResult<Self> {
        let sim = skein_sim::Simulation::member(scenario.with_seed(None), uav)
            .map_err(|e| crate::engine_error(&scenario.origin, e))?;
        let codec = Codec::new(formation_id(&scenario.scenario.name), key)
            .map_err(|e| PyValueError::new_err(format!("formation key: {e}")))?;
        Ok(Self {
            sim,
            memory: MemoryRecorder::default(),
            text: scenario.text.clone(),
            receiver: Receiver::new(codec.clone()),
            codec,
            seq_base,
            published: 0,
            delivered: 0,
            refused: 0,
        })
    }

    /// The UAVs this one hears, and those that hear it.
    fn sources(&self) -> Vec<u32> {
        self.sim.member_sources()
    }

    fn receivers(&self) -> Vec<u32> {
        self.sim.member_receivers()
    }

    #[getter]
    fn time_s(&self) -> f64 {
        self.sim.time_s()
    }

    #[getter]
    fn plant_dt_s(&self) -> f64 {
        1.0 / self.sim.scenario().sim.plant_rate_hz as f64
    }

    /// A frame from the network, sent on UAV `key_sender`'s key expression:
    /// "delivered", "lost", "jammed" (the scenario's link and attack models on
    /// this side), "not_a_neighbour", "wrong_key" or the wire's refusal.
    fn deliver(&mut self, frame: &[u8], key_sender: u32) -> String {
        let outcome = match self.receiver.accept(frame) {
            Err(reject) => reject.name().to_string(),
            Ok(msg) if msg.header.sender != key_sender => "wrong_key".to_string(),
            Ok(msg) => match self.sim.deliver(&msg) {
                Some(skein_net::LinkOutcome::Delivered) => "delivered".to_string(),
                Some(skein_net::LinkOutcome::Lost) => "lost".to_string(),
                Some(skein_net::LinkOutcome::Jammed) => "jammed".to_string(),
                None => "not_a_neighbour".to_string(),
            },
        };
        if outcome == "delivered" {
            self.delivered += 1;
        } else {
            self.refused += 1;
        }
        outcome
    }

    /// Steps the plant ticks due by simulated time `t_s` (the GIL kept: the law
    /// may be a Python one); false once the run is over.
    fn step_to(&mut self, t_s: f64) -> bool {
        while self.sim.time_s() < t_s - 1e-12 {
            if !infallible(self.sim.step(&mut self.memory)) {
                return false;
            }
        }
        !self.sim.is_finished()
    }

    /// The frames this UAV broadcast since the last call, to publish.
    fn take_frames<'py>(&mut self, py: Python<'py>) -> Vec<Bound<'py, PyBytes>> {
        let out: Vec<Envelope> = self.sim.take_outbox();
        out.iter()
            .map(|msg| {
                let mut wire = *msg;
                wire.header.seq = self.seq_base + msg.header.seq;
                self.published += 1;
                PyBytes::new(py, &self.codec.encode(&wire))
            })
            .collect()
    }

    /// published, delivered and refused frames.
    fn counters(&self) -> (u64, u64, u64) {
        (self.published, self.delivered, self.refused)
    }

    fn summary_json(&self) -> PyResult<String> {
        crate::summary_json(&self.sim.summary())
    }

    /// Writes this UAV's run directory (scenario.toml, trajectory.csv,
    /// events.csv, summary.json), as `skein agent` does.
    fn write(&self, out: PathBuf) -> PyResult<()> {
        skein_cli::ops::write_run(&out, &self.text, &self.memory, &self.sim.summary())
            .map_err(crate::run_error)
    }
}
