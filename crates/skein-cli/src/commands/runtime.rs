//! `skein agent`, `skein launch` and `skein serve`: forwarded to the skein-runtime
//! executable.

use anyhow::Result;
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(clap::Args)]
#[command(disable_help_flag = true)]
pub struct Args {
    #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
    pub args: Vec<String>,
}

/// `skein agent` and `skein launch` run the skein-runtime executable, which holds
/// the Zenoh dependency so that this one builds without it (ARCHITECTURE.md). It is
/// looked for next to this executable, then on the PATH.
pub fn forward(command: &str, args: &[String]) -> Result<ExitCode> {
    let name = format!("skein-runtime{}", std::env::consts::EXE_SUFFIX);
    let beside = std::env::current_exe()
        .ok()
        .and_then(|p| p.parent().map(|d| d.join(&name)))
        .filter(|p| p.is_file());
    let exe = beside.unwrap_or_else(|| PathBuf::from(&name));
    let status = std::process::Command::new(&exe)
        .arg(command)
        .args(args)
        .status()
        .map_err(|e| {
            anyhow::anyhow!(
                "`skein {command}` needs the skein-runtime executable ({e}); build it with \
                 `cargo build --release -p skein-runtime` (it lands next to `skein`) or install \
                 it with `cargo install --path crates/skein-runtime`"
            )
        })?;
    Ok(match status.code() {
        Some(c) => ExitCode::from(u8::try_from(c).unwrap_or(2)),
        None => ExitCode::from(2),
    })
}
