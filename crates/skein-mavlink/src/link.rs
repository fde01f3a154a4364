//! Opening MAVLink connections the way Skein uses them: MAVLink 2 out, any
//! version in, optional MAVLink 2 signing, a reader thread per connection.

use mavlink::dialects::common::MavMessage;
use mavlink::{MavConnection, MavHeader};
use std::sync::mpsc;
use std::sync::Arc;
use std::time::Instant;

pub type Connection = mavlink::Connection<MavMessage>;

/// A message as it came in, stamped on arrival.
#[derive(Debug, Clone)]
pub struct Incoming {
    pub header: MavHeader,
    pub message: MavMessage,
    pub at: Instant,
}

/// MAVLink 2 signing: the 32-byte secret shared with the other end, this link's id.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Signing {
    pub secret_key: [u8; 32],
    pub link_id: u8,
}

/// A signing key file: 64 hexadecimal digits (32 bytes), whitespace ignored.
pub fn read_signing_key(path: &std::path::Path) -> Result<[u8; 32], String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let t = text.trim();
    if t.len() != 64 {
        return Err(format!(
            "{}: a MAVLink signing key is 64 hexadecimal digits, got {} characters",
            path.display(),
            t.len()
        ));
    }
    let mut key = [0u8; 32];
    for (i, k) in key.iter_mut().enumerate() {
        *k = u8::from_str_radix(&t[2 * i..2 * i + 2], 16)
            .map_err(|_| format!("{}: not hexadecimal at character {}", path.display(), 2 * i))?;
    }
    Ok(key)
}

/// Opens `address` (`udpin:HOST:PORT` listens and answers whoever last wrote to
/// it; `udpout:HOST:PORT` writes there; also `tcpin`/`tcpout` where built) and
/// starts a thread handing every decoded message to the returned channel. The
/// thread ends when the connection fails or the receiver is dropped.
pub fn open(
    address: &str,
    signing: Option<Signing>,
) -> std::io::Result<(Arc<Connection>, mpsc::Receiver<Incoming>)> {
    let mut conn = mavlink::connect::<MavMessage>(address)?;
    conn.set_protocol_version(mavlink::MavlinkVersion::V2);
    conn.set_allow_recv_any_version(signing.is_none());
    if let Some(s) = signing {
        conn.setup_signing(Some(mavlink::SigningConfig::new(
            s.secret_key,
            s.link_id,
            true,
            false,
        )));
    }
    let conn = Arc::new(conn);
    let (tx, rx) = mpsc::channel();
    let reader = Arc::clone(&conn);
    std::thread::spawn(move || loop {
        match reader.recv() {
            Ok((header, message)) => {
                if tx
                    .send(Incoming {
                        header,
                        message,
                        at: Instant::now(),
                    })
                    .is_err()
                {
                    break;
                }
            }
            Err(mavlink::error::MessageReadError::Io(e))
                if e.kind() != std::io::ErrorKind::WouldBlock
                    && e.kind() != std::io::ErrorKind::TimedOut
                    && e.kind() != std::io::ErrorKind::Interrupted =>
            {
                break;
            }
            // Bad CRC, unknown message, unsigned frame on a signed link: skip it.
            Err(_) => {}
        }
    });
    Ok((conn, rx))
}

/// The header of what system `system_id` (component 1, the autopilot or the
/// companion computer) sends.
pub fn header(system_id: u8) -> MavHeader {
    MavHeader {
        system_id: system_id.into(),
        component_id: 1,
        sequence: 0,
    }
}
