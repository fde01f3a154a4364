//! What the engine hands out while it runs, and the trait that receives it.

use nalgebra::Vector3;

/// One logged sample of one UAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrajectoryRow {
    pub t_s: f64,
    pub uav: u32,
    pub position_m: Vector3<f64>,
    pub velocity_mps: Vector3<f64>,
    pub roll_rad: f64,
    pub pitch_rad: f64,
    pub yaw_rad: f64,
    /// Body rates p, q, r (NaN on the point-mass plant, which has no rotation).
    pub body_rates_radps: Vector3<f64>,
    /// Rotor speeds (NaN on the point-mass plant).
    pub rotor_speeds_radps: [f64; 4],
    pub accel_cmd_mps2: Vector3<f64>,
    pub roll_cmd_rad: f64,
    pub pitch_cmd_rad: f64,
    pub yaw_cmd_rad: f64,
    pub thrust_cmd_n: f64,
    /// Reference position of this UAV: leader position plus its offset.
    pub ref_position_m: Vector3<f64>,
    pub ref_velocity_mps: Vector3<f64>,
    /// Measured (noisy) position the controller saw.
    pub measured_position_m: Vector3<f64>,
    /// ‖p_i − p_0 − q_i‖ from the true state.
    pub formation_error_m: f64,
    /// Total wind (mean plus gust) acting on the UAV.
    pub wind_mps: Vector3<f64>,
    /// Energy used so far, all parts (J).
    pub energy_j: f64,
}

/// One transmission on the network.
#[derive(Debug, Clone, PartialEq)]
pub struct EventRow {
    pub t_s: f64,
    pub sender: u32,
    /// `trigger` (held control updated) or `monitor` (continuous data for the event rule).
    pub kind: &'static str,
    /// UAVs whose link delivers it (after its latency).
    pub receivers: Vec<u32>,
    /// UAVs whose link lost it.
    pub lost: Vec<u32>,
}

/// Receives the trajectory and the transmissions as the run goes. Implemented by
/// file writers at the edge.
pub trait Recorder {
    type Error;
    fn record(&mut self, row: &TrajectoryRow) -> Result<(), Self::Error>;
    /// A transmission; ignored unless the recorder cares.
    fn event(&mut self, _event: &EventRow) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// Discards everything (benchmarks, validation runs).
#[derive(Debug, Default, Clone, Copy)]
pub struct NullRecorder;

impl Recorder for NullRecorder {
    type Error = std::convert::Infallible;
    fn record(&mut self, _row: &TrajectoryRow) -> Result<(), Self::Error> {
        Ok(())
    }
}

/// Keeps every row and event in memory (tests, small studies).
#[derive(Debug, Default, Clone)]
pub struct MemoryRecorder {
    pub rows: Vec<TrajectoryRow>,
    pub events: Vec<EventRow>,
}

impl Recorder for MemoryRecorder {
    type Error = std::convert::Infallible;
    fn record(&mut self, row: &TrajectoryRow) -> Result<(), Self::Error> {
        self.rows.push(*row);
        Ok(())
    }

    fn event(&mut self, event: &EventRow) -> Result<(), Self::Error> {
        self.events.push(event.clone());
        Ok(())
    }
}
