//! The `skein` command as a library: every command's arguments and work
//! ([`commands`]), so that tests and bindings call the same functions the
//! command line does.

pub mod commands;
