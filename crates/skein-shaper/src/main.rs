//! `skein-shaper`: a host's egress shaping on Linux NFQUEUE, for kernels without
//! `sch_netem` (docs/runtime.md, "Shaped networks"). Run inside a network
//! namespace whose `OUTPUT` chain sends the packets to shape to the queue:
//!
//! ```text
//! iptables -A OUTPUT -o skn3 -m mark ! --mark 0x5e1 -j NFQUEUE --queue-num 0
//! skein-shaper --queue 0 --config shaper.json --stats shaper-stats.json
//! ```
//!
//! Every packet's verdict is held until its link model ([`skein_shaper::Shaper`],
//! the simulator's own `LinkModel`) releases it, or dropped; a duplicate is sent
//! again through a raw socket with mark 0x5e1, which the rule above lets pass.
//! SIGINT/SIGTERM release what is held, write the counters and exit.

use anyhow::{Context, Result};
use clap::Parser;
use std::path::PathBuf;

#[derive(Parser)]
#[command(
    name = "skein-shaper",
    version,
    about = "Userspace link shaping on NFQUEUE"
)]
struct Args {
    /// The NFQUEUE number the packet filter sends packets to.
    #[arg(long, default_value_t = 0)]
    queue: u16,
    /// The shaping (JSON: `destinations`, `default`, `links`, `seed`).
    #[arg(long)]
    config: PathBuf,
    /// Where to write what was done per destination on exit.
    #[arg(long)]
    stats: Option<PathBuf>,
}

fn main() -> std::process::ExitCode {
    match run(Args::parse()) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("skein-shaper: {e:#}");
            std::process::ExitCode::from(1)
        }
    }
}

fn run(args: Args) -> Result<()> {
    let text = std::fs::read_to_string(&args.config)
        .with_context(|| format!("{}: cannot read", args.config.display()))?;
    let cfg: skein_shaper::ShaperConfig = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a shaper configuration", args.config.display()))?;
    let shaper = skein_shaper::Shaper::new(&cfg)
        .map_err(|e| anyhow::anyhow!("{}: {e}", args.config.display()))?;
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let s = std::sync::Arc::clone(&stop);
    ctrlc::set_handler(move || s.store(true, std::sync::atomic::Ordering::SeqCst))
        .context("cannot install the signal handler")?;
    let counts = linux::serve(args.queue, shaper, &stop)?;
    if let Some(path) = &args.stats {
        let text = serde_json::to_string_pretty(&counts)? + "\n";
        std::fs::write(path, text).with_context(|| format!("{}: cannot write", path.display()))?;
    }
    Ok(())
}

#[cfg(target_os = "linux")]
mod linux {
    use anyhow::{Context, Result};
    use nfq::{Queue, Verdict};
    use skein_shaper::{Fate, LinkCounts, Shaper};
    use std::collections::{BTreeMap, HashMap};
    use std::net::Ipv4Addr;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::{Duration, Instant};

    /// The mark of a duplicate sent by the shaper itself (the filter lets it pass).
    pub const COPY_MARK: u32 = 0x5e1;
    /// The longest the loop sleeps without looking at the queue: 0.2 ms while
    /// packets are held or came in within the last [`BUSY`], else 1 ms (a packet
    /// that arrives meanwhile waits in the kernel's queue at most that long, which
    /// its measured delay includes: tools/netns/probe.py).
    const POLL: Duration = Duration::from_micros(200);
    const IDLE_POLL: Duration = Duration::from_millis(1);
    const BUSY: Duration = Duration::from_millis(50);

    /// A raw IPv4 socket that sends whole packets (header included), marked.
    struct RawSender(libc::c_int);

    impl RawSender {
        fn open() -> Result<Self> {
            // SAFETY: plain socket(2)/setsockopt(2) calls on a descriptor we own.
            unsafe {
                let fd = libc::socket(libc::AF_INET, libc::SOCK_RAW, libc::IPPROTO_RAW);
                if fd < 0 {
                    return Err(std::io::Error::last_os_error()).context("raw socket");
                }
                let mark = COPY_MARK;
                let r = libc::setsockopt(
                    fd,
                    libc::SOL_SOCKET,
                    libc::SO_MARK,
                    (&mark as *const u32).cast(),
                    std::mem::size_of::<u32>() as libc::socklen_t,
                );
                if r != 0 {
                    return Err(std::io::Error::last_os_error()).context("SO_MARK");
                }
                Ok(Self(fd))
            }
        }

        fn send(&self, packet: &[u8], dst: Ipv4Addr) {
            let addr = libc::sockaddr_in {
                sin_family: libc::AF_INET as libc::sa_family_t,
                sin_port: 0,
                sin_addr: libc::in_addr {
                    s_addr: u32::from_ne_bytes(dst.octets()),
                },
                sin_zero: [0; 8],
            };
            // SAFETY: the buffer and the address outlive the call.
            unsafe {
                libc::sendto(
                    self.0,
                    packet.as_ptr().cast(),
                    packet.len(),
                    0,
                    (&addr as *const libc::sockaddr_in).cast(),
                    std::mem::size_of::<libc::sockaddr_in>() as libc::socklen_t,
                );
            }
        }
    }

