//! The simulation layer: a typed [`Scenario`], the fixed-step multi-rate engine
//! ([`Simulation`]), run metrics and the [`Recorder`] trait through which the engine
//! hands out its trajectory. Pure: no files, clocks or printing — the caller injects
//! a recorder and a progress callback.

pub mod engine;
pub mod metrics;
pub mod named;
pub mod proximity;
pub mod record;
pub mod scenario;
pub mod sensor;
pub mod status;
pub mod vehicle_link;

pub use engine::{run_together, CollisionWith, DivergedBecause, Outcome, RunStatus, Simulation};
pub use metrics::{AvoidanceSummary, CollisionReport, FormationSummary, Summary, UavSummary};
pub use named::{ChosenGain, FlownTrigger, Named};
pub use record::{
    EventRow, MemoryRecorder, MessageKind, NullRecorder, Recorder, Tee, TeeError, TrajectoryRow,
};
pub use scenario::laws;
pub use scenario::{
    AttackSpec, AvoidanceSpec, ControllerKind, ControllerSpec, DesignMargins, DisturbanceSpec,
    FieldSpec, FormationSpec, MarginShortfall, NetworkSpec, ObserverInput, PlantKind, Scenario,
    ScenarioError, SimConfig, UavSpec,
};
pub use vehicle_link::{
    AutopilotParams, ExternalState, MissionItem, MissionProgress, ModeChange, OffboardSetpoint,
    VehicleCommand, VehicleMode, VehicleTelemetry,
};

/// Version of the scenario format and of summary.json.
pub const SCHEMA_VERSION: u32 = 1;
