//! The MAVLink transport: whom the daemon listens to, at the socket.
//!
//! TCP and serial go through the mavlink crate's own connections: a TCP
//! client talks to the one peer it connected to, a `tcpin` listener binds
//! exactly the address given, and a serial wire has no strangers on it.
//! UDP is different: the crate's `udpout` binds `0.0.0.0:<ephemeral>` (every
//! interface of the Pi) and hands up whatever datagram arrives, from anyone;
//! its `udpin` sends its replies to whoever spoke last. So UDP is driven here
//! with a tokio socket of our own, bound to what the address implies, and
//! each datagram from the link's peer is fed to the crate's parser (the same
//! MAVLink 1/2 decoder and signature check the crate's connections use; no
//! framing of ours). Datagrams from anyone else are dropped and counted.
//!
//! Every frame is handed up with whether it carried a valid signature, so
//! the core can refuse unsigned commands on a signed link.

use std::net::SocketAddr;
use std::sync::atomic::{AtomicU64, AtomicU8, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use mavlink::dialects::ardupilotmega::MavMessage;
use mavlink::{AsyncMavConnection, MAVLinkMessageRaw, MAVLinkV2MessageRaw, MavHeader, Message, SigningData};
use tokio::net::UdpSocket;
use tokio::sync::mpsc;

use crate::config::LinkConfig;

/// One frame off the link.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Who sent it (as the frame says: MAVLink ids are not authenticated).
    pub header: MavHeader,
    /// What it says.
    pub msg: MavMessage,
    /// The frame carried a signature that the link's key verified.
    pub signed: bool,
}

/// Why the link could not be opened.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    /// The address is not one we can open.
    #[error("link address {0:?}: {1}")]
    Address(String, String),
    /// The socket or device could not be opened.
    #[error("{what}: {source}")]
    Io {
        /// What we were doing.
        what: String,
        /// The OS's reason.
        source: std::io::Error,
    },
    /// The signing key could not be used.
    #[error("signing: {0}")]
    Signing(String),
}

/// What the link refused, for the log and the tests.
#[derive(Debug, Default)]
pub struct LinkStats {
    dropped: AtomicU64,
    last_warning: Mutex<Option<Instant>>,
}

/// At most one warning about dropped datagrams this often.
const DROP_WARNING_EVERY: Duration = Duration::from_secs(10);

impl LinkStats {
    /// Datagrams dropped because they came from someone other than the peer.
    pub fn dropped(&self) -> u64 {
        self.dropped.load(Ordering::Relaxed)
    }

    fn drop_from(&self, from: SocketAddr, peer: Option<SocketAddr>) {
        let n = self.dropped.fetch_add(1, Ordering::Relaxed) + 1;
        let mut last = self.last_warning.lock().unwrap_or_else(|p| p.into_inner());
        if last.is_none_or(|t| t.elapsed() >= DROP_WARNING_EVERY) {
            *last = Some(Instant::now());
            let peer = peer.map_or_else(|| "none yet".to_string(), |p| p.to_string());
            tracing::warn!(
                "dropped a datagram from {from}: not the link's peer ({peer}); {n} dropped so far"
            );
        }
    }
}

type Conn = mavlink::AsyncConnection<MavMessage>;

/// Our own UDP endpoint.
struct Udp {
    socket: UdpSocket,
    /// The one source we accept and send to: fixed for `udpout`, the first
    /// source of a valid frame for `udpin`.
    peer: Mutex<Option<SocketAddr>>,
    sequence: AtomicU8,
}

enum Transport {
    /// The mavlink crate's TCP or serial connection.
    Stream(Box<Conn>),
    /// Our UDP socket.
    Udp(Udp),
}

/// An open link: frames in on `rx`, [`Link::send`] out.
pub struct Link {
    transport: Arc<Transport>,
    /// Frames from the peer, in order.
    pub rx: mpsc::Receiver<Frame>,
    reader: tokio::task::JoinHandle<()>,
    stats: Arc<LinkStats>,
    local: Option<SocketAddr>,
}

impl Drop for Link {
    fn drop(&mut self) {
        self.reader.abort();
    }
}

/// How incoming frames are verified, if a key is configured. Outgoing
/// frames are signed by [`crate::signing::Signer`] instead (its timestamp
/// survives restarts); this only verifies, and lets unsigned frames through
/// unless `require_signing` (the core then refuses their commands).
fn verification(cfg: &LinkConfig) -> Result<Option<mavlink::SigningConfig>, LinkError> {
    match &cfg.signing_key_file {
        Some(p) => {
            let key = crate::signing::load_key(p).map_err(LinkError::Signing)?;
            Ok(Some(mavlink::SigningConfig::new(
                key,
                0,
                false,
                !cfg.require_signing,
            )))
        }
        None => Ok(None),
    }
}

