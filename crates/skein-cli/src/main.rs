//! `skein` with the built-in laws (the command itself is [`skein_cli::cli`]).

fn main() -> std::process::ExitCode {
    skein_cli::cli::main_with(skein_sim::laws::Registry::builtin())
}
