//! `consensus-skein`: Skein's command line with the two consensus laws beside the
//! built-in ones.

fn main() -> std::process::ExitCode {
    skein_cli::cli::main_with(consensus_laws::registry())
}
