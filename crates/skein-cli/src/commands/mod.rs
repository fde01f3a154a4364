//! One module per `skein` command: its arguments (a clap `Args` struct) and what
//! it does (`exec`), with the work in functions a test or a binding can call.

pub mod bench;
pub mod campaign;
pub mod compare;
pub mod design;
pub mod export;
pub mod plots;
pub mod run;
pub mod runtime;
pub mod sweep;
pub mod validate;
pub mod vehicles;
