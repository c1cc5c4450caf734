//! Who can command windhover, over real sockets: the link listens only to
//! its peer, triggers come only from allowed systems, and take_control on an
//! unsigned link needs the operator's explicit opt-in.
//!
//! The real-socket tests put a relay between the daemon and the simulator,
//! standing in for the autopilot's routing: it forwards both ways, records
//! what the daemon sends, and can inject a ground station's frame "over the
//! proper link" (from the address the daemon talks to). A rogue on another
//! address sends straight to the daemon's socket.

mod common;

use std::net::{SocketAddr, UdpSocket};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::*;
use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage, MavResult};
use mavlink::MavHeader;
use windhover_sitl::Scenario;

/// The autopilot's routing, as far as these tests need it.
struct Relay {
    addr: SocketAddr,
    sock: Arc<UdpSocket>,
    daemon: Arc<Mutex<Option<SocketAddr>>>,
    heard: Arc<Mutex<Vec<MavMessage>>>,
    stop: Arc<AtomicBool>,
    threads: Vec<std::thread::JoinHandle<()>>,
}

fn parse_all(bytes: &[u8]) -> Vec<MavMessage> {
    let mut r = mavlink::MavlinkReader::new(bytes);
    let mut out = Vec::new();
    loop {
        match r.read_any_message::<MavMessage>() {
            Ok((_, m)) => out.push(m),
            Err(mavlink::error::MessageReadError::Io(_)) => break,
            Err(_) => {}
        }
    }
    out
}

fn frame(system: u8, component: u8, msg: &MavMessage) -> Vec<u8> {
    let mut v = Vec::new();
    let h = MavHeader {
        system_id: u32::from(system),
        component_id: component,
        sequence: 0,
    };
    mavlink::write_v2_msg(&mut v, h, msg).unwrap();
    v
}

impl Relay {
    fn start(sim: SocketAddr) -> Relay {
        let sock = Arc::new(UdpSocket::bind("127.0.0.1:0").unwrap());
        let up = Arc::new(UdpSocket::bind("127.0.0.1:0").unwrap());
        sock.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
        up.set_read_timeout(Some(Duration::from_millis(50))).unwrap();
        let addr = sock.local_addr().unwrap();
        let daemon = Arc::new(Mutex::new(None));
        let heard = Arc::new(Mutex::new(Vec::new()));
        let stop = Arc::new(AtomicBool::new(false));
        let mut threads = Vec::new();
        {
            let (sock, up, daemon, heard, stop) = (
                sock.clone(),
                up.clone(),
                daemon.clone(),
                heard.clone(),
                stop.clone(),
            );
            threads.push(std::thread::spawn(move || {
                let mut buf = [0u8; 65536];
                while !stop.load(Ordering::Relaxed) {
                    if let Ok((n, from)) = sock.recv_from(&mut buf) {
                        *daemon.lock().unwrap() = Some(from);
                        heard.lock().unwrap().extend(parse_all(&buf[..n]));
                        let _ = up.send_to(&buf[..n], sim);
                    }
                }
            }));
        }
        {
            let (sock, up, daemon, stop) = (sock.clone(), up.clone(), daemon.clone(), stop.clone());
            threads.push(std::thread::spawn(move || {
                let mut buf = [0u8; 65536];
                while !stop.load(Ordering::Relaxed) {
                    if let Ok((n, _)) = up.recv_from(&mut buf) {
                        if let Some(d) = *daemon.lock().unwrap() {
                            let _ = sock.send_to(&buf[..n], d);
                        }
                    }
                }
            }));
        }
        Relay {
            addr,
            sock,
            daemon,
            heard,
            stop,
            threads,
        }
    }

    fn daemon_addr(&self) -> SocketAddr {
        self.daemon.lock().unwrap().expect("the daemon has spoken")
    }

    /// A ground station's frame, routed to the daemon by the "autopilot".
    fn inject(&self, system: u8, component: u8, msg: &MavMessage) {
        self.sock
            .send_to(&frame(system, component, msg), self.daemon_addr())
            .unwrap();
    }

