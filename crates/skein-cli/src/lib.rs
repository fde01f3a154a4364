//! The `skein` command as a library: every command's arguments and work
//! ([`commands`]) over the layer they share ([`ops`]: one run pipeline), so that
//! tests and bindings call the same functions the command line does.

pub mod cli;
pub mod commands;
pub mod ops;
