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

/// `skein agent`, `skein launch` and `skein serve` run the skein-runtime
/// executable, which holds the Zenoh dependency so that this one builds without
/// it (ARCHITECTURE.md). It is looked for next to this executable as
/// `<this executable>-runtime` (a crate with laws of its own ships its pair,
/// say `consensus-skein` and `consensus-skein-runtime`), then as
/// `skein-runtime`, then on the PATH. On Unix this process becomes it (exec): a signal a supervisor sends to
/// this PID (SIGTERM, SIGINT, SIGHUP) reaches the runtime, which stops cleanly,
/// and the exit status is the runtime's own.
pub fn forward(command: &str, args: &[String]) -> Result<ExitCode> {
    let suffix = std::env::consts::EXE_SUFFIX;
    let name = format!("skein-runtime{suffix}");
    let me = std::env::current_exe().ok();
    let paired = me.as_ref().and_then(|p| {
        let stem = p.file_stem()?.to_str()?;
        Some(p.with_file_name(format!("{stem}-runtime{suffix}")))
    });
    let beside = (paired.into_iter())
        .chain(me.as_ref().and_then(|p| p.parent().map(|d| d.join(&name))))
        .find(|p| p.is_file());
    let exe = beside.unwrap_or_else(|| PathBuf::from(&name));
    let mut cmd = std::process::Command::new(&exe);
    cmd.arg(command).args(args);
    let missing = |e: std::io::Error| {
        anyhow::anyhow!(
            "`skein {command}` needs the skein-runtime executable ({e}); build it with \
             `cargo build --release -p skein-runtime` (it lands next to `skein`) or install \
             it with `cargo install --path crates/skein-runtime`"
        )
    };
    #[cfg(unix)]
    {
        use std::os::unix::process::CommandExt;
        // Returns only if the exec failed.
        Err(missing(cmd.exec()))
    }
    #[cfg(not(unix))]
    {
        let status = cmd.status().map_err(missing)?;
        Ok(match status.code() {
            Some(c) => ExitCode::from(u8::try_from(c).unwrap_or(2)),
            None => ExitCode::from(2),
        })
    }
}
