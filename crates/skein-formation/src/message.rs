//! What a UAV sends its neighbours. A plain value: the runtime crates give it a wire
//! format of their own; here it only has to carry what a receiver needs to rebuild
//! its consensus error (control notes: estimate, held control, timestamp, sequence).

/// Why a message was sent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageKind {
    /// A trigger instant: the sender updated its held control.
    Trigger,
    /// Continuous monitoring data for the event trigger (no control update).
    Monitor,
}

impl MessageKind {
    /// Its name in events.csv, the MCAP log and Python.
    pub fn name(self) -> &'static str {
        match self {
            MessageKind::Trigger => "trigger",
            MessageKind::Monitor => "monitor",
        }
    }

    /// The kind named `name` (the inverse of [`MessageKind::name`]).
    pub fn from_name(name: &str) -> Option<Self> {
        [MessageKind::Trigger, MessageKind::Monitor]
            .into_iter()
            .find(|k| k.name() == name)
    }
}

impl std::fmt::Display for MessageKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// One broadcast from UAV `sender`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateMessage {
    pub sender: u32,
    /// Increases by one per message of this sender; receivers drop older ones.
    pub seq: u64,
    /// Sender's time at which the contents hold.
    pub stamp_s: f64,
    pub kind: MessageKind,
    /// δ̂ = X̂ − X_0 − q: estimated formation error, position then velocity.
    pub delta_hat: [f64; 6],
    /// The sender's consensus error z at its last trigger (for the paper's Eq 27).
    pub z: [f64; 6],
    /// The sender's held feedback acceleration η1 K1 z(t_k) (world frame).
    pub feedback_mps2: [f64; 3],
    /// Ỹ = Y − C X̂, the sender's output error.
    pub output_error_m: [f64; 3],
    /// The sender promises its next message by this time (its trigger schedule or
    /// heartbeat); a receiver that has heard nothing well after it is cut off.
    pub next_due_s: f64,
}
