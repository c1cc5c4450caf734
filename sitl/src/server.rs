//! The sockets: a [`Sim`] behind a real MAVLink link.
//!
//! Framing is done here with the mavlink crate's byte-level functions rather
//! than its connection types, so the link can be damaged on purpose
//! (`corrupt_bytes`) and survives garbage on input (it is skipped, counted and
//! never fatal). The simulated clock runs at `speedup` times the wall clock.

use std::collections::VecDeque;
use std::future::Future;
use std::io::{BufWriter, Read, Write};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::error::MessageReadError;
use mavlink::{MavlinkReader, MavlinkVersion, SigningConfig, SigningData};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use thiserror::Error;
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::tcp::{OwnedReadHalf, OwnedWriteHalf};
use tokio::net::{TcpListener, UdpSocket};

use crate::scenario::{parse_key_hex, Scenario, ScenarioError};
use crate::sim::{Sim, PHYSICS_HZ};
use crate::truth::TruthLine;

/// Simulated seconds between truth state lines.
pub const TRUTH_PERIOD_S: f64 = 0.1;
/// Wall-clock period of the run loop.
const TICK: Duration = Duration::from_millis(5);
/// Most wall-clock time one tick may spend stepping; keeps the loop
/// responsive to input when the machine cannot keep up with the speed-up
/// (the simulation then runs slower than asked, never skips).
const MAX_STEPPING: Duration = Duration::from_millis(20);

