//! A law of one's own, registered by name and flown from a scenario file: its
//! messages go through the scenario's network model like the paper's (loss at the
//! configured rate, nothing delivered inside a denial-of-service window), the
//! event log counts them, the radio charges their real size, and what the law is
//! given holds nothing of another UAV.

use serde::Deserialize;
use skein_law::{Avoid, Law, Observation, Received, Step};
use skein_sim::laws::{LawContext, LawSetup, RegisteredLaw, Registry};
use skein_sim::record::MemoryRecorder;
use skein_sim::Simulation;
use std::path::Path;
use std::sync::{Arc, Mutex};

/// Broadcasts its step count and time every step and flies to its slot; the
/// instrument (shared across clones) notes what it received and when.
#[derive(Debug, Clone)]
struct Beacon {
    id: u32,
    gain_per_s2: f64,
    steps: u64,
    last_t_s: f64,
    heard: Arc<Mutex<Vec<Heard>>>,
}

#[derive(Debug, Clone, Copy)]
struct Heard {
    to: u32,
    from: u32,
    sent_s: f64,
    /// The receiver's next control step: when the message reached the law.
    received_s: f64,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct BeaconParams {
    gain_per_s2: f64,
}

static INSTRUMENT: Mutex<Option<Arc<Mutex<Vec<Heard>>>>> = Mutex::new(None);

impl Law for Beacon {
    type Message = [f64; 2];

    fn step(&mut self, obs: &Observation<'_>, _avoid: &mut Avoid<'_, '_>) -> Step<[f64; 2]> {
        // Everything a law is given, by name: a field added to the observation
        // fails to compile here until this test says what it is.
        let Observation {
            uav_id,
            t_s,
            dt_s,
            measured_position_m: _,
            position_estimate_m,
            velocity_estimate_mps,
            disturbance_estimate_mps2: _,
            slot,
            leader: _,
            leader_accel_ahead_mps2: _,
            landing_spot_m: _,
        } = *obs;
        assert_eq!(uav_id, self.id);
        assert!(dt_s > 0.0);
        self.steps += 1;
        self.last_t_s = t_s;
        let e = position_estimate_m - slot.position_m;
        let accel = -self.gain_per_s2 * e - 2.0 * velocity_estimate_mps;
        // One message of UAV 2 carries a NaN: its receiver refuses it, counted.
        let count = if self.id == 2 && self.steps == 100 {
            f64::NAN
        } else {
            self.steps as f64
        };
        Step::command(accel).broadcasting([count, t_s])
    }

    fn receive(&mut self, msg: &Received<[f64; 2]>) {
        assert_eq!(msg.message[1], msg.header.stamp_s);
        self.heard.lock().unwrap().push(Heard {
            to: self.id,
            from: msg.header.sender,
            sent_s: msg.header.stamp_s,
            received_s: self.last_t_s + 1e-3,
        });
    }
}

impl RegisteredLaw for Beacon {
    type Params = BeaconParams;

