//! `skein-runtime`: the distributed runtime's commands with the built-in laws
//! (the command itself is [`skein_runtime::cli`]).

fn main() -> std::process::ExitCode {
    skein_runtime::cli::main_with(skein_sim::laws::Registry::builtin())
}
