//! The simulator over real loopback sockets, with the mavlink crate playing
//! the companion. Simulated time runs 50x faster than the wall clock, so
//! each test takes well under a second of waiting.

mod common;

use common::{cmd, heartbeat};

use std::net::SocketAddr;
use std::time::Duration;

use mavlink::dialects::ardupilotmega::*;
use mavlink::error::MessageReadError;
use mavlink::{MavHeader, MavlinkReader, MavlinkVersion, SigningConfig, SigningData};
use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::UdpSocket;
use tokio::sync::oneshot;
use windhover_sitl::{bind, RunSummary, Scenario, SitlError, StopReason};

const WAIT: Duration = Duration::from_secs(10);

fn scenario(extra: &str) -> Scenario {
    let text = format!("[run]\nspeedup = 50\n{extra}");
    Scenario::from_toml_str(&text, "test.toml").unwrap()
}

type Running = (
    oneshot::Sender<()>,
    tokio::task::JoinHandle<Result<RunSummary, SitlError>>,
);

async fn start(s: Scenario, link: &str, truth: Option<std::path::PathBuf>) -> (SocketAddr, Running) {
    let server = bind(s, link).await.unwrap();
    let addr = server.local_addr();
    let (tx, rx) = oneshot::channel::<()>();
    let handle = tokio::spawn(server.run(truth, async {
        let _ = rx.await;
    }));
    (addr, (tx, handle))
}

async fn stop(r: Running) -> RunSummary {
    let _ = r.0.send(());
    r.1.await.unwrap().unwrap()
}

/// Decodes every frame in a datagram (or stream chunk).
fn decode(bytes: &[u8], signing: Option<&SigningData>) -> (Vec<(MavHeader, MavMessage)>, usize) {
    let mut reader = MavlinkReader::new(bytes);
    let (mut out, mut bad) = (Vec::new(), 0);
    loop {
        match reader.read_any_message_signed::<MavMessage>(signing) {
            Ok(m) => out.push(m),
            Err(MessageReadError::Io(_)) => break,
            Err(MessageReadError::Parse(_)) => bad += 1,
        }
    }
    (out, bad)
}

fn frame(msg: &MavMessage, seq: u8, signing: Option<&SigningData>) -> Vec<u8> {
    let header = MavHeader {
        system_id: 255,
        component_id: 190,
        sequence: seq,
    };
    let mut buf = Vec::new();
    mavlink::write_versioned_msg_signed(&mut buf, MavlinkVersion::V2, header, msg, signing).unwrap();
    buf
}

struct Companion {
    sock: UdpSocket,
    peer: SocketAddr,
    seq: u8,
    signing: Option<SigningData>,
}

impl Companion {
    async fn new(peer: SocketAddr) -> Self {
        let sock = UdpSocket::bind("127.0.0.1:0").await.unwrap();
        Self {
            sock,
            peer,
            seq: 0,
            signing: None,
        }
    }

    async fn send(&mut self, msg: &MavMessage) {
        self.seq = self.seq.wrapping_add(1);
        let bytes = frame(msg, self.seq, self.signing.as_ref());
        self.sock.send_to(&bytes, self.peer).await.unwrap();
    }

    /// The first message for which `want` returns Some, within the wait.
    async fn until<T>(&mut self, mut want: impl FnMut(&MavMessage) -> Option<T>) -> T {
        let mut buf = vec![0u8; 2048];
        let fut = async {
            loop {
                let (n, _) = self.sock.recv_from(&mut buf).await.unwrap();
                for (_, m) in decode(&buf[..n], self.signing.as_ref()).0 {
                    if let Some(t) = want(&m) {
                        return t;
                    }
                }
            }
        };
        tokio::time::timeout(WAIT, fut)
            .await
            .expect("timed out waiting for a message")
    }

    async fn ack(&mut self, msg: MavMessage) -> MavResult {
        let MavMessage::COMMAND_LONG(c) = &msg else {
            panic!("not a command")
        };
        let command = c.command;
        self.send(&msg).await;
        self.until(|m| match m {
            MavMessage::COMMAND_ACK(a) if a.command == command => Some(a.result),
            _ => None,
        })
        .await
    }
}

fn yaw_deg(m: &MavMessage) -> Option<f64> {
    match m {
        MavMessage::ATTITUDE(a) => Some(f64::from(a.yaw).to_degrees().rem_euclid(360.0)),
        _ => None,
    }
}