    fn new(p: &BeaconParams, _cx: &LawContext<'_>, setup: &LawSetup<'_>) -> Result<Self, String> {
        if p.gain_per_s2 <= 0.0 {
            return Err(format!(
                "gain_per_s2 must be positive, got {}",
                p.gain_per_s2
            ));
        }
        let heard = INSTRUMENT.lock().unwrap().clone().unwrap_or_default();
        Ok(Self {
            id: setup.id(),
            gain_per_s2: p.gain_per_s2,
            steps: 0,
            last_t_s: 0.0,
            heard,
        })
    }
}

fn install() {
    let mut r = Registry::builtin();
    r.register::<Beacon>("beacon");
    skein_sim::laws::install(r);
}

const SCENARIO: &str = r#"
schema = 1
name = "beacon-pair"
duration_s = 20.0
seed = 11

[sim]
plant = "double-integrator"
plant_rate_hz = 1000
control_rate_hz = 1000
log_rate_hz = 10
settle_s = 10.0

[leader]
kind = "hover"
position_m = [0.0, 0.0, 5.0]

[controller]
kind = "beacon"

[controller.params]
gain_per_s2 = 2.0

[[uav]]
id = 1
start_m = [0.0, 1.0, 5.0]
offset_m = [0.0, 1.0, 0.0]
leader_gain = 1.0

[[uav]]
id = 2
start_m = [0.0, -1.0, 5.0]
offset_m = [0.0, -1.0, 0.0]
leader_gain = 0.0

[network]
links = [[1, 2], [2, 1]]
latency_ms = 2.0
loss = 0.2

[attack]
kind = "windows"
windows_s = [[5.0, 8.0]]
"#;

/// The test runs one scenario and checks everything on it (one process-wide
/// registry and instrument).
#[test]
fn a_registered_law_flies_through_the_network_model() {
    install();
    let heard = Arc::new(Mutex::new(Vec::new()));
    *INSTRUMENT.lock().unwrap() = Some(heard.clone());
    let scenario = skein_io::parse_scenario(SCENARIO, Path::new("beacon.toml")).unwrap();
    let mut sim = Simulation::new(scenario).unwrap();
    let mut rec = MemoryRecorder::default();
    let summary = sim.run(&mut rec, |_| true).unwrap();
    let heard = heard.lock().unwrap().clone();

    // Loss: outside the window, each of the 2 × 17 000 messages is lost with
    // probability 0.2; the lost fraction lies within 4.5 σ of it.
    let outside: Vec<_> = (rec.events.iter())
        .filter(|e| !(5.0..8.0).contains(&e.t_s))
        .collect();
    let sent = outside.len() as f64;
    let lost = outside.iter().filter(|e| !e.lost.is_empty()).count() as f64;
    let sigma = (0.2 * 0.8 / sent).sqrt();
    assert!(sent > 30_000.0, "{sent}");
    assert!(
        (lost / sent - 0.2).abs() < 4.5 * sigma,
        "lost {lost} of {sent}: {:.4} against 0.2 ± {:.4}",
        lost / sent,
        4.5 * sigma
    );
    // What the event log says was delivered is what the laws received.
    // (Sent before the last 10 ms, so that it had time to arrive.)
    let delivered = (rec.events.iter())
        .filter(|e| e.t_s < 19.99 && !e.receivers.is_empty())
        .count();
    let arrived = heard.iter().filter(|h| h.sent_s < 19.99).count();
    let refused: u64 = summary.uavs.iter().map(|u| u.undecodable_messages).sum();
    let nan_delivered = rec
        .events
        .iter()
        .any(|e| e.sender == 2 && (e.t_s - 0.099).abs() < 1e-9 && !e.receivers.is_empty());
    assert!(nan_delivered, "seed 11 delivers UAV 2's 100th message");
    assert_eq!(refused, 1);
    assert_eq!(delivered, arrived + refused as usize);
    // The denial window: nothing reaches a law inside it, and nothing sent in it
    // arrives later.
    let inside = |t: f64| (5.0 + 0.003..8.0).contains(&t);
    assert!(!heard.iter().any(|h| inside(h.received_s)));
    assert!(!heard.iter().any(|h| (5.0..8.0).contains(&h.sent_s)));
    assert!(heard.iter().all(|h| h.from != h.to));
    // Counted as messages, charged at their real size: 62 + 16 bytes each.
    let f = summary.formation.as_ref().unwrap();
    assert_eq!(f.transmissions_total as usize, rec.events.len());
    let u1 = &summary.uavs[0];
    let tx_j = u1.energy_radio_tx_j;
    let per_message = 1.9e-6 * 78.0 + 266e-6;
    let n1 = rec.events.iter().filter(|e| e.sender == 1).count() as f64;
    assert!((tx_j - n1 * per_message).abs() < 1e-9 * tx_j, "{tx_j}");
    // It flew: both UAVs at their slots.
    let ss = f.formation_error_ss_max_m.unwrap();
    assert!(ss < 0.01, "{ss}");

    // A wrong parameter type names the field; an unknown law lists the registered.
    let bad = SCENARIO.replace("gain_per_s2 = 2.0", "gain_per_s2 = \"fast\"");
    let e = skein_io::parse_scenario(&bad, Path::new("beacon.toml")).unwrap_err();
    assert!(
        e.to_string()
            .contains("field `controller.params.gain_per_s2`: invalid type: string \"fast\""),
        "{e}"
    );
    let bad = SCENARIO.replace("kind = \"beacon\"", "kind = \"beacon2\"");
    let e = skein_io::parse_scenario(&bad, Path::new("beacon.toml")).unwrap_err();
    assert!(
        e.to_string().contains(
            "field `controller.kind`: no law named `beacon2` is registered (registered: beacon, formation, leader-follower, pid)"
        ),
        "{e}"
    );
    let bad = SCENARIO.replace("gain_per_s2 = 2.0", "gain_per_s2 = -1.0");
    let e = Simulation::new(skein_io::parse_scenario(&bad, Path::new("b.toml")).unwrap());
    assert!(e
        .unwrap_err()
        .to_string()
        .contains("controller.params`: UAV 1: gain_per_s2 must be positive"),);
}