/// Errors of the server.
#[derive(Debug, Error)]
pub enum SitlError {
    /// The link address is not one of the supported forms.
    #[error("bad link address {0:?}: expected udpin:HOST:PORT, tcpin:HOST:PORT or udpout:HOST:PORT")]
    Address(String),
    /// A socket operation failed.
    #[error("{what}: {source}")]
    Io {
        /// What we were doing.
        what: String,
        /// The underlying error.
        source: std::io::Error,
    },
    /// The scenario is invalid.
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// The truth file could not be written.
    #[error("truth file {path}: {source}")]
    Truth {
        /// Its path.
        path: String,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// Why a run ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StopReason {
    /// The shutdown future completed.
    Shutdown,
    /// `run.duration_s` of simulated time passed.
    Duration,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunSummary {
    /// Why it ended.
    pub reason: StopReason,
    /// Simulated seconds at the end.
    pub sim_time_s: f64,
    /// MAVLink frames sent.
    pub frames_sent: u64,
    /// MAVLink messages received and handled.
    pub messages_received: u64,
    /// Frames that failed to decode (unknown ids, bad enum values).
    pub decode_errors: u64,
    /// Truth lines written.
    pub truth_lines: u64,
}

/// Bytes received but not yet parsed; the reader pulls from here and sees
/// end-of-input when it is empty, keeping any partial frame for later.
#[derive(Debug, Default)]
struct ByteQueue(VecDeque<u8>);

impl Read for ByteQueue {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = buf.len().min(self.0.len());
        for (dst, src) in buf.iter_mut().zip(self.0.drain(..n)) {
            *dst = src;
        }
        Ok(n)
    }
}

enum Transport {
    /// udpin: replies go to the last peer heard; udpout: to the fixed peer.
    Udp {
        socket: Arc<UdpSocket>,
        peer: Option<SocketAddr>,
        fixed: bool,
    },
    /// tcpin: one client at a time.
    Tcp {
        listener: Arc<TcpListener>,
        read: Option<OwnedReadHalf>,
        write: Option<OwnedWriteHalf>,
    },
}

/// A simulation bound to a socket, ready to [`run`](Server::run).
pub struct Server {
    sim: Sim,
    transport: Transport,
    local_addr: SocketAddr,
    signing: Option<SigningData>,
}

fn io_err(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> SitlError {
    let what = what.into();
    move |source| SitlError::Io { what, source }
}

async fn resolve(addr: &str, original: &str) -> Result<SocketAddr, SitlError> {
    tokio::net::lookup_host(addr)
        .await
        .map_err(io_err(format!("resolving {addr}")))?
        .next()
        .ok_or_else(|| SitlError::Address(original.to_owned()))
}

/// Builds the simulation and binds its link: `udpin:HOST:PORT`,
/// `tcpin:HOST:PORT` (PORT 0 lets the OS choose) or `udpout:HOST:PORT`.
pub async fn bind(scenario: Scenario, listen: &str) -> Result<Server, SitlError> {
    let signing = match &scenario.autopilot.signing_key_hex {
        Some(hex) => {
            let key = parse_key_hex(hex).map_err(|reason| ScenarioError::Invalid {
                origin: "scenario".into(),
                reason: format!("autopilot.signing_key_hex: {reason}"),
            })?;
            // Sign everything we send; accept only correctly signed frames.
            Some(SigningData::from_config(SigningConfig::new(key, 0, true, false)))
        }
        None => None,
    };
    let sim = Sim::new(scenario)?;
    let (kind, rest) = listen
        .split_once(':')
        .ok_or_else(|| SitlError::Address(listen.to_owned()))?;
    let (transport, local_addr) = match kind {
        "udpin" => {
            let addr = resolve(rest, listen).await?;
            let socket = UdpSocket::bind(addr)
                .await
                .map_err(io_err(format!("binding udp {addr}")))?;
            let local = socket.local_addr().map_err(io_err("local address"))?;
            (
                Transport::Udp {
                    socket: Arc::new(socket),
                    peer: None,
                    fixed: false,
                },
                local,
            )
        }
        "udpout" => {
            let peer = resolve(rest, listen).await?;
            let any: SocketAddr = if peer.is_ipv4() {
                SocketAddr::from(([0, 0, 0, 0], 0))
            } else {
                SocketAddr::from(([0u16; 8], 0))
            };
            let socket = UdpSocket::bind(any).await.map_err(io_err("binding udp"))?;
            let local = socket.local_addr().map_err(io_err("local address"))?;
            (
                Transport::Udp {
                    socket: Arc::new(socket),
                    peer: Some(peer),
                    fixed: true,
                },
                local,
            )
        }
        "tcpin" => {
            let addr = resolve(rest, listen).await?;
            let listener = TcpListener::bind(addr)
                .await
                .map_err(io_err(format!("binding tcp {addr}")))?;
            let local = listener.local_addr().map_err(io_err("local address"))?;
            (
                Transport::Tcp {
                    listener: Arc::new(listener),
                    read: None,
                    write: None,
                },
                local,
            )
        }
        _ => return Err(SitlError::Address(listen.to_owned())),
    };
    Ok(Server {
        sim,
        transport,
        local_addr,
        signing,
    })
}

/// Something that arrived on the link.
enum Incoming {
    Data(usize, Option<SocketAddr>),
    Accepted(tokio::net::TcpStream, SocketAddr),
    Closed,
}

/// Waits for input; cancel-safe (every await inside is).
async fn receive(
    udp: Option<Arc<UdpSocket>>,
    listener: Option<Arc<TcpListener>>,
    read: Option<&mut OwnedReadHalf>,
    buf: &mut [u8],
) -> std::io::Result<Incoming> {
    if let Some(s) = udp {
        let (n, from) = s.recv_from(buf).await?;
        return Ok(Incoming::Data(n, Some(from)));
    }
    if let Some(r) = read {
        let n = r.read(buf).await?;
        return Ok(if n == 0 {
            Incoming::Closed
        } else {
            Incoming::Data(n, None)
        });
    }
    match listener {
        Some(l) => {
            let (stream, from) = l.accept().await?;
            Ok(Incoming::Accepted(stream, from))
        }
        // No way to receive: wait for ever (the other select branches still run).
        None => std::future::pending().await,
    }
}

impl Server {
    /// Where the link is bound (the OS-chosen port when 0 was asked for).
    pub fn local_addr(&self) -> SocketAddr {
        self.local_addr
    }

    /// The simulation (before running).
    pub fn sim(&self) -> &Sim {
        &self.sim
    }

    /// Runs until `run.duration_s` of simulated time has passed or `shutdown`
    /// completes, writing truth lines to `truth` if given.
    pub async fn run(
        self,
        truth: Option<PathBuf>,
        shutdown: impl Future<Output = ()>,
    ) -> Result<RunSummary, SitlError> {
        let Server {
            mut sim,
            mut transport,
            signing,
            ..
        } = self;
        let speedup = sim.scenario().run.speedup;
        let duration = sim.scenario().run.duration_s;
        let mut corrupt_rng = StdRng::seed_from_u64(sim.scenario().run.seed ^ 0xC0_22_u64);
        let truth_path = truth.as_ref().map(|p| p.display().to_string());
        let mut truth_out = match &truth {
            Some(path) => Some(BufWriter::new(std::fs::File::create(path).map_err(|source| {
                SitlError::Truth {
                    path: path.display().to_string(),
                    source,
                }
            })?)),
            None => None,
        };
        let mut reader = MavlinkReader::new(ByteQueue::default());
        let mut summary = RunSummary {
            reason: StopReason::Shutdown,
            sim_time_s: 0.0,
            frames_sent: 0,
            messages_received: 0,
            decode_errors: 0,
            truth_lines: 0,
        };
        // The turbulence model's truth (von Kármán only) heads the file.
        if let (Some(out), Some(turbulence)) = (truth_out.as_mut(), sim.turbulence_truth()) {
            write_line(out, &TruthLine::Turbulence(&turbulence), truth_path.as_deref())?;
            summary.truth_lines += 1;
        }
        let dt = 1.0 / PHYSICS_HZ;
        let mut next_truth = sim.time_s();
        let start_sim = sim.time_s();
        let mut dropped_s = 0.0;
        let start = tokio::time::Instant::now();
        let mut ticker = tokio::time::interval(TICK);
        ticker.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
        let mut buf = vec![0u8; 65_536];
        let mut frame = Vec::with_capacity(300);
        tokio::pin!(shutdown);

        loop {
            let (udp, listener, read) = match &mut transport {
                Transport::Udp { socket, .. } => (Some(socket.clone()), None, None),
                Transport::Tcp { listener, read, .. } => (None, Some(listener.clone()), read.as_mut()),
            };
            tokio::select! {
                _ = &mut shutdown => {
                    summary.reason = StopReason::Shutdown;
                    break;
                }
                incoming = receive(udp, listener, read, &mut buf) => {
                    match incoming {
                        Ok(Incoming::Data(n, from)) => {
                            if let Transport::Udp { peer, fixed: false, .. } = &mut transport {
                                if from.is_some() {
                                    *peer = from;
                                }
                            }
                            reader.get_mut().0.extend(&buf[..n]);
                            loop {
                                match reader.read_any_message_signed::<MavMessage>(signing.as_ref()) {
                                    Ok((header, msg)) => {
                                        summary.messages_received += 1;
                                        sim.handle_message(header, msg);
                                    }
                                    // End of what has arrived; a partial frame stays buffered.
                                    Err(MessageReadError::Io(_)) => break,
                                    Err(MessageReadError::Parse(e)) => {
                                        summary.decode_errors += 1;
                                        tracing::debug!("undecodable frame: {e}");
                                    }
                                }
                            }
                        }
                        Ok(Incoming::Accepted(stream, from)) => {
                            tracing::info!("tcp client {from} connected");
                            let _ = stream.set_nodelay(true);
                            let (r, w) = stream.into_split();
                            if let Transport::Tcp { read, write, .. } = &mut transport {
                                *read = Some(r);
                                *write = Some(w);
                            }
                            // A new client starts a new byte stream.
                            reader = MavlinkReader::new(ByteQueue::default());
                        }
                        Ok(Incoming::Closed) => {
                            tracing::info!("tcp client disconnected");
                            if let Transport::Tcp { read, write, .. } = &mut transport {
                                *read = None;
                                *write = None;
                            }
                        }
                        Err(e) => {
                            // UDP reports ICMP port-unreachable as an error on
                            // the next receive; a link must survive that.
                            tracing::debug!("receive: {e}");
                            if let Transport::Tcp { read, write, .. } = &mut transport {
                                *read = None;
                                *write = None;
                            }
                        }
                    }
                }
                _ = ticker.tick() => {
                    let tick_start = tokio::time::Instant::now();
                    let wall = start.elapsed().as_secs_f64();
                    let mut target = start_sim + wall * speedup - dropped_s;
                    // Behind by more than a quarter second of wall clock (a
                    // slow machine, a stall): let the backlog go rather than
                    // race through it faster than the asked speed-up.
                    let backlog = target - sim.time_s() - 0.25 * speedup;
                    if backlog > 0.0 {
                        dropped_s += backlog;
                        target -= backlog;
                    }
                    if let Some(d) = duration {
                        target = target.min(d);
                    }
                    while tick_start.elapsed() < MAX_STEPPING {
                        let now = sim.time_s();
                        if now + 0.5 * dt >= next_truth {
                            if let Some(out) = truth_out.as_mut() {
                                let state = sim.truth();
                                write_line(out, &TruthLine::State(&state), truth_path.as_deref())?;
                                summary.truth_lines += 1;
                            }
                            next_truth += TRUTH_PERIOD_S;
                            continue;
                        }
                        let until = target.min(next_truth);
                        let steps = ((until - now) / dt + 1e-6).floor();
                        if steps < 1.0 {
                            break;
                        }
                        sim.step(steps * dt);
                        for ev in sim.take_truth_events() {
                            if let Some(out) = truth_out.as_mut() {
                                write_line(out, &TruthLine::Command(&ev), truth_path.as_deref())?;
                                summary.truth_lines += 1;
                            }
                        }
                        let rate = sim.corrupt_rate();
                        while let Some((header, msg)) = sim.poll_outgoing() {
                            frame.clear();
                            if let Err(e) = mavlink::write_versioned_msg_signed(
                                &mut frame, MavlinkVersion::V2, header, &msg, signing.as_ref(),
                            ) {
                                tracing::warn!("cannot encode {}: {e}", mavlink::Message::message_name(&msg));
                                continue;
                            }
                            if rate > 0.0 {
                                for b in frame.iter_mut() {
                                    if corrupt_rng.gen_bool(rate) {
                                        *b ^= 1 << corrupt_rng.gen_range(0..8);
                                    }
                                }
                            }
                            if send_frame(&mut transport, &frame).await {
                                summary.frames_sent += 1;
                            }
                        }
                    }
                    // Events queued by messages handled since the last step.
                    for ev in sim.take_truth_events() {
                        if let Some(out) = truth_out.as_mut() {
                            write_line(out, &TruthLine::Command(&ev), truth_path.as_deref())?;
                            summary.truth_lines += 1;
                        }
                    }
                    if duration.is_some_and(|d| sim.time_s() + 0.5 * dt >= d) {
                        summary.reason = StopReason::Duration;
                        break;
                    }
                }
            }
        }
        // Drain what is pending so the log is complete.
        for ev in sim.take_truth_events() {
            if let Some(out) = truth_out.as_mut() {
                write_line(out, &TruthLine::Command(&ev), truth_path.as_deref())?;
                summary.truth_lines += 1;
            }
        }
        if let Some(out) = truth_out.as_mut() {
            out.flush().map_err(|source| SitlError::Truth {
                path: truth_path.clone().unwrap_or_default(),
                source,
            })?;
        }
        summary.sim_time_s = sim.time_s();
        Ok(summary)
    }
}

fn write_line(out: &mut impl Write, line: &TruthLine<'_>, path: Option<&str>) -> Result<(), SitlError> {
    let to_err = |source: std::io::Error| SitlError::Truth {
        path: path.unwrap_or_default().to_owned(),
        source,
    };
    serde_json::to_writer(&mut *out, line).map_err(|e| to_err(e.into()))?;
    out.write_all(b"\n").map_err(to_err)
}

/// Sends one frame; false when there is nobody to send to or it failed.
async fn send_frame(transport: &mut Transport, frame: &[u8]) -> bool {
    match transport {
        Transport::Udp {
            socket,
            peer: Some(peer),
            ..
        } => match socket.send_to(frame, *peer).await {
            Ok(_) => true,
            Err(e) => {
                tracing::debug!("udp send to {peer}: {e}");
                false
            }
        },
        Transport::Udp { peer: None, .. } => false,
        Transport::Tcp {
            write: Some(w), read, ..
        } => match w.write_all(frame).await {
            Ok(()) => true,
            Err(e) => {
                tracing::info!("tcp client lost: {e}");
                *read = None;
                false
            }
        },
        Transport::Tcp { write: None, .. } => false,
    }
}
