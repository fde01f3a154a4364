//! Any bytes into the scenario parser: it must return a scenario or an error, never
//! panic; a scenario it accepts must build an engine (or be refused with an error).
#![no_main]

use libfuzzer_sys::fuzz_target;
use std::path::Path;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(scenario) = skein_io::parse_scenario(text, Path::new("fuzz.toml")) {
        let _ = skein_sim::Simulation::new(scenario);
    }
});