    fn wait_for(&self, limit: Duration, what: impl Fn(&MavMessage) -> bool) -> bool {
        let end = Instant::now() + limit;
        while Instant::now() < end {
            if self.heard.lock().unwrap().iter().any(&what) {
                return true;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        false
    }

    fn count(&self, what: impl Fn(&MavMessage) -> bool) -> usize {
        self.heard.lock().unwrap().iter().filter(|m| what(m)).count()
    }
}

impl Drop for Relay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// A GCS asking to measure here.
fn trigger() -> MavMessage {
    user_1(0.0)
}

fn is_ack(m: &MavMessage, result: Option<MavResult>) -> bool {
    matches!(m, MavMessage::COMMAND_ACK(a) if a.command == MavCmd::MAV_CMD_USER_1 && result.is_none_or(|r| a.result == r))
}

/// Anything that would move the vehicle: a yaw or a mode change.
fn is_control(m: &MavMessage) -> bool {
    match m {
        MavMessage::COMMAND_LONG(c) => matches!(
            c.command,
            MavCmd::MAV_CMD_CONDITION_YAW | MavCmd::MAV_CMD_DO_SET_MODE | MavCmd::MAV_CMD_DO_REPOSITION
        ),
        #[allow(deprecated)]
        MavMessage::SET_MODE(_) => true,
        _ => false,
    }
}

fn start_daemon(cfg: &std::path::Path) -> Child {
    Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args(["run", "--config"])
        .arg(cfg)
        .env("RUST_LOG", "info")
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// SIGTERM, as systemd stops it; returns the exit code and the log.
fn stop_daemon(mut child: Child) -> (Option<i32>, String) {
    use std::io::Read;
    let _ = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status();
    let end = Instant::now() + Duration::from_secs(15);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s.code();
        }
        if Instant::now() > end {
            let _ = child.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut err = String::new();
    child.stderr.take().unwrap().read_to_string(&mut err).unwrap();
    (status, err)
}

fn scenario() -> Scenario {
    let mut s = Scenario::default();
    s.wind.speed_mps = 4.0;
    s.run.speedup = 2.0;
    s.run.seed = 5;
    s
}

/// Simulator, relay and daemon, with the daemon past autopilot discovery.
fn setup(name: &str, extra: &str) -> (std::path::PathBuf, SimServer, Relay, Child) {
    let dir = temp_dir(name);
    let sim = SimServer::start(scenario(), "udpin:127.0.0.1:0", &dir);
    let relay = Relay::start(sim.addr);
    let cfg = write_daemon_config(&dir, &format!("udpout:{}", relay.addr), 16, extra);
    let daemon = start_daemon(&cfg);
    let found = relay.wait_for(
        Duration::from_secs(20),
        |m| matches!(m, MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL),
    );
    if !found {
        let (_, log) = stop_daemon(daemon);
        panic!("the daemon never found the autopilot:\n{log}");
    }
    (dir, sim, relay, daemon)
}

#[test]
fn rogue_senders_reach_nothing_and_are_counted() {
    let (_dir, _sim, relay, daemon) = setup("rogue", "");
    let target = relay.daemon_addr();
    assert_eq!(
        target.ip().to_string(),
        "127.0.0.1",
        "a loopback peer means a loopback socket, not every interface"
    );
    // Another host on the loopback net, posing as the GCS and as the autopilot.
    let rogue = UdpSocket::bind("127.0.0.2:0").expect("127.0.0.2 is loopback on Linux");
    // The right address but the wrong port, posing as the autopilot.
    let neighbour = UdpSocket::bind("127.0.0.1:0").unwrap();
    for _ in 0..3 {
        rogue.send_to(&frame(255, 190, &trigger()), target).unwrap();
        rogue.send_to(&frame(1, 1, &trigger()), target).unwrap();
        neighbour.send_to(&frame(1, 1, &trigger()), target).unwrap();
        std::thread::sleep(Duration::from_millis(200));
    }
    std::thread::sleep(Duration::from_secs(2));
    assert_eq!(
        relay.count(|m| is_ack(m, None)),
        0,
        "no command was even answered"
    );
    assert_eq!(relay.count(is_control), 0, "no command reached the vehicle");
    let (code, log) = stop_daemon(daemon);
    assert_eq!(code, Some(0), "{log}");
    assert!(
        log.contains("dropped a datagram from 127.0.0.2:"),
        "the warning names the source:\n{log}"
    );
    assert!(
        log.contains("9 datagrams dropped from other sources"),
        "every drop is counted:\n{log}"
    );
    assert!(!log.contains("point 0"), "no point started:\n{log}");
}

#[test]
fn triggers_over_the_proper_link_are_checked_against_the_allowlist() {
    let (_dir, _sim, relay, daemon) = setup("allowlist", "");
    // System 77 is not a ground station the operator named.
    relay.inject(77, 190, &trigger());
    let denied = relay.wait_for(Duration::from_secs(5), |m| {
        is_ack(m, Some(MavResult::MAV_RESULT_DENIED))
    });
    let said_why = relay.wait_for(Duration::from_secs(2), |m| {
        matches!(m, MavMessage::STATUSTEXT(s) if String::from_utf8_lossy(&s.text.to_vec()).contains("system 77 not in allowed_systems"))
    });
    std::thread::sleep(Duration::from_millis(500));
    let moved = relay.count(is_control);
    // The operator's GCS (255, the default allowlist).
    relay.inject(255, 190, &trigger());
    let accepted = relay.wait_for(Duration::from_secs(5), |m| {
        is_ack(m, Some(MavResult::MAV_RESULT_ACCEPTED))
    });
    let turning = relay.wait_for(Duration::from_secs(10), is_control);
    let (_, log) = stop_daemon(daemon);
    assert!(denied, "system 77 gets DENIED:\n{log}");
    assert!(said_why, "with a STATUSTEXT saying why:\n{log}");
    assert_eq!(moved, 0, "and nothing moves:\n{log}");
    assert!(
        log.contains("system 77 component 190 refused"),
        "the log names the sender:\n{log}"
    );
    assert!(accepted, "system 255 gets ACCEPTED:\n{log}");
    assert!(turning, "and the point starts:\n{log}");
}

#[test]
fn an_extra_allowed_system_is_obeyed_and_255_no_longer_is() {
    let (_dir, _sim, relay, daemon) = setup("allowlist2", "[trigger]\nallowed_systems = [42]\n");
    relay.inject(255, 190, &trigger());
    let denied = relay.wait_for(Duration::from_secs(5), |m| {
        is_ack(m, Some(MavResult::MAV_RESULT_DENIED))
    });
    relay.inject(42, 190, &trigger());
    let accepted = relay.wait_for(Duration::from_secs(5), |m| {
        is_ack(m, Some(MavResult::MAV_RESULT_ACCEPTED))
    });
    let (_, log) = stop_daemon(daemon);
    assert!(denied && accepted, "{log}");
}

fn unsigned_take_control_config(dir: &std::path::Path, opt_in: bool) -> std::path::PathBuf {
    let p = write_daemon_config(dir, "udpout:127.0.0.1:14550", 16, "");
    let text = std::fs::read_to_string(&p).unwrap();
    let text = if opt_in {
        text
    } else {
        text.replace("allow_unsigned_take_control = true\n", "")
    };
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn take_control_on_an_unsigned_link_needs_the_opt_in() {
    let dir = temp_dir("takecontrol");
    let cfg = unsigned_take_control_config(&dir, false);
    for sub in ["check-config", "run"] {
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_windhover"));
        cmd.arg(sub);
        if sub == "run" {
            cmd.arg("--config");
        }
        cmd.arg(&cfg);
        let (code, _, err) = run_with_limit(cmd, Duration::from_secs(20));
        assert_ne!(code, Some(0), "{sub} must refuse: {err}");
        assert!(
            err.contains("take_control = true on an unsigned link")
                && err.contains("allow_unsigned_take_control"),
            "{sub} says why and how: {err}"
        );
        assert!(
            err.contains("windhover.toml:"),
            "{sub} names the file and line: {err}"
        );
    }
    // With the opt-in, check-config passes and says what was chosen.
    let cfg = unsigned_take_control_config(&dir, true);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_windhover"));
    cmd.arg("check-config").arg(&cfg);
    let (code, out, err) = run_with_limit(cmd, Duration::from_secs(20));
    assert_eq!(code, Some(0), "{err}");
    assert!(out.contains("UNSIGNED link"), "{out}");
    assert!(out.contains("allow_unsigned_take_control"), "{out}");
}

#[test]
fn udp_links_bind_what_the_address_implies_and_count_strangers() {
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .unwrap();
    rt.block_on(async {
        let peer = tokio::net::UdpSocket::bind("127.0.0.1:0").await.unwrap();
        let mut cfg = common::daemon_config(&base_config(4), common::GUESS_AIRFRAME).link;
        cfg.address = format!("udpout:{}", peer.local_addr().unwrap());
        let mut link = windhover::link::open(&cfg).await.unwrap();
        let local = link.local_addr().unwrap();
        assert!(local.ip().is_loopback(), "bound to {local}, not the wildcard");

        let hb = MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA::default());
        let stranger = tokio::net::UdpSocket::bind("127.0.0.2:0").await.unwrap();
        stranger.send_to(&frame(1, 1, &hb), local).await.unwrap();
        peer.send_to(&frame(1, 1, &hb), local).await.unwrap();
        let got = tokio::time::timeout(Duration::from_secs(2), link.rx.recv())
            .await
            .unwrap()
            .unwrap();
        assert_eq!(got.header.system_id, 1);
        assert!(!got.signed);
        // Only the peer's frame came through; the stranger's was counted.
        assert!(tokio::time::timeout(Duration::from_millis(200), link.rx.recv())
            .await
            .is_err());
        assert_eq!(link.stats().dropped(), 1);

        // udpin binds exactly the address given, and then talks only to the
        // first source of a valid frame.
        cfg.address = "udpin:127.0.0.1:0".into();
        let mut server = windhover::link::open(&cfg).await.unwrap();
        let at = server.local_addr().unwrap();
        assert_eq!(at.ip().to_string(), "127.0.0.1");
        stranger.send_to(b"not mavlink at all", at).await.unwrap();
        peer.send_to(&frame(1, 1, &hb), at).await.unwrap();
        let got = tokio::time::timeout(Duration::from_secs(2), server.rx.recv())
            .await
            .unwrap()
            .unwrap();
        assert_eq!(got.header.system_id, 1);
        assert_eq!(server.peer(), Some(peer.local_addr().unwrap()));
        stranger.send_to(&frame(1, 1, &hb), at).await.unwrap();
        assert!(tokio::time::timeout(Duration::from_millis(200), server.rx.recv())
            .await
            .is_err());
        assert_eq!(server.stats().dropped(), 2, "the noise and the late stranger");
    });
}

#[test]
fn on_a_signed_link_unsigned_triggers_are_ignored() {
    use windhover::daemon::{Core, RunMode};
    use windhover::link::Frame;
    let text = base_config(4).replace("[link]\n", "[link]\nsigning_key_file = \"key\"\n");
    let cfg = common::daemon_config(&text, common::GUESS_AIRFRAME);
    let mut core = Core::new(&cfg, RunMode::Daemon);
    let gcs = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: 0,
    };
    // One trigger from the GCS, signed or not; what the core sent back.
    let mut trigger_as = |signed: bool| {
        core.handle_frame(
            Duration::from_secs(1),
            Frame {
                header: gcs,
                msg: trigger(),
                signed,
            },
        );
        let sent: Vec<MavMessage> = std::iter::from_fn(|| core.poll_transmit()).collect();
        (sent, core.refused_triggers())
    };
    let (sent, refused) = trigger_as(false);
    assert!(!sent.iter().any(|m| is_ack(m, None)), "no answer: {sent:?}");
    assert_eq!(refused, 1);
    // The same trigger, signed, is answered (not armed here: DENIED for that
    // reason, which proves it got past the signature check).
    let (sent, refused) = trigger_as(true);
    assert!(sent.iter().any(|m| is_ack(m, None)), "{sent:?}");
    assert_eq!(refused, 1);
}

#[test]
fn the_unit_denies_every_address_it_does_not_allow() {
    let unit =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/systemd/windhover.service")).unwrap();
    let lines: Vec<&str> = unit.lines().map(str::trim).collect();
    // IPAddressAllow= without a deny restricts nothing (systemd.resource-control).
    assert!(lines.contains(&"IPAddressDeny=any"), "{unit}");
    assert!(lines.contains(&"IPAddressAllow=localhost"));
    assert!(lines.contains(&"IPAddressAllow=link-local"));
    let Ok(out) = Command::new("systemd-analyze")
        .args(["security", "--offline=true"])
        .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/systemd/windhover.service"))
        .output()
    else {
        eprintln!("systemd-analyze not installed: exposure not rated here");
        return;
    };
    let text = String::from_utf8_lossy(&out.stdout);
    let Some(level) = text
        .lines()
        .find_map(|l| l.split("Overall exposure level for windhover.service:").nth(1))
        .and_then(|r| r.split_whitespace().next())
        .and_then(|v| v.parse::<f64>().ok())
    else {
        eprintln!("systemd-analyze gave no rating:\n{text}");
        return;
    };
    assert!(level <= 2.0, "exposure {level} > 2.0:\n{text}");
}
