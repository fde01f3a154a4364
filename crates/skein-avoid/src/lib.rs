//! Obstacle and inter-UAV collision avoidance (paper §3.1).
//!
//! - [`world`]: obstacles (columns, spheres, boxes) with exact signed clearances
//!   and a grid index, so queries stay cheap in forests of thousands of columns;
//! - [`field`]: seeded random obstacle fields for campaigns;
//! - [`qp`]: the small dense quadratic program of the safety filter;
//! - [`avoid`]: the per-UAV avoider: Khatib-style artificial potential field, the
//!   control-barrier-function filter, stall detection and a deterministic escape.
//!
//! Pure and deterministic: positions, velocities and the nominal command come in,
//! an acceleration command goes out.

pub mod avoid;
pub mod field;
pub mod plan;
pub mod qp;
pub mod world;

pub use avoid::{AvoidanceConfig, AvoidanceMethod, AvoidanceOutput, Avoider, Kinematics};
pub use field::{RandomField, RandomFieldError};
pub use plan::{PlannerMode, Roadmap, Route};
pub use world::{Obstacle, ObstacleError, ObstacleMap, Proximity};