    impl Drop for RawSender {
        fn drop(&mut self) {
            // SAFETY: closing the descriptor we opened.
            unsafe { libc::close(self.0) };
        }
    }

    /// The IPv4 destination of a packet, if it is one.
    fn destination(packet: &[u8]) -> Option<Ipv4Addr> {
        (packet.len() >= 20 && packet[0] >> 4 == 4)
            .then(|| Ipv4Addr::new(packet[16], packet[17], packet[18], packet[19]))
    }

    struct Held {
        msg: Option<nfq::Message>,
        bytes: Vec<u8>,
        dst: Ipv4Addr,
        copies_left: u32,
    }

    /// Shapes until `stop`; returns the per-destination counts.
    pub fn serve(
        queue_num: u16,
        mut shaper: Shaper,
        stop: &AtomicBool,
    ) -> Result<BTreeMap<Ipv4Addr, LinkCounts>> {
        let mut queue = Queue::open().context("cannot open an NFQUEUE socket (root?)")?;
        queue
            .bind(queue_num)
            .with_context(|| format!("cannot bind NFQUEUE {queue_num}"))?;
        queue.set_nonblocking(true);
        let raw = RawSender::open()?;
        let t0 = Instant::now();
        let mut held: HashMap<u64, Held> = HashMap::new();
        let mut next_id: u64 = 0;
        let mut last_packet = t0;
        while !stop.load(Ordering::SeqCst) {
            loop {
                let mut msg = match queue.recv() {
                    Ok(m) => m,
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                    Err(e) if e.raw_os_error() == Some(libc::ENOBUFS) => continue,
                    Err(e) => return Err(e).context("NFQUEUE receive"),
                };
                last_packet = Instant::now();
                let now_s = t0.elapsed().as_secs_f64();
                let Some(dst) = destination(msg.get_payload()) else {
                    msg.set_verdict(Verdict::Accept);
                    queue.verdict(msg)?;
                    continue;
                };
                next_id += 1;
                match shaper.offer(now_s, next_id, dst) {
                    Fate::Pass => {
                        msg.set_verdict(Verdict::Accept);
                        queue.verdict(msg)?;
                    }
                    Fate::Drop => {
                        msg.set_verdict(Verdict::Drop);
                        queue.verdict(msg)?;
                    }
                    Fate::Held { copies } => {
                        let bytes = if copies > 1 {
                            msg.get_payload().to_vec()
                        } else {
                            Vec::new()
                        };
                        held.insert(
                            next_id,
                            Held {
                                msg: Some(msg),
                                bytes,
                                dst,
                                copies_left: copies,
                            },
                        );
                    }
                }
            }
            let now_s = t0.elapsed().as_secs_f64();
            for r in shaper.due(now_s) {
                release(&mut queue, &raw, &mut held, &mut shaper, r.id)?;
            }
            let poll = if held.is_empty() && last_packet.elapsed() > BUSY {
                IDLE_POLL
            } else {
                POLL
            };
            let wait = shaper.next_due_s().map_or(poll, |at| {
                Duration::from_secs_f64((at - now_s).max(0.0)).min(poll)
            });
            std::thread::sleep(wait);
        }
        // Nothing stays held when the shaper ends.
        let ids: Vec<u64> = held.keys().copied().collect();
        for id in ids {
            while held.contains_key(&id) {
                release(&mut queue, &raw, &mut held, &mut shaper, id)?;
            }
        }
        Ok(shaper.counts())
    }

    fn release(
        queue: &mut Queue,
        raw: &RawSender,
        held: &mut HashMap<u64, Held>,
        shaper: &mut Shaper,
        id: u64,
    ) -> Result<()> {
        let Some(h) = held.get_mut(&id) else {
            return Ok(());
        };
        match h.msg.take() {
            Some(mut msg) => {
                msg.set_verdict(Verdict::Accept);
                queue.verdict(msg).context("NFQUEUE verdict")?;
            }
            None => raw.send(&h.bytes, h.dst),
        }
        h.copies_left -= 1;
        if h.copies_left == 0 {
            held.remove(&id);
            shaper.forget(id);
        }
        Ok(())
    }
}

#[cfg(not(target_os = "linux"))]
mod linux {
    pub fn serve(
        _queue: u16,
        _shaper: skein_shaper::Shaper,
        _stop: &std::sync::atomic::AtomicBool,
    ) -> anyhow::Result<std::collections::BTreeMap<std::net::Ipv4Addr, skein_shaper::LinkCounts>>
    {
        anyhow::bail!("skein-shaper needs Linux (NFQUEUE)")
    }
}