#[tokio::test]
async fn ardupilot_over_udp_modes_yaw_and_acks() {
    let (addr, running) = start(scenario(""), "udpin:127.0.0.1:0", None).await;
    let mut c = Companion::new(addr).await;
    c.send(&heartbeat()).await;
    let hb = c
        .until(|m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .await;
    assert_eq!(
        (hb.autopilot, hb.custom_mode),
        (MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA, 4)
    );

    let set_mode = |m: f32| cmd(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, m, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert_eq!(c.ack(set_mode(5.0)).await, MavResult::MAV_RESULT_ACCEPTED);
    c.until(|m| matches!(m, MavMessage::HEARTBEAT(h) if h.custom_mode == 5).then_some(()))
        .await;
    assert_eq!(c.ack(set_mode(4.0)).await, MavResult::MAV_RESULT_ACCEPTED);

    let yaw = |a: f32, relative: f32| {
        cmd(
            MavCmd::MAV_CMD_CONDITION_YAW,
            [a, 0.0, 0.0, relative, 0.0, 0.0, 0.0],
        )
    };
    assert_eq!(c.ack(yaw(400.0, 0.0)).await, MavResult::MAV_RESULT_FAILED);
    assert_eq!(c.ack(yaw(90.0, 2.0)).await, MavResult::MAV_RESULT_FAILED);
    assert_eq!(c.ack(yaw(90.0, 0.0)).await, MavResult::MAV_RESULT_ACCEPTED);
    // The reported heading reaches the target and stays within 2 deg (the
    // windage yaw moment leaves a steady offset of about 1.3 deg here).
    c.until(|m| yaw_deg(m).filter(|y| (y - 90.0).abs() < 2.0)).await;
    let mut n = 0;
    let worst = c
        .until(|m| {
            let y = yaw_deg(m)?;
            n += 1;
            (n == 20).then_some((y - 90.0).abs())
        })
        .await;
    assert!(worst < 2.0, "heading {worst} deg off after settling");
    let summary = stop(running).await;
    assert_eq!(summary.reason, StopReason::Shutdown);
    assert!(summary.messages_received >= 6);
}

#[tokio::test]
async fn set_message_interval_changes_the_attitude_rate() {
    let (addr, running) = start(scenario(""), "udpin:127.0.0.1:0", None).await;
    let mut c = Companion::new(addr).await;
    c.send(&heartbeat()).await;
    async fn times(c: &mut Companion) -> Vec<u32> {
        let mut t = Vec::new();
        c.until(|m| match m {
            MavMessage::ATTITUDE(a) => {
                t.push(a.time_boot_ms);
                (t.len() == 30).then(|| t.clone())
            }
            _ => None,
        })
        .await
    }
    let interval = |t: &[u32]| {
        let mut d: Vec<u32> = t.windows(2).map(|w| w[1] - w[0]).collect();
        d.sort_unstable();
        d[d.len() / 2]
    };
    let before = times(&mut c).await;
    assert_eq!(interval(&before), 250, "default 4 Hz");
    let set = cmd(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [30.0, 20_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(c.ack(set).await, MavResult::MAV_RESULT_ACCEPTED);
    let after = times(&mut c).await;
    assert_eq!(interval(&after), 20, "50 Hz after SET_MESSAGE_INTERVAL");
    stop(running).await;
}

#[tokio::test]
async fn px4_over_udpout_is_silent_until_it_hears_a_heartbeat() {
    let mut c = Companion::new("127.0.0.1:9".parse().unwrap()).await;
    let me = c.sock.local_addr().unwrap();
    let s = scenario("[autopilot]\nflavour = \"px4\"\n[wind]\nturbulence_sd_mps = 0.1\n");
    let (addr, running) = start(s, &format!("udpout:{me}"), None).await;
    c.peer = SocketAddr::from(([127, 0, 0, 1], addr.port()));
    let mut buf = [0u8; 512];
    // 0.3 s of wall clock is 15 s of simulated time: PX4 would have sent
    // 15 heartbeats by now if it were not waiting for us.
    let silent = tokio::time::timeout(Duration::from_millis(300), c.sock.recv_from(&mut buf)).await;
    assert!(silent.is_err(), "PX4 spoke before hearing a heartbeat");
    c.send(&heartbeat()).await;
    let hb = c
        .until(|m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.clone()),
            _ => None,
        })
        .await;
    assert_eq!(hb.autopilot, MavAutopilot::MAV_AUTOPILOT_PX4);
    assert_eq!(hb.custom_mode, (4 << 16) | (3 << 24));
    let esc = cmd(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [291.0, 100_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    assert_eq!(c.ack(esc).await, MavResult::MAV_RESULT_ACCEPTED);
    let status = c
        .until(|m| match m {
            MavMessage::ESC_STATUS(e) => Some(e.clone()),
            _ => None,
        })
        .await;
    assert!(status.rpm.iter().all(|r| *r > 1000) && status.voltage.iter().all(|v| *v > 14.0));
    let nan = f32::NAN;
    let reposition = cmd(
        MavCmd::MAV_CMD_DO_REPOSITION,
        [-1.0, 0.0, 0.0, std::f32::consts::FRAC_PI_2, nan, nan, nan],
    );
    assert_eq!(c.ack(reposition).await, MavResult::MAV_RESULT_ACCEPTED);
    c.until(|m| yaw_deg(m).filter(|y| (y - 90.0).abs() < 2.0)).await;
    stop(running).await;
}

#[tokio::test]
async fn tcp_link_and_garbage_on_input() {
    let (addr, running) = start(scenario(""), "tcpin:127.0.0.1:0", None).await;
    let mut stream = tokio::net::TcpStream::connect(addr).await.unwrap();
    // Garbage first: random bytes, a truncated frame, a frame with a bad CRC.
    let mut junk: Vec<u8> = (0..2000u32)
        .map(|i| (i.wrapping_mul(2_654_435_761) >> 13) as u8)
        .collect();
    let good = frame(
        &cmd(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0]),
        1,
        None,
    );
    junk.extend_from_slice(&good[..good.len() / 2]);
    let mut bad = good.clone();
    let last = bad.len() - 1;
    bad[last] ^= 0xff;
    junk.extend_from_slice(&bad);
    stream.write_all(&junk).await.unwrap();
    let mut buf = vec![0u8; 4096];
    let mut pending = Vec::new();
    let result = tokio::time::timeout(WAIT, async {
        loop {
            // A false start marker in the junk can claim a long frame and
            // hold the parser until enough bytes arrive; a real companion
            // keeps talking, so this one resends until it is answered.
            stream.write_all(&good).await.unwrap();
            let n = match tokio::time::timeout(Duration::from_millis(50), stream.read(&mut buf)).await {
                Ok(n) => n.unwrap(),
                Err(_) => continue,
            };
            assert!(n > 0, "server closed the connection");
            pending.extend_from_slice(&buf[..n]);
            for (_, m) in decode(&pending, None).0 {
                if let MavMessage::COMMAND_ACK(a) = m {
                    return a.result;
                }
            }
            // Keep only the tail in case a frame straddles two reads.
            let keep = pending.len().saturating_sub(600);
            pending.drain(..keep);
        }
    })
    .await
    .expect("no ACK over TCP");
    assert_eq!(result, MavResult::MAV_RESULT_ACCEPTED);
    let summary = stop(running).await;
    assert!(summary.messages_received >= 1);
}

#[tokio::test]
async fn signing_rejects_unsigned_commands() {
    let key = "42".repeat(32);
    let s = scenario(&format!("[autopilot]\nsigning_key_hex = \"{key}\"\n"));
    let (addr, running) = start(s, "udpin:127.0.0.1:0", None).await;
    let mut c = Companion::new(addr).await;
    let key_bytes = [0x42u8; 32];
    let set_mode = cmd(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    // Unsigned: the server learns our address from the datagram but drops the command.
    c.send(&set_mode).await;
    c.signing = Some(SigningData::from_config(SigningConfig::new(
        key_bytes, 1, true, false,
    )));
    // Its own frames arrive signed with the key (we verify and reject unsigned).
    let hb = c
        .until(|m| match m {
            MavMessage::HEARTBEAT(h) => Some(h.custom_mode),
            _ => None,
        })
        .await;
    assert_eq!(hb, 4, "the unsigned mode change must have been ignored");
    assert_eq!(c.ack(set_mode).await, MavResult::MAV_RESULT_ACCEPTED);
    let summary = stop(running).await;
    assert_eq!(
        summary.messages_received, 1,
        "only the signed command may get through"
    );
}

#[tokio::test]
async fn corrupt_bytes_fault_damages_frames() {
    let s = scenario("[[fault]]\nat_s = 0\nkind = \"corrupt_bytes\"\nrate = 0.02\n");
    let (addr, running) = start(s, "udpin:127.0.0.1:0", None).await;
    let c = Companion::new(addr).await;
    c.sock.send_to(&frame(&heartbeat(), 0, None), addr).await.unwrap();
    let mut buf = [0u8; 2048];
    let (mut datagrams, mut decoded) = (0, 0);
    tokio::time::timeout(WAIT, async {
        while datagrams < 200 {
            let (n, _) = c.sock.recv_from(&mut buf).await.unwrap();
            datagrams += 1;
            decoded += decode(&buf[..n], None).0.len();
        }
    })
    .await
    .unwrap();
    // About 1 - 0.98^40 of 40-byte frames are hit: most but not all.
    assert!(
        decoded < datagrams * 8 / 10 && decoded > datagrams / 10,
        "{decoded} of {datagrams} decoded"
    );
    stop(running).await;
}

#[tokio::test]
async fn truth_file_and_duration() {
    let dir = std::env::temp_dir().join(format!("windhover-sitl-truth-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("truth.jsonl");
    let mut s = scenario("");
    s.run.speedup = 10.0;
    s.run.duration_s = Some(3.0);
    let (addr, running) = start(s, "udpin:127.0.0.1:0", Some(path.clone())).await;
    let mut c = Companion::new(addr).await;
    c.send(&cmd(
        MavCmd::MAV_CMD_CONDITION_YAW,
        [45.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ))
    .await;
    let summary = tokio::time::timeout(WAIT, running.1)
        .await
        .unwrap()
        .unwrap()
        .unwrap();
    assert_eq!(summary.reason, StopReason::Duration);
    assert!((summary.sim_time_s - 3.0).abs() < 0.01);
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let states: Vec<&serde_json::Value> = lines.iter().filter(|l| l["kind"] == "state").collect();
    assert!((30..=31).contains(&states.len()), "{} state lines", states.len());
    for (i, s) in states.iter().enumerate() {
        let t = s["t_s"].as_f64().unwrap();
        assert!((t - 0.1 * i as f64).abs() < 1e-6, "line {i}: t_s {t}");
        for key in [
            "lat_deg",
            "lon_deg",
            "alt_m_msl",
            "wind_n_mps",
            "wind_e_mps",
            "wind_speed_mps",
            "wind_from_deg",
            "roll_deg",
            "pitch_deg",
            "yaw_deg",
        ] {
            assert!(s[key].is_number(), "{key} missing");
        }
        assert_eq!(s["motor_power_w"].as_array().unwrap().len(), 4);
        assert_eq!(s["mode"], "GUIDED");
        let from = s["wind_from_deg"].as_f64().unwrap();
        assert!((0.0..360.0).contains(&from));
    }
    let cmds: Vec<&serde_json::Value> = lines.iter().filter(|l| l["kind"] == "command").collect();
    assert_eq!(cmds.len(), 1);
    assert_eq!(cmds[0]["command"], "MAV_CMD_CONDITION_YAW");
    assert_eq!(cmds[0]["result"], "MAV_RESULT_ACCEPTED");
    assert_eq!(cmds[0]["params"][0], 45.0);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_binary_prints_its_address_and_stops_at_its_duration() {
    use std::io::BufRead;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_windhover-sitl"))
        .args([
            "--listen",
            "udpin:127.0.0.1:0",
            "--speedup",
            "20",
            "--duration",
            "10",
        ])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut line = String::new();
    std::io::BufReader::new(stdout).read_line(&mut line).unwrap();
    let addr: SocketAddr = line
        .trim()
        .strip_prefix("LISTENING ")
        .unwrap_or_else(|| panic!("{line:?}"))
        .parse()
        .unwrap();
    let sock = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    sock.set_read_timeout(Some(WAIT)).unwrap();
    sock.send_to(&frame(&heartbeat(), 0, None), addr).unwrap();
    let mut buf = [0u8; 2048];
    let (n, _) = sock.recv_from(&mut buf).unwrap();
    assert!(!decode(&buf[..n], None).0.is_empty());
    // 10 simulated seconds at 20x: it exits by itself after half a second.
    let deadline = std::time::Instant::now() + WAIT;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success());
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "binary did not stop at --duration"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // A bad scenario stops with file, line and reason.
    let dir = std::env::temp_dir().join(format!("windhover-sitl-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[vehicle]\nmass_kg = 2\nwings = 2\n").unwrap();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_windhover-sitl"))
        .args([
            "--scenario",
            bad.to_str().unwrap(),
            "--listen",
            "udpin:127.0.0.1:0",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad.toml:3:") && err.contains("wings"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

#[cfg(unix)]
#[test]
fn the_binary_stops_on_sigterm() {
    use std::io::BufRead;
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_windhover-sitl"))
        .args(["--listen", "tcpin:127.0.0.1:0"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let mut line = String::new();
    std::io::BufReader::new(child.stdout.take().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.starts_with("LISTENING 127.0.0.1:"), "{line:?}");
    let killed = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let deadline = std::time::Instant::now() + WAIT;
    loop {
        if let Some(status) = child.try_wait().unwrap() {
            assert!(status.success(), "exit status {status:?}");
            break;
        }
        assert!(std::time::Instant::now() < deadline, "did not stop on SIGTERM");
        std::thread::sleep(Duration::from_millis(20));
    }
}
