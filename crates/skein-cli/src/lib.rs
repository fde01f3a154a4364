//! The `skein` command as a library: every command's arguments and work
//! ([`commands`]) over the layer they share ([`ops`]: one run pipeline), so that
//! tests and bindings call the same functions the command line does.

// The commands' doc comments are clap's `--help` text, read in a terminal: plain
// text whose `[attack]` sections and `<scenario name>` placeholders are not
// rustdoc's links and HTML.
#![allow(rustdoc::broken_intra_doc_links, rustdoc::invalid_html_tags)]

pub mod cli;
pub mod commands;
pub mod ops;
