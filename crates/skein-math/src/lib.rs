//! Pure numerical building blocks for Skein: rotations and frames (paper Eqs 1–4),
//! fixed-step integration, and small linear-systems tools (exact discretisation,
//! Lyapunov equations, observer gains).
//!
//! Nothing in this crate performs I/O, reads a clock or keeps global state
//! (beyond std's cached answer to which instructions the processor has, [`isa`]).

pub mod integrate;
pub mod isa;
pub mod lti;
pub mod reference;
pub mod riccati;
pub mod rotation;

pub use nalgebra;

/// Standard gravity, m/s² (ISO 80000-3 / CGPM 1901 conventional value).
pub const STANDARD_GRAVITY_MPS2: f64 = 9.80665;
