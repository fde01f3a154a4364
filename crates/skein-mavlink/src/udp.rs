//! A vehicle's UDP link as PX4's are: a socket bound to the vehicle's own port
//! that sends its stream to every peer it knows, the fixed remote (PX4 SITL's
//! 14540 + i, or 14550) and each address that has written to it, so several
//! clients on one link all get the stream. MAVLink 2 out (signed where a key is
//! set), any version in; a reader thread per socket.

use crate::link::{Incoming, Signing};
use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion, SigningConfig, SigningData};
use std::net::{SocketAddr, UdpSocket};
use std::sync::atomic::{AtomicU8, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::{Duration, Instant};

/// A learned peer silent for this long is dropped (the fixed remote never is).
pub const PEER_TIMEOUT: Duration = Duration::from_secs(10);
/// At most this many learned peers per link (the oldest goes first).
pub const MAX_PEERS: usize = 8;

/// A message as it came in, and from where.
#[derive(Debug, Clone)]
pub struct Datagram {
    pub incoming: Incoming,
    pub from: SocketAddr,
}

#[derive(Debug, Default)]
struct Peers {
    fixed: Option<SocketAddr>,
    learned: Vec<(SocketAddr, Instant)>,
}

impl Peers {
    fn learn(&mut self, addr: SocketAddr, now: Instant) {
        if self.fixed == Some(addr) {
            return;
        }
        if let Some(p) = self.learned.iter_mut().find(|(a, _)| *a == addr) {
            p.1 = now;
            return;
        }
        if self.learned.len() >= MAX_PEERS {
            self.learned.remove(0);
        }
        self.learned.push((addr, now));
    }

    fn current(&mut self, now: Instant) -> Vec<SocketAddr> {
        self.learned
            .retain(|(_, seen)| now.duration_since(*seen) < PEER_TIMEOUT);
        self.fixed
            .iter()
            .copied()
            .chain(self.learned.iter().map(|(a, _)| *a))
            .collect()
    }
}

/// One bound UDP socket and the peers it serves.
pub struct UdpLink {
    socket: UdpSocket,
    peers: Mutex<Peers>,
    signing: Option<SigningData>,
    sequence: AtomicU8,
}

impl std::fmt::Debug for UdpLink {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("UdpLink")
            .field("local", &self.socket.local_addr().ok())
            .finish_non_exhaustive()
    }
}

impl UdpLink {
    /// Binds `bind` (port 0: any free port), sends to `remote` (if any) and to
    /// whoever writes, and starts the reader thread. The thread ends when the
    /// returned receiver and link are both dropped.
    pub fn bind(
        bind: SocketAddr,
        remote: Option<SocketAddr>,
        signing: Option<Signing>,
    ) -> std::io::Result<(Arc<Self>, mpsc::Receiver<Datagram>)> {
        let socket = UdpSocket::bind(bind)?;
        socket.set_read_timeout(Some(Duration::from_millis(100)))?;
        let signing = signing.map(|s| {
            SigningData::from_config(SigningConfig::new(s.secret_key, s.link_id, true, false))
        });
        let link = Arc::new(Self {
            socket,
            peers: Mutex::new(Peers {
                fixed: remote,
                learned: Vec::new(),
            }),
            signing,
            sequence: AtomicU8::new(0),
        });
        let (tx, rx) = mpsc::channel();
        let reader = Arc::clone(&link);
        std::thread::spawn(move || reader.read_loop(&tx));
        Ok((link, rx))
    }

    pub fn local_addr(&self) -> std::io::Result<SocketAddr> {
        self.socket.local_addr()
    }

    /// Adds `addr` to the peers (a message for this vehicle that came in on
    /// another vehicle's socket).
    pub fn learn(&self, addr: SocketAddr) {
        self.peers
            .lock()
            .expect("peer list")
            .learn(addr, Instant::now());
    }

    /// The peers the stream goes to now.
    pub fn peers(&self) -> Vec<SocketAddr> {
        self.peers
            .lock()
            .expect("peer list")
            .current(Instant::now())
    }

