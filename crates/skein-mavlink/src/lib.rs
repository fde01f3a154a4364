//! MAVLink for Skein (the common dialect, MAVLink 2 with optional signing):
//! frames between Skein's ENU/FLU and the autopilots' NED/FRD, Skein's values as
//! MAVLink messages, simulated UAVs as MAVLink systems ([`server`]), and the link
//! through which `skein agent --vehicle mavlink:…` flies a real vehicle
//! ([`bridge`]). The only crate that depends on mavlink. See docs/mavlink.md.

pub mod bridge;
pub mod frames;
pub mod identity;
pub mod link;
pub mod messages;
pub mod server;
pub mod udp;