/// A raw frame the parser accepted, as a [`Frame`]; None for a message id
/// this dialect does not know.
pub(crate) fn decode(raw: &MAVLinkMessageRaw, verifying: bool) -> Option<Frame> {
    let msg = MavMessage::parse(raw.version(), raw.message_id(), raw.payload()).ok()?;
    let signed = verifying
        && match raw {
            MAVLinkMessageRaw::V2(r) => r.incompatibility_flags() & mavlink::consts::v2::IFLAG_SIGNED != 0,
            MAVLinkMessageRaw::V1(_) => false,
        };
    Some(Frame {
        header: MavHeader {
            system_id: raw.system_id(),
            component_id: raw.component_id(),
            sequence: raw.sequence(),
        },
        msg,
        signed,
    })
}

fn io(what: impl Into<String>) -> impl FnOnce(std::io::Error) -> LinkError {
    let what = what.into();
    move |source| LinkError::Io { what, source }
}

async fn resolve(hostport: &str, address: &str) -> Result<SocketAddr, LinkError> {
    tokio::net::lookup_host(hostport)
        .await
        .map_err(io(format!("resolving {hostport}")))?
        .next()
        .ok_or_else(|| LinkError::Address(address.into(), "resolves to nothing".into()))
}

/// The local address to bind for talking to `peer`: loopback for a loopback
/// peer, else the one address the routing table would send from (never the
/// wildcard, which listens on every interface).
fn local_for(peer: SocketAddr) -> Result<SocketAddr, LinkError> {
    let ip = if peer.ip().is_loopback() {
        peer.ip()
    } else {
        let probe = std::net::UdpSocket::bind(if peer.is_ipv4() { "0.0.0.0:0" } else { "[::]:0" })
            .map_err(io("probing the route"))?;
        // connect() on UDP sends nothing: it only asks the kernel for a route.
        probe.connect(peer).map_err(io(format!("no route to {peer}")))?;
        probe.local_addr().map_err(io("probing the route"))?.ip()
    };
    Ok(SocketAddr::new(ip, 0))
}

/// Open the configured link and start reading it.
pub async fn open(cfg: &LinkConfig) -> Result<Link, LinkError> {
    let verify = verification(cfg)?;
    let address = cfg.address.as_str();
    let (kind, rest) = address
        .split_once(':')
        .ok_or_else(|| LinkError::Address(address.into(), "no protocol".into()))?;
    // Room for the frames of a long pause of the daemon's loop (a
    // self-calibration's fit: seconds in a debug build): PX4 sends about
    // 250 a second on a companion link, and a simulator at 4x real time
    // four times that. A full queue stalls the reader, and the socket
    // then drops what the autopilot sends.
    let (tx, rx) = mpsc::channel(16_384);
    let stats = Arc::new(LinkStats::default());
    match kind {
        "udpin" | "udpout" => {
            let (bind, peer) = if kind == "udpin" {
                // Exactly the address given: `udpin:127.0.0.1:14540` is loopback only.
                (resolve(rest, address).await?, None)
            } else {
                let peer = resolve(rest, address).await?;
                (local_for(peer)?, Some(peer))
            };
            let socket = UdpSocket::bind(bind)
                .await
                .map_err(io(format!("binding udp {bind}")))?;
            let local = socket.local_addr().ok();
            tracing::info!(
                "udp link bound to {}, peer {}",
                local.map_or_else(|| bind.to_string(), |l| l.to_string()),
                peer.map_or_else(|| "the first to send a valid frame".into(), |p| p.to_string())
            );
            let udp = Udp {
                socket,
                peer: Mutex::new(peer),
                sequence: AtomicU8::new(0),
            };
            let transport = Arc::new(Transport::Udp(udp));
            let signing = verify.map(SigningData::from_config);
            let reader = tokio::spawn(read_udp(transport.clone(), tx, stats.clone(), signing));
            Ok(Link {
                transport,
                rx,
                reader,
                stats,
                local,
            })
        }
        "udpbcast" => Err(LinkError::Address(
            address.into(),
            "a broadcast link would obey anyone on the network; use udpout to the autopilot's address".into(),
        )),
        _ => {
            let mut conn = mavlink::connect_async::<MavMessage>(address)
                .await
                .map_err(io(format!("opening {address}")))?;
            conn.set_protocol_version(mavlink::MavlinkVersion::V2);
            // ArduPilot answers MAVLink 1 on links configured so; accept both.
            conn.set_allow_recv_any_version(true);
            let verifying = verify.is_some();
            conn.setup_signing(verify);
            let transport = Arc::new(Transport::Stream(Box::new(conn)));
            let reader = tokio::spawn(read_stream(transport.clone(), tx, verifying));
            Ok(Link {
                transport,
                rx,
                reader,
                stats,
                local: None,
            })
        }
    }
}

