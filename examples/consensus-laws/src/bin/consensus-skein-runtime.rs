//! `consensus-skein-runtime`: the distributed runtime (`consensus-skein agent`,
//! `launch`, `serve`) with the two consensus laws.

fn main() -> std::process::ExitCode {
    skein_runtime::cli::main_with(consensus_laws::registry())
}