    /// Sends `message` to every peer; the number of peers it went to.
    pub fn send(&self, system_id: u8, message: &MavMessage) -> usize {
        let peers = self.peers();
        if peers.is_empty() {
            return 0;
        }
        let header = MavHeader {
            system_id: system_id.into(),
            component_id: 1,
            sequence: self.sequence.fetch_add(1, Ordering::Relaxed),
        };
        let mut frame = Vec::with_capacity(280);
        if mavlink::write_versioned_msg_signed(
            &mut frame,
            MavlinkVersion::V2,
            header,
            message,
            self.signing.as_ref(),
        )
        .is_err()
        {
            return 0;
        }
        peers
            .iter()
            .filter(|p| self.socket.send_to(&frame, p).is_ok())
            .count()
    }

    fn read_loop(self: Arc<Self>, tx: &mpsc::Sender<Datagram>) {
        let mut buf = [0u8; 2048];
        loop {
            let (n, from) = match self.socket.recv_from(&mut buf) {
                Ok(r) => r,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::Interrupted
                            | std::io::ErrorKind::ConnectionRefused
                    ) =>
                {
                    // Nobody else holds the link: the server is gone.
                    if Arc::strong_count(&self) == 1 {
                        return;
                    }
                    continue;
                }
                Err(_) => return,
            };
            let at = Instant::now();
            let mut reader = MavlinkReader::new(&buf[..n]);
            let mut any = false;
            loop {
                match reader.read_any_message_signed::<MavMessage>(self.signing.as_ref()) {
                    Ok((header, message)) => {
                        any = true;
                        let d = Datagram {
                            incoming: Incoming {
                                header,
                                message,
                                at,
                            },
                            from,
                        };
                        if tx.send(d).is_err() {
                            return;
                        }
                    }
                    Err(mavlink::error::MessageReadError::Io(_)) => break,
                    // Bad CRC, unknown message, unsigned on a signed link: skip it.
                    Err(_) => {}
                }
            }
            if any {
                self.peers.lock().expect("peer list").learn(from, at);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::HEARTBEAT_DATA;

    fn loopback() -> SocketAddr {
        "127.0.0.1:0".parse().unwrap()
    }

    #[test]
    fn every_client_that_writes_gets_the_stream_and_the_fixed_remote_too() {
        let fixed = UdpSocket::bind(loopback()).unwrap();
        let (link, rx) =
            UdpLink::bind(loopback(), Some(fixed.local_addr().unwrap()), None).unwrap();
        let vehicle = link.local_addr().unwrap();
        let clients: Vec<UdpSocket> = (0..2)
            .map(|_| UdpSocket::bind(loopback()).unwrap())
            .collect();
        for c in &clients {
            let mut frame = Vec::new();
            mavlink::write_versioned_msg(
                &mut frame,
                MavlinkVersion::V2,
                MavHeader {
                    system_id: 255,
                    component_id: 190,
                    sequence: 0,
                },
                &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
            )
            .unwrap();
            c.send_to(&frame, vehicle).unwrap();
            let d = rx.recv_timeout(Duration::from_secs(2)).unwrap();
            assert_eq!(d.from, c.local_addr().unwrap());
            assert_eq!(d.incoming.header.system_id, 255);
        }
        // The reader learns a peer just after handing the message over.
        let deadline = Instant::now() + Duration::from_secs(2);
        while link.peers().len() < 3 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(
            link.send(7, &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())),
            3
        );
        for s in clients.iter().chain(std::iter::once(&fixed)) {
            s.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
            let mut buf = [0u8; 512];
            let (n, from) = s.recv_from(&mut buf).unwrap();
            assert_eq!(from, vehicle);
            let (h, _) = MavlinkReader::new(&buf[..n])
                .read_any_message::<MavMessage>()
                .unwrap();
            assert_eq!(h.system_id, 7);
        }
    }

    #[test]
    fn learned_peers_are_bounded_and_the_fixed_one_is_not_learned_twice() {
        let mut p = Peers {
            fixed: Some("127.0.0.1:1".parse().unwrap()),
            learned: Vec::new(),
        };
        let now = Instant::now();
        p.learn("127.0.0.1:1".parse().unwrap(), now);
        for port in 2..(2 + MAX_PEERS as u16 + 3) {
            p.learn(SocketAddr::from(([127, 0, 0, 1], port)), now);
        }
        let current = p.current(now);
        assert_eq!(current.len(), 1 + MAX_PEERS);
        assert_eq!(current[0].port(), 1);
        // The oldest learned went first.
        assert_eq!(current[1].port(), 5);
        assert_eq!(p.current(now + PEER_TIMEOUT).len(), 1);
    }
}