async fn read_stream(t: Arc<Transport>, tx: mpsc::Sender<Frame>, verifying: bool) {
    let Transport::Stream(conn) = &*t else { return };
    loop {
        match conn.recv_raw().await {
            Ok(raw) => {
                let Some(frame) = decode(&raw, verifying) else {
                    continue;
                };
                if tx.send(frame).await.is_err() {
                    break;
                }
            }
            Err(mavlink::error::MessageReadError::Io(e)) => {
                tracing::warn!("link read: {e}");
                break;
            }
            // A corrupt frame: skip it, the reader resynchronises.
            Err(e) => tracing::debug!("skipping bad frame: {e}"),
        }
    }
}

async fn read_udp(
    t: Arc<Transport>,
    tx: mpsc::Sender<Frame>,
    stats: Arc<LinkStats>,
    signing: Option<SigningData>,
) {
    let Transport::Udp(udp) = &*t else { return };
    let mut buf = vec![0u8; 65_536];
    loop {
        let (n, from) = match udp.socket.recv_from(&mut buf).await {
            Ok(r) => r,
            Err(e) => {
                // e.g. ICMP port unreachable reported back; the socket is still good.
                tracing::debug!("udp receive: {e}");
                tokio::time::sleep(Duration::from_millis(10)).await;
                continue;
            }
        };
        let peer = *udp.peer.lock().unwrap_or_else(|p| p.into_inner());
        if peer.is_some_and(|p| p != from) {
            stats.drop_from(from, peer);
            continue;
        }
        let frames = parse_datagram(&buf[..n], signing.as_ref());
        if peer.is_none() {
            if frames.is_empty() {
                // Noise does not get to be our peer.
                stats.drop_from(from, None);
                continue;
            }
            tracing::info!("udp link: peer is {from}");
            *udp.peer.lock().unwrap_or_else(|p| p.into_inner()) = Some(from);
        }
        for f in frames {
            if tx.send(f).await.is_err() {
                return;
            }
        }
    }
}

/// Every frame in one datagram, through the crate's parser.
fn parse_datagram(bytes: &[u8], signing: Option<&SigningData>) -> Vec<Frame> {
    // Sized to the datagram: the default read-ahead is 16 KB, zeroed anew
    // for every datagram otherwise.
    let mut reader = mavlink::MavlinkReader::with_capacity(bytes.len(), bytes);
    let mut out = Vec::new();
    loop {
        match reader.read_any_raw_message_signed::<MavMessage>(signing) {
            Ok(raw) => out.extend(decode(&raw, signing.is_some())),
            Err(mavlink::error::MessageReadError::Io(_)) => break,
            Err(e) => tracing::debug!("skipping bad frame: {e}"),
        }
    }
    out
}

impl Link {
    /// Send a message (unsigned).
    pub async fn send(&self, header: &MavHeader, msg: &MavMessage) -> Result<(), String> {
        match &*self.transport {
            Transport::Stream(conn) => conn.send(header, msg).await.map(drop).map_err(|e| e.to_string()),
            Transport::Udp(udp) => {
                let header = MavHeader {
                    sequence: udp.sequence.fetch_add(1, Ordering::Relaxed),
                    ..*header
                };
                let mut bytes = Vec::with_capacity(280);
                mavlink::write_v2_msg(&mut bytes, header, msg).map_err(|e| e.to_string())?;
                udp.send(&bytes).await
            }
        }
    }

    /// Send a frame already signed.
    pub async fn send_raw(&self, raw: &MAVLinkV2MessageRaw) -> Result<(), String> {
        match &*self.transport {
            Transport::Stream(conn) => conn
                .send_raw(&MAVLinkMessageRaw::V2(*raw))
                .await
                .map(drop)
                .map_err(|e| e.to_string()),
            Transport::Udp(udp) => udp.send(raw.raw_bytes()).await,
        }
    }

    /// What the link dropped.
    pub fn stats(&self) -> &LinkStats {
        &self.stats
    }

    /// The UDP socket's local address (None for TCP and serial).
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.local
    }

    /// The UDP peer, once known.
    pub fn peer(&self) -> Option<SocketAddr> {
        match &*self.transport {
            Transport::Udp(u) => *u.peer.lock().unwrap_or_else(|p| p.into_inner()),
            Transport::Stream(_) => None,
        }
    }
}

impl Udp {
    async fn send(&self, bytes: &[u8]) -> Result<(), String> {
        let peer = *self.peer.lock().unwrap_or_else(|p| p.into_inner());
        // udpin before the autopilot spoke: nobody to send to yet.
        let Some(peer) = peer else { return Ok(()) };
        self.socket
            .send_to(bytes, peer)
            .await
            .map(drop)
            .map_err(|e| format!("udp send to {peer}: {e}"))
    }
}
