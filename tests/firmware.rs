//! windhover against the real autopilots' own simulators: ArduCopter SITL
//! and PX4 SIH, prebuilt in `../shared/firmware/`. A small ground station
//! here sets the wind, arms and takes off (the daemon never does), then the
//! `windhover` binary measures over the autopilot's companion link exactly
//! as on a vehicle, and the answer is compared with the wind the firmware
//! was told to blow.
//!
//! Where the folder is missing the tests skip with a message; CI sets
//! WINDHOVER_REQUIRE_FIRMWARE=1 so that there they fail instead.
//! PX4 may broadcast, so its test re-runs itself inside a private network
//! namespace (`unshare -n`, loopback only).

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use common::*;
use mavlink::dialects::ardupilotmega::{self as apm, MavCmd, MavMessage};
use mavlink::{MavConnection, MavHeader};
use windhover::point::Record;

/// One firmware at a time: they bind fixed ports.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn firmware_dir() -> Option<PathBuf> {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/firmware");
    if d.join("ardupilot/start.sh").exists() && d.join("px4/start.sh").exists() {
        return Some(d);
    }
    if std::env::var_os("WINDHOVER_REQUIRE_FIRMWARE").is_some() {
        panic!(
            "WINDHOVER_REQUIRE_FIRMWARE is set but {} has no firmware",
            d.display()
        );
    }
    eprintln!(
        "skipped: no real firmware at {} (../shared/firmware)",
        d.display()
    );
    None
}

/// A started simulator process, stopped on drop.
struct Firmware {
    pid: String,
    log: PathBuf,
    /// When we started it ourselves (PX4), to reap it.
    child: Option<std::process::Child>,
}

impl Drop for Firmware {
    fn drop(&mut self) {
        let _ = Command::new("kill").arg(&self.pid).status();
        std::thread::sleep(Duration::from_millis(300));
        let _ = Command::new("kill").args(["-9", &self.pid]).status();
        if let Some(c) = self.child.as_mut() {
            let _ = c.wait();
        }
    }
}

impl Firmware {
    fn start(script: &Path, args: &[&str], dir: &Path, env: &[(String, String)]) -> Firmware {
        let out = Command::new(script)
            .args(args)
            .current_dir(dir)
            .envs(env.iter().cloned())
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}: {}",
            script.display(),
            String::from_utf8_lossy(&out.stderr)
        );
        let pid = String::from_utf8_lossy(&out.stdout).trim().to_string();
        let log = std::fs::read_dir(dir)
            .unwrap()
            .filter_map(|e| e.ok().map(|e| e.path()))
            .find(|p| p.extension().is_some_and(|x| x == "log"))
            .unwrap_or_else(|| dir.join("firmware.log"));
        Firmware {
            pid,
            log,
            child: None,
        }
    }

    /// PX4 the way its start.sh starts it, but with the px4-<command>
    /// aliases as symlinks to the binary: in this copy of the folder they
    /// are plain files (the symlinks were flattened), and start.sh puts that
    /// folder first on PATH, so PX4's own startup script cannot run them.
    fn start_px4(px4: &Path, dir: &Path, env: &[(String, String)]) -> Firmware {
        let bin = dir.join("bin");
        std::fs::create_dir_all(&bin).unwrap();
        for e in std::fs::read_dir(px4).unwrap().flatten() {
            let name = e.file_name().to_string_lossy().to_string();
            if name.ends_with(".sh") {
                let _ = std::os::unix::fs::symlink(e.path(), bin.join(&name));
            } else if name == "px4" || name.starts_with("px4-") {
                let _ = std::os::unix::fs::symlink(px4.join("px4"), bin.join(&name));
            }
        }
        let path = format!("{}:{}", bin.display(), std::env::var("PATH").unwrap_or_default());
        let log = dir.join("px4.log");
        let child = Command::new(bin.join("px4"))
            .arg("-d")
            .arg("-w")
            .arg(dir)
            .arg(px4.join("etc"))
            .current_dir(dir)
            .env("PATH", path)
            .env("PX4_SIM_MODEL", "sihsim_quadx")
            .env("PX4_SIMULATOR", "sihsim")
            .envs(env.iter().cloned())
            .stdin(std::process::Stdio::null())
            .stdout(std::fs::File::create(&log).unwrap())
            .stderr(std::fs::File::create(dir.join("px4.err")).unwrap())
            .spawn()
            .unwrap();
        Firmware {
            pid: child.id().to_string(),
            log,
            child: Some(child),
        }
    }

    fn log_tail(&self) -> String {
        let t = std::fs::read_to_string(&self.log).unwrap_or_default();
        t.lines()
            .rev()
            .take(30)
            .collect::<Vec<_>>()
            .into_iter()
            .rev()
            .collect::<Vec<_>>()
            .join("\n")
    }
}

type Conn = Box<dyn MavConnection<MavMessage> + Send + Sync>;

/// The ground station: system 255, as the operator's would be.
struct Gcs {
    conn: Conn,
    target: u8,
    alt_rel_m: f64,
    /// Where the vehicle is, degE7.
    lat_lon_e7: (i32, i32),
    armed: bool,
    custom_mode: u32,
    beat: Instant,
    /// The autopilot's own heading (ATTITUDE), deg, and its yaw rate, deg/s.
    est_yaw_deg: Option<f64>,
    est_yaw_rate_dps: f64,
    /// The autopilot's roll and pitch (ATTITUDE), deg.
    est_roll_pitch_deg: (f64, f64),
    /// SIH's truth against the autopilot, with the heading steady.
    tilts: Vec<TiltSample>,
    /// Simulator truth minus the autopilot's heading, deg, as they come.
    heading_errors: Vec<f64>,
    /// The EKF's own yaw sd (PX4 ODOMETRY pose covariance), deg.
    yaw_sd_deg: Vec<f64>,
    /// The autopilot's heading against its gyros (ATTITUDE), as the
    /// daemon tracks it.
    track: windhover::yaw_track::YawTrack,
    /// (vehicle time s, truth minus the autopilot's heading deg, the
    /// tracker then), for the whole session.
    series: Vec<(f64, f64, Option<windhover::yaw_track::YawDrift>)>,
}

/// One steady-heading sample of SIH's truth against the autopilot.
struct TiltSample {
    /// Vehicle time, s.
    t: f64,
    /// True tilt vector, north and east tangents (`tilt_vector_ne`).
    truth: [f64; 2],
    /// The autopilot's.
    est: [f64; 2],
    /// True ground velocity, north and east, m/s.
    vel: [f64; 2],
}

impl Gcs {
    fn connect(address: &str, limit: Duration) -> Gcs {
        let end = Instant::now() + limit;
        let conn = loop {
            match mavlink::connect::<MavMessage>(address) {
                Ok(c) => break c,
                Err(e) if Instant::now() < end => {
                    let _ = e;
                    std::thread::sleep(Duration::from_millis(300));
                }
                Err(e) => panic!("connecting {address}: {e}"),
            }
        };
        let mut g = Gcs {
            conn: Box::new(conn),
            target: 1,
            alt_rel_m: 0.0,
            lat_lon_e7: (0, 0),
            armed: false,
            custom_mode: 0,
            beat: Instant::now() - Duration::from_secs(5),
            est_yaw_deg: None,
            est_yaw_rate_dps: 0.0,
            est_roll_pitch_deg: (0.0, 0.0),
            tilts: Vec::new(),
            heading_errors: Vec::new(),
            yaw_sd_deg: Vec::new(),
            track: Default::default(),
            series: Vec::new(),
        };
        g.conn.set_protocol_version(mavlink::MavlinkVersion::V2);
        g.conn.set_allow_recv_any_version(true);
        g
    }

    fn send(&mut self, m: &MavMessage) {
        let h = MavHeader {
            system_id: 255,
            component_id: 190,
            sequence: 0,
        };
        let _ = self.conn.send(&h, m);
    }

    /// Read one message (keeping our HEARTBEAT going).
    fn pump(&mut self) -> Option<MavMessage> {
        if self.beat.elapsed() > Duration::from_secs(1) {
            self.beat = Instant::now();
            self.send(&MavMessage::HEARTBEAT(apm::HEARTBEAT_DATA {
                mavtype: apm::MavType::MAV_TYPE_GCS,
                autopilot: apm::MavAutopilot::MAV_AUTOPILOT_INVALID,
                ..Default::default()
            }));
        }
        let (h, m) = self.conn.recv().ok()?;
        match &m {
            MavMessage::HEARTBEAT(hb)
                if hb.autopilot != apm::MavAutopilot::MAV_AUTOPILOT_INVALID && h.component_id == 1 =>
            {
                self.target = h.system_id as u8;
                self.armed = hb
                    .base_mode
                    .contains(apm::MavModeFlag::MAV_MODE_FLAG_SAFETY_ARMED);
                self.custom_mode = hb.custom_mode;
            }
            MavMessage::GLOBAL_POSITION_INT(p) => {
                self.alt_rel_m = f64::from(p.relative_alt) / 1000.0;
                self.lat_lon_e7 = (p.lat, p.lon);
            }
            MavMessage::ATTITUDE(a) => {
                let deg = |r: f32| f64::from(r).to_degrees();
                self.est_yaw_deg = Some(deg(a.yaw));
                let att = windhover::input::Attitude {
                    roll_deg: deg(a.roll),
                    pitch_deg: deg(a.pitch),
                    yaw_deg: deg(a.yaw).rem_euclid(360.0),
                    rates_dps: [deg(a.rollspeed), deg(a.pitchspeed), deg(a.yawspeed)],
                };
                self.track.feed(u64::from(a.time_boot_ms), &att);
                self.est_yaw_rate_dps = att.rates_dps[2];
                self.est_roll_pitch_deg = (att.roll_deg, att.pitch_deg);
            }
            MavMessage::HIL_STATE_QUATERNION(t) => {
                let [w, x, y, z] = t.attitude_quaternion.map(f64::from);
                let vel = [f64::from(t.vx) / 100.0, f64::from(t.vy) / 100.0];
                let true_yaw = (2.0 * (w * z + x * y))
                    .atan2(1.0 - 2.0 * (y * y + z * z))
                    .to_degrees();
                if let Some(est) = self.est_yaw_deg {
                    self.heading_errors.push(angle_diff(true_yaw, est));
                    // Truth and ATTITUDE are not sampled at the same
                    // instant: only a steady heading compares them well.
                    let now = self.track.current();
                    let t = now.map_or(f64::NAN, |d| d.t_ms / 1000.0);
                    let d = now.filter(|_| self.est_yaw_rate_dps.abs() < 2.0);
                    self.series.push((t, angle_diff(true_yaw, est), d));
                    if d.is_some() {
                        let roll = (2.0 * (w * x + y * z))
                            .atan2(1.0 - 2.0 * (x * x + y * y))
                            .to_degrees();
                        let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin().to_degrees();
                        let tv = windhover::estimator::direction::tilt_vector_ne;
                        let (er, ep) = self.est_roll_pitch_deg;
                        self.tilts.push(TiltSample {
                            t,
                            truth: tv(roll, pitch, true_yaw),
                            est: tv(er, ep, est),
                            vel,
                        });
                    }
                }
            }
            MavMessage::ODOMETRY(o) if o.pose_covariance[20].is_finite() && o.pose_covariance[20] >= 0.0 => {
                self.yaw_sd_deg
                    .push(f64::from(o.pose_covariance[20]).sqrt().to_degrees());
            }
            _ => {}
        }
        Some(m)
    }

    fn wait(&mut self, limit: Duration, mut done: impl FnMut(&mut Gcs, &MavMessage) -> bool) -> bool {
        let end = Instant::now() + limit;
        while Instant::now() < end {
            if let Some(m) = self.pump() {
                if done(self, &m) {
                    return true;
                }
            }
        }
        false
    }

    fn command(&mut self, command: MavCmd, p: [f32; 7]) {
        let to = windhover::outbound::Target {
            system: self.target,
            component: 1,
        };
        let m = windhover::outbound::command_long(to, command, p);
        self.send(&m);
    }

    /// PARAM_SET once, not waiting for its PARAM_VALUE (a stream of them
    /// over TCP, which loses none).
    fn set_param_once(&mut self, name: &str, value: f32) {
        let mut id = [0u8; 16];
        id[..name.len()].copy_from_slice(name.as_bytes());
        self.send(&MavMessage::PARAM_SET(apm::PARAM_SET_DATA {
            target_system: self.target,
            target_component: 1,
            param_id: id.into(),
            param_value: value,
            param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
        }));
    }

    fn set_param(&mut self, name: &str, value: f32) {
        let mut id = [0u8; 16];
        id[..name.len()].copy_from_slice(name.as_bytes());
        for _ in 0..5 {
            let m = MavMessage::PARAM_SET(apm::PARAM_SET_DATA {
                target_system: self.target,
                target_component: 1,
                param_id: id.into(),
                param_value: value,
                param_type: apm::MavParamType::MAV_PARAM_TYPE_REAL32,
            });
            self.send(&m);
            let ok = self.wait(Duration::from_secs(2), |_, m| match m {
                MavMessage::PARAM_VALUE(v) => {
                    let got = String::from_utf8_lossy(&v.param_id.to_vec())
                        .trim_end_matches('\0')
                        .to_string();
                    got == name && (v.param_value - value).abs() <= 1e-3 * value.abs().max(1.0)
                }
                _ => false,
            });
            if ok {
                return;
            }
        }
        panic!("the autopilot did not take {name} = {value}");
    }
}

impl Gcs {
    /// Upload a mission as a ground station does (MISSION_COUNT, then an
    /// item for each request); the autopilot's MISSION_ACK.
    // Older firmware asks with the deprecated MISSION_REQUEST.
    #[allow(deprecated)]
    fn upload_mission(&mut self, items: &[apm::MISSION_ITEM_INT_DATA]) -> Option<apm::MavMissionResult> {
        let count = apm::MISSION_COUNT_DATA {
            count: items.len() as u16,
            target_system: self.target,
            target_component: 1,
            ..Default::default()
        };
        self.send(&MavMessage::MISSION_COUNT(count));
        let mut result = None;
        self.wait(Duration::from_secs(20), |g, m| {
            let seq = match m {
                MavMessage::MISSION_REQUEST_INT(r) => r.seq,
                MavMessage::MISSION_REQUEST(r) => r.seq,
                MavMessage::MISSION_ACK(a) => {
                    result = Some(a.mavtype);
                    return true;
                }
                _ => return false,
            };
            if let Some(item) = items.get(usize::from(seq)) {
                let mut item = item.clone();
                item.target_system = g.target;
                g.send(&MavMessage::MISSION_ITEM_INT(item));
            }
            false
        });
        result
    }
}

/// A mission item at `at` (degE7; PX4 takes 0, 0 literally, ArduPilot
/// as "here"), `alt_m` above home, held `hold_s`.
fn mission_item(
    seq: u16,
    command: MavCmd,
    at: (i32, i32),
    alt_m: f32,
    hold_s: f32,
) -> apm::MISSION_ITEM_INT_DATA {
    apm::MISSION_ITEM_INT_DATA {
        param1: hold_s,
        x: at.0,
        y: at.1,
        z: alt_m,
        seq,
        command,
        target_component: 1,
        frame: apm::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
        autocontinue: 1,
        ..Default::default()
    }
}

/// Run `windhover measure` over `link` with `airframe`; the record.
/// `extra` goes into `[manoeuvre]` (a table header in it starts another).
fn measure(dir: &Path, link: &str, airframe: &str, steps: usize, extra: &str) -> (Option<Record>, String) {
    let (_, out, err) = run_windhover(dir, link, airframe, steps, extra, &["measure"]);
    let rec = out
        .lines()
        .rev()
        .find_map(|l| serde_json::from_str::<Record>(l).ok());
    (rec, err)
}

/// Run `windhover SUBCOMMAND.. --config` with a config written into `dir`;
/// (exit code, stdout, stderr).
fn run_windhover(
    dir: &Path,
    link: &str,
    airframe: &str,
    steps: usize,
    extra: &str,
    subcommand: &[&str],
) -> (Option<i32>, String, String) {
    let cfg = windhover_config(dir, link, airframe, steps, extra);
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_windhover"));
    cmd.args(subcommand)
        .arg("--config")
        .arg(&cfg)
        .env("RUST_LOG", "info");
    run_with_limit(cmd, Duration::from_secs(400))
}

/// The daemon's config for the firmware tests, written into `dir`.
fn windhover_config(dir: &Path, link: &str, airframe: &str, steps: usize, extra: &str) -> PathBuf {
    let text = format!(
        r#"
[link]
address = "{link}"
[airframe]
file = "airframe.toml"
[manoeuvre]
steps = {steps}
{extra}
[output]
results = "results.jsonl"
tlog = "link.tlog"
"#
    );
    write_config_files(dir, airframe, &text)
}

fn report(what: &str, r: &Record, truth_speed: f64, truth_from: f64) -> (f64, f64) {
    let (s, f) = (r.speed_mps.unwrap_or(f64::NAN), r.from_deg.unwrap_or(f64::NAN));
    let (ds, df) = (s - truth_speed, angle_diff(f, truth_from));
    eprintln!(
        "{what}: {} {s:.2} m/s from {f:.1} deg (truth {truth_speed:.2} from {truth_from:.1}: {ds:+.2} m/s, {df:+.1} deg), \
         {:.1} s of flight, paper {:.2} m/s",
        r.status,
        r.duration_s,
        r.paper.speed_mps.unwrap_or(f64::NAN)
    );
    (ds, df)
}

/// A flying vehicle: the firmware, its GCS link kept alive between points.
struct Session {
    dir: PathBuf,
    gcs: Option<Gcs>,
    pump: Option<(std::thread::JoinHandle<Gcs>, Arc<AtomicBool>)>,
    /// Stopped when the session is dropped.
    _firmware: Firmware,
    link: String,
    airframe: &'static str,
    points: usize,
}

impl Session {
    fn gcs(&mut self) -> &mut Gcs {
        if let Some((h, stop)) = self.pump.take() {
            stop.store(true, Ordering::Relaxed);
            self.gcs = Some(h.join().unwrap());
        }
        self.gcs.as_mut().unwrap()
    }

    /// Keep the GCS link alive in the background (HEARTBEATs, reading).
    fn release(&mut self) {
        if let Some(mut g) = self.gcs.take() {
            let stop = Arc::new(AtomicBool::new(false));
            let s = stop.clone();
            let h = std::thread::spawn(move || {
                while !s.load(Ordering::Relaxed) {
                    g.pump();
                }
                g
            });
            self.pump = Some((h, stop));
        }
    }

    /// One `windhover measure` point; (record or None, daemon log).
    fn measure(&mut self, steps: usize, extra: &str) -> (Option<Record>, String) {
        self.measure_with(self.airframe, steps, extra)
    }

    /// The same with another airframe file (a name in config/airframes,
    /// or a path).
    fn measure_with(&mut self, airframe: &str, steps: usize, extra: &str) -> (Option<Record>, String) {
        let link = self.link.clone();
        self.measure_via(&link, airframe, steps, extra)
    }

    /// One `windhover measure` point over another link (a relay).
    fn measure_over(&mut self, link: &str, steps: usize, extra: &str) -> (Option<Record>, String) {
        self.measure_via(link, self.airframe, steps, extra)
    }

    /// One point over `link` with `airframe`, in a directory of its own.
    fn measure_via(
        &mut self,
        link: &str,
        airframe: &str,
        steps: usize,
        extra: &str,
    ) -> (Option<Record>, String) {
        let g = self.gcs();
        g.heading_errors.clear();
        g.yaw_sd_deg.clear();
        self.release();
        let d = self.dir.join(format!("p{}", self.points));
        self.points += 1;
        std::fs::create_dir_all(&d).unwrap();
        measure(&d, link, airframe, steps, extra)
    }

    /// `windhover self-calibrate`: the wind it found (speed, from) and its log.
    fn self_calibrate(&mut self, extra: &str) -> (Option<(f64, f64)>, String) {
        let g = self.gcs();
        g.heading_errors.clear();
        g.yaw_sd_deg.clear();
        self.release();
        let d = self.dir.join(format!("p{}", self.points));
        self.points += 1;
        std::fs::create_dir_all(&d).unwrap();
        let out = d.join("calibrated.toml");
        let out = out.to_string_lossy();
        let sub = ["self-calibrate", "-o", out.as_ref()];
        let (code, _, err) = run_windhover(&d, &self.link, self.airframe, 16, extra, &sub);
        if code != Some(0) {
            return (None, err);
        }
        let af = windhover::airframe::Airframe::load(&d.join("calibrated.toml"));
        assert!(af.is_ok(), "the calibrated airframe loads: {af:?}");
        // "wind during the pattern: S m/s from F deg (..."
        let found = err.lines().find_map(|l| {
            let w: Vec<&str> = l
                .split("wind during the pattern: ")
                .nth(1)?
                .split_whitespace()
                .collect();
            Some((w.first()?.parse().ok()?, w.get(3)?.parse().ok()?))
        });
        (found, err)
    }

    /// One `windhover run` that self-calibrates (MAV_CMD_USER_1 param1 = 2
    /// from this GCS, forwarded by the autopilot) and then measures a point
    /// (param1 = 0) in the same run, with the airframe it found
    /// (`[calibration] apply`) and its heading followed through the gyros
    /// from the pattern's end.
    fn calibrate_then_measure(&mut self, steps: usize, extra: &str) -> CalibratedPoint {
        let d = self.dir.join(format!("p{}", self.points));
        self.points += 1;
        std::fs::create_dir_all(&d).unwrap();
        // FW_EXTRA may carry a [calibration] table of its own (other legs).
        let output = "[calibration]\noutput = \"calibrated.toml\"";
        let extra = if extra.contains("[calibration]\n") {
            extra.replacen("[calibration]", output, 1)
        } else {
            format!("{extra}\n{output}")
        };
        let cfg = windhover_config(&d, &self.link, self.airframe, steps, &extra);
        let log = std::fs::File::create(d.join("daemon.log")).unwrap();
        let child = Command::new(env!("CARGO_BIN_EXE_windhover"))
            .args(["run", "--config"])
            .arg(&cfg)
            .env("RUST_LOG", "info")
            .stderr(log)
            .spawn()
            .unwrap();
        let calibrated = d.join("calibrated.toml");
        let g = self.gcs();
        // The daemon finds the autopilot, then the pattern (about 170 s
        // of flight, 4x real time).
        // A trigger the daemon cannot take yet waits in it (trigger_pending).
        g.wait(Duration::from_secs(3), |_, _| false);
        g.send(&user_1(2.0));
        let done = g.wait(Duration::from_secs(240), |_, _| calibrated.exists());
        let pattern_end = g.track.current().map_or(f64::NAN, |d| d.t_ms / 1000.0);
        let mut record = None;
        if done {
            g.wait(Duration::from_secs(3), |_, _| false);
            let results = d.join("results.jsonl");
            g.send(&user_1(0.0));
            g.wait(Duration::from_secs(200), |_, m| {
                matches!(m, MavMessage::HEARTBEAT(_))
                    && !wait_for_records(&results, 1, Duration::ZERO).is_empty()
            });
            record = wait_for_records(&results, 1, Duration::ZERO).into_iter().next();
        }
        let status = terminate(child);
        assert!(status.success(), "exit after SIGTERM: {status:?}");
        let log = std::fs::read_to_string(d.join("daemon.log")).unwrap_or_default();
        // "windhover: self-cal wind 6.0 m/s from 241, CdA 0.001"
        let found = log.lines().find_map(|t| {
            let w: Vec<&str> = t.split("self-cal wind ").nth(1)?.split_whitespace().collect();
            Some((
                w.first()?.parse().ok()?,
                w.get(3)?.trim_end_matches(',').parse().ok()?,
            ))
        });
        CalibratedPoint {
            calibrated,
            found,
            record,
            pattern_end_s: pattern_end,
            log,
        }
    }

    /// Between vehicle times t0 and t1, s: the magnitudes of the mean true
    /// tilt vector and of the autopilot's (tangents), heading steady, and
    /// the mean true ground velocity then (north, east, m/s).
    fn mean_tilts_between(&mut self, t0: f64, t1: f64) -> Option<(f64, f64, [f64; 2])> {
        let w: Vec<_> = self
            .gcs()
            .tilts
            .iter()
            .filter(|x| x.t >= t0 && x.t <= t1)
            .collect();
        if w.len() < 50 {
            return None;
        }
        let n = w.len() as f64;
        let (mut t, mut e, mut v) = ([0.0, 0.0], [0.0, 0.0], [0.0, 0.0]);
        for x in &w {
            t = [t[0] + x.truth[0], t[1] + x.truth[1]];
            e = [e[0] + x.est[0], e[1] + x.est[1]];
            v = [v[0] + x.vel[0], v[1] + x.vel[1]];
        }
        Some((
            (t[0] / n).hypot(t[1] / n),
            (e[0] / n).hypot(e[1] / n),
            [v[0] / n, v[1] / n],
        ))
    }

    /// The true heading error (mean, sd) between vehicle times t0 and t1, s.
    fn heading_error_between(&mut self, t0: f64, t1: f64) -> Option<(f64, f64)> {
        let e: Vec<f64> = self
            .gcs()
            .series
            .iter()
            .filter(|(t, _, _)| *t >= t0 && *t <= t1)
            .map(|(_, e, _)| *e)
            .collect();
        mean_sd(&e)
    }

    /// The true heading error during the last point: (mean, sd) deg, and
    /// the mean of the EKF's own yaw sd.
    fn heading_error(&mut self) -> Option<(f64, f64, f64)> {
        let g = self.gcs();
        let (mean, sd) = mean_sd(&g.heading_errors)?;
        let ysd = g.yaw_sd_deg.iter().sum::<f64>() / g.yaw_sd_deg.len().max(1) as f64;
        Some((mean, sd, ysd))
    }
}

/// What `calibrate_then_measure` found.
struct CalibratedPoint {
    calibrated: PathBuf,
    /// The wind the pattern found (speed, from), from its STATUSTEXT.
    found: Option<(f64, f64)>,
    record: Option<Record>,
    /// Vehicle time when the calibrated airframe appeared, s: the
    /// pattern's end, where the compass correction holds.
    pattern_end_s: f64,
    log: String,
}

fn mean_sd(e: &[f64]) -> Option<(f64, f64)> {
    if e.is_empty() {
        return None;
    }
    let n = e.len() as f64;
    let mean = e.iter().sum::<f64>() / n;
    Some((
        mean,
        (e.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n).sqrt(),
    ))
}

/// ArduCopter SITL, quad X: set the wind, arm in GUIDED, take off to 20 m.
fn ardupilot_session(name: &str, wind: f64, from: f64, params: &[(&str, f32)]) -> Option<Session> {
    ardupilot_frame_session(name, "x", wind, from, params)
}

/// The same with ArduCopter's `--model` frame `frame` ("x" or "+").
fn ardupilot_frame_session(
    name: &str,
    frame: &str,
    wind: f64,
    from: f64,
    params: &[(&str, f32)],
) -> Option<Session> {
    ardupilot_boot_session(name, frame, wind, from, &[], params)
}

/// The same with `boot` parameters in force from the start: those that
/// take effect only at boot (GPSn_TYPE), given as one more `--defaults`
/// file to the start script's own command line.
fn ardupilot_boot_session(
    name: &str,
    frame: &str,
    wind: f64,
    from: f64,
    boot: &[(&str, f32)],
    params: &[(&str, f32)],
) -> Option<Session> {
    let fw = firmware_dir()?;
    let dir = temp_dir(name);
    let script = if boot.is_empty() {
        fw.join("ardupilot/start.sh")
    } else {
        let parm: String = boot.iter().map(|(k, v)| format!("{k} {v}\n")).collect();
        std::fs::write(dir.join("boot.parm"), parm).unwrap();
        let here = "HERE=$(cd \"$(dirname \"$0\")\" && pwd)";
        let frame_line = "[ \"$FRAME\" = x ] && DEFAULTS=\"$DEFAULTS,$HERE/copter-X.parm\"";
        let original = std::fs::read_to_string(fw.join("ardupilot/start.sh")).unwrap();
        assert!(
            original.contains(here) && original.contains(frame_line),
            "ardupilot/start.sh no longer sets HERE and DEFAULTS as this test expects"
        );
        let ap = fw.join("ardupilot").canonicalize().unwrap();
        let text = original.replace(here, &format!("HERE={}", ap.display())).replace(
            frame_line,
            &format!(
                "{frame_line}\nDEFAULTS=\"$DEFAULTS,{}\"",
                dir.join("boot.parm").display()
            ),
        );
        let path = dir.join("start-boot.sh");
        std::fs::write(&path, text).unwrap();
        use std::os::unix::fs::PermissionsExt;
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).unwrap();
        path
    };
    // 10x real time: the same answers as at 5x (README), in half the time.
    // Now and then ArduCopter SITL exits while it boots, after its GCS port
    // is up and before its companion port is (its log stops there, with
    // no message): start it again, at most three times.
    let mut boot = 0;
    let (sim, mut gcs) = loop {
        boot += 1;
        let sim = Firmware::start(&script, &[frame, "10"], &dir, &[]);
        let mut gcs = Gcs::connect("tcpout:127.0.0.1:5760", Duration::from_secs(30));
        if gcs.wait(Duration::from_secs(60), |_, m| {
            matches!(m, MavMessage::HEARTBEAT(_))
        }) {
            break (sim, gcs);
        }
        assert!(
            boot < 3,
            "no HEARTBEAT from ArduCopter in {boot} boots:\n{}",
            sim.log_tail()
        );
        eprintln!(
            "no HEARTBEAT from ArduCopter (boot {boot}), starting it again:\n{}",
            sim.log_tail()
        );
        drop(gcs);
        drop(sim);
        std::thread::sleep(Duration::from_secs(1));
    };
    for (k, v) in [
        ("SIM_WIND_T", 1.0),
        ("SIM_WIND_TURB", 0.0),
        ("SIM_WIND_SPD", wind as f32),
        ("SIM_WIND_DIR", from as f32),
        ("SIM_ESC_TELEM", 1.0),
        ("SIM_VIB_MOT_MAX", 250.0),
        ("SIM_VIB_MOT_MULT", 0.0),
        ("SIM_BATT_CAP_AH", 50.0),
        ("BATT_CAPACITY", 50_000.0),
    ]
    .into_iter()
    .chain(params.iter().copied())
    {
        gcs.set_param(k, v);
    }
    // Its GCS port streams nothing until asked (MAVProxy would ask).
    gcs.command(
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        [33.0, 200_000.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    );
    // GUIDED, then arm as soon as the EKF lets us, then take off to 20 m.
    let armed = gcs.wait(Duration::from_secs(120), |g, m| {
        if matches!(m, MavMessage::HEARTBEAT(_)) && !g.armed {
            g.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, 4.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
            g.command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            );
        }
        g.armed && g.custom_mode == 4
    });
    assert!(armed, "ArduCopter did not arm in GUIDED:\n{}", sim.log_tail());
    // Ask again on every HEARTBEAT until it climbs (a lost or early command
    // would leave it to disarm on the ground).
    let up = gcs.wait(Duration::from_secs(90), |g, m| {
        if matches!(m, MavMessage::HEARTBEAT(_)) && g.alt_rel_m < 1.0 {
            g.command(MavCmd::MAV_CMD_NAV_TAKEOFF, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 20.0]);
        }
        g.alt_rel_m > 18.5
    });
    assert!(up, "no take-off (at {:.1} m):\n{}", gcs.alt_rel_m, sim.log_tail());
    Some(Session {
        dir,
        gcs: Some(gcs),
        pump: None,
        _firmware: sim,
        link: "tcpout:127.0.0.1:5763".into(),
        airframe: "ardupilot-sitl-quad.toml",
        points: 0,
    })
}

/// Not a test: records `tests/data/ardupilot-sitl-16step.bin`, the
/// DataFlash log ArduCopter SITL itself wrote while windhover measured one
/// 16-step point in 6 m/s from 230 (EKF3 estimating wind with the drag
/// coefficients SITL suggests for this frame), cut to that point, and the
/// daemon's own record of it beside it (`.expected.json`):
/// `cargo test --test firmware -- --ignored --nocapture record_dataflash_fixture`
#[test]
#[ignore]
fn record_dataflash_fixture() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let params = [
        ("EK3_DRAG_BCOEF_X", 17.2),
        ("EK3_DRAG_BCOEF_Y", 17.2),
        ("EK3_DRAG_MCOEF", 0.209),
        // At most 25 Hz per message type in the file: SITL's own SIM2 and
        // the ESC telemetry would otherwise fill 13 MB a flight.
        ("LOG_FILE_RATEMAX", 25.0),
    ];
    let Some(mut s) = ardupilot_session("fw-ap-dataflash", 6.0, 230.0, &params) else {
        panic!("no firmware");
    };
    let (r, err) = s.measure(16, "");
    let r = r.unwrap_or_else(|| panic!("{err}"));
    assert_eq!(r.status, windhover::point::Status::Ok);
    // The log is complete once the firmware stops.
    let dir = s.dir.clone();
    drop(s);
    std::thread::sleep(Duration::from_secs(2));
    let logs = dir.join("logs");
    let bin = std::fs::read_dir(&logs)
        .unwrap()
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "BIN"))
        .max()
        .expect("a .BIN");
    let bytes = std::fs::read(&bin).unwrap();
    let end_us = r.vehicle_time_s * 1e6;
    let start_us = end_us - r.duration_s * 1e6;
    let keep = ["ATT", "RATE", "POS", "XKF1", "XKF2", "BARO", "ESC", "RCOU", "GPS"];
    let cut = windhover::dataflash::excerpt(&bytes, &keep, start_us - 5e6, end_us + 2e6);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    std::fs::write(root.join("ardupilot-sitl-16step.bin"), &cut).unwrap();
    let json = serde_json::to_string_pretty(&r).unwrap();
    std::fs::write(root.join("ardupilot-sitl-16step.expected.json"), json + "\n").unwrap();
    eprintln!(
        "{} of {} bytes kept from {}",
        cut.len(),
        bytes.len(),
        bin.display()
    );
}

/// Not a test: records `tests/data/px4-sih-16step.ulg`, the ULog PX4
/// SIH itself wrote while windhover measured one 16-step point in 6 m/s
/// from 240 (EKF2 estimating wind from its drag model, EKF2_DRAG_CTRL 1
/// with SIH's own linear drag), cut to that point and thinned to 10 Hz per
/// topic with `ulog::excerpt`, and the daemon's record beside it:
/// `cargo test --test firmware -- --ignored --nocapture record_ulog_fixture`
#[test]
#[ignore]
fn record_ulog_fixture() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    if !px4_here("record_ulog_fixture") {
        return;
    }
    let (speed, from) = (6.0_f64, 240.0_f64);
    let (n, e) = (speed * from.to_radians().cos(), speed * from.to_radians().sin());
    let params = [
        ("MPC_YAWRAUTO_ACC", 90.0),
        ("EKF2_DRAG_CTRL", 1.0),
        ("EKF2_BCOEF_X", 100.0),
        ("EKF2_BCOEF_Y", 100.0),
        ("EKF2_MCOEF", 0.3),
    ];
    let Some(mut s) = px4_session("fw-px4-ulog", n, e, &params) else {
        panic!("no firmware");
    };
    let (r, err) = s.measure(16, "settle_s = 0.5\ndwell_s = 1.0");
    let r = r.unwrap_or_else(|| panic!("{err}"));
    assert_eq!(r.status, windhover::point::Status::Ok);
    // Let the logger write the last seconds out.
    s.gcs().wait(Duration::from_secs(4), |_, _| false);
    let dir = s.dir.clone();
    drop(s);
    let ulg = std::fs::read_dir(dir.join("log"))
        .unwrap()
        .filter_map(Result::ok)
        .flat_map(|d| {
            std::fs::read_dir(d.path())
                .into_iter()
                .flatten()
                .filter_map(Result::ok)
        })
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "ulg"))
        .max()
        .expect("a .ulg");
    let bytes = std::fs::read(&ulg).unwrap();
    let end_us = r.vehicle_time_s * 1e6;
    let start_us = end_us - r.duration_s * 1e6;
    let keep = [
        "vehicle_attitude",
        "vehicle_attitude_groundtruth",
        "vehicle_global_position",
        "vehicle_local_position",
        "vehicle_air_data",
        "esc_status",
        "actuator_outputs",
        "wind",
        "vehicle_gps_position",
    ];
    let cut = windhover::ulog::excerpt(&bytes, &keep, start_us - 5e6, end_us + 2e6, 100_000.0);
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    std::fs::write(root.join("px4-sih-16step.ulg"), &cut).unwrap();
    let json = serde_json::to_string_pretty(&r).unwrap();
    std::fs::write(root.join("px4-sih-16step.expected.json"), json + "\n").unwrap();
    eprintln!(
        "{} of {} bytes kept from {}",
        cut.len(),
        bytes.len(),
        ulg.display()
    );
}

/// Set ArduCopter's simulated wind (and let the vehicle lean into it).
fn ardupilot_wind(s: &mut Session, wind: f64, from: f64, turbulence: f64) {
    let g = s.gcs();
    g.set_param("SIM_WIND_SPD", wind as f32);
    g.set_param("SIM_WIND_DIR", from as f32);
    g.set_param("SIM_WIND_TURB", turbulence as f32);
    g.wait(Duration::from_secs(2), |_, _| false);
}

fn ok_within(
    what: &str,
    r: &Option<Record>,
    err: &str,
    speed: f64,
    from: f64,
    tol: (f64, f64),
) -> (f64, f64) {
    let r = r.as_ref().unwrap_or_else(|| panic!("{what}: no record:\n{err}"));
    let (ds, df) = report(what, r, speed, from);
    assert_eq!(r.status, windhover::point::Status::Ok, "{what}:\n{err}");
    assert!(ds.abs() <= tol.0, "{what}: speed off by {ds:+.2} m/s");
    assert!(df.abs() <= tol.1, "{what}: direction off by {df:+.1} deg");
    (ds, df)
}

/// In 10-12 m/s ArduCopter holds a steady heading offset of 2-4 deg from
/// the CONDITION_YAW target: a point that waited for 2 deg would abort at
/// its first step.
#[test]
fn ardupilot_sitl_strong_wind_sixteen_steps() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let extra = std::env::var("FW_EXTRA").unwrap_or_default().replace("\\n", "\n");
    // 30 deg of lean (ArduCopter's default ANGLE_MAX) holds about 10 m/s on
    // this 3 kg frame; an operator measuring stronger wind allows more.
    let Some(mut s) = ardupilot_session("fw-ap-strong", 10.0, 240.0, &[("ANGLE_MAX", 4500.0)]) else {
        return;
    };
    let tilt = "[safety]\nmax_tilt_deg = 40.0";
    let (r, err) = s.measure(16, &format!("{extra}\n{tilt}"));
    ok_within(
        "ArduCopter SITL 10 m/s from 240, 16 steps",
        &r,
        &err,
        10.0,
        240.0,
        (0.3, 5.0),
    );
    // Gusty strong wind: the point must not abort on drift.
    ardupilot_wind(&mut s, 11.5, 100.0, 0.8);
    let (r, err) = s.measure(16, &format!("{extra}\n{tilt}"));
    ok_within(
        "ArduCopter SITL 11.5 m/s from 100, turbulence 0.8, 16 steps",
        &r,
        &err,
        11.5,
        100.0,
        (0.5, 5.0),
    );
}

/// Not a test: flies turns at several winds and writes the step CSVs and a
/// reference CSV for `windhover calibrate` (how
/// config/airframes/ardupilot-sitl-quad.toml can be refitted):
/// `cargo test --test firmware -- --ignored --nocapture fly_ardupilot_calibration_turns`
#[test]
#[ignore]
fn fly_ardupilot_calibration_turns() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let extra = std::env::var("FW_EXTRA").unwrap_or_default().replace("\\n", "\n");
    let Some(mut s) = ardupilot_session("fw-ap-cal", 3.0, 0.0, &[]) else {
        return;
    };
    let mut reference = String::from("file,speed_mps,from_deg\n");
    for (i, (w, f)) in [
        (3.0, 0.0),
        (6.0, 135.0),
        (9.0, 270.0),
        (12.0, 45.0),
        (5.0, 315.0),
        (8.0, 200.0),
    ]
    .into_iter()
    .enumerate()
    {
        ardupilot_wind(&mut s, w, f, 0.0);
        let (r, err) = s.measure(16, &extra);
        let r = r.unwrap_or_else(|| panic!("no record:\n{err}"));
        report(&format!("calibration turn {i}"), &r, w, f);
        match &r.samples_file {
            Some(csv) if r.status.is_ok() => {
                let p = s.dir.join(format!("p{i}")).join(csv);
                reference.push_str(&format!("{},{w},{f}\n", p.display()));
            }
            _ => {}
        }
    }
    let out = s.dir.join("reference.csv");
    std::fs::write(&out, reference).unwrap();
    eprintln!(
        "reference: {} (windhover calibrate --airframe A --reference it, the files in it)",
        out.display()
    );
}

/// Not a test: records `tests/data/ardupilot-turns.jsonl.gz`, the recorded
/// turns `windhover calibrate`'s model selection is judged on (the accuracy
/// bench's "recorded ArduPilot SITL" tables and `tests/calibrate_recorded.rs`).
/// ArduCopter's own physics, not ours: both of its quad frames (`+` and
/// `x`), steady and turbulent wind (SIM_WIND_TURB) from 1 to 12 m/s, 16 and
/// 5 steps. One JSON line per turn: the frame, the wind the firmware was
/// told to blow, and the turn's step samples as the daemon wrote them (the
/// `estimate` CSV):
/// `cargo test --test firmware -- --ignored --nocapture record_ardupilot_turns`
/// (`FW_FRAMES="x"` for one frame), then `gzip -9` the file it names.
#[test]
#[ignore]
fn record_ardupilot_turns() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let frames = std::env::var("FW_FRAMES").unwrap_or_else(|_| "+ x".into());
    let winds = [1.0, 2.5, 4.0, 5.5, 7.0, 8.5, 10.0, 12.0];
    let mut lines = String::new();
    for (fi, frame) in frames.split_whitespace().enumerate() {
        // 12 m/s needs more lean than ArduCopter's default 30 deg.
        let Some(mut s) = ardupilot_frame_session(
            &format!("fw-ap-turns-{fi}"),
            frame,
            winds[0],
            0.0,
            &[("ANGLE_MAX", 4500.0)],
        ) else {
            return;
        };
        let mut k = 0usize;
        for turbulence in [0.0, 1.0] {
            for steps in [16usize, 5] {
                for &w in &winds {
                    // A direction of its own for every turn (golden-angle steps).
                    let from = (k as f64 * 137.508 + 20.0 * fi as f64).rem_euclid(360.0).round();
                    k += 1;
                    ardupilot_wind(&mut s, w, from, turbulence);
                    let extra = "[safety]\nmax_tilt_deg = 40.0";
                    let (r, err) = s.measure(steps, extra);
                    let Some(r) = r else {
                        eprintln!("{frame} {w} m/s {steps} steps: no record:\n{err}");
                        continue;
                    };
                    report(
                        &format!("{frame} frame, {steps} steps, turbulence {turbulence}"),
                        &r,
                        w,
                        from,
                    );
                    let Some(csv) = r.samples_file.as_ref().filter(|_| r.status.is_ok()) else {
                        continue;
                    };
                    let p = s.dir.join(format!("p{}", s.points - 1)).join(csv);
                    let text = std::fs::read_to_string(&p).unwrap();
                    let line = serde_json::json!({
                        "name": format!("{}-{steps}s-{w}mps-{from}-t{turbulence}", if frame == "+" { "plus" } else { "x" }),
                        "frame": frame,
                        "steps": steps,
                        "speed_mps": w,
                        "from_deg": from,
                        "turbulence_mps": turbulence,
                        "samples_csv": text,
                    });
                    lines.push_str(&format!("{line}\n"));
                }
            }
        }
    }
    let out = std::env::temp_dir().join("ardupilot-turns.jsonl");
    std::fs::write(&out, lines).unwrap();
    eprintln!("recorded: {}", out.display());
}

/// Not a test: writes `examples/`, what a user gets from a profile: the
/// results file of a three-height profile (MAV_CMD_USER_1 param1 = 1 from
/// the ground station) flown by `windhover run` on ArduCopter SITL in 7 m/s
/// from 250 (SIM_WIND_TURB 0.5), the profile picture `windhover report`
/// draws of it and the WMO UAS export:
/// `cargo test --test firmware -- --ignored --nocapture record_profile_example`
#[test]
#[ignore]
fn record_profile_example() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let Some(mut s) = ardupilot_session("fw-ap-profile", 7.0, 250.0, &[("SIM_WIND_TURB", 0.5)]) else {
        panic!("no firmware");
    };
    let d = s.dir.join("profile");
    std::fs::create_dir_all(&d).unwrap();
    let extra = "[trigger]\nprofile_alts_m = [20.0, 40.0, 60.0]\n[export]\noperator_id = \"001\"\nairframe_id = \"WH1\"";
    let cfg = windhover_config(&d, &s.link, s.airframe, 16, extra);
    let child = Command::new(env!("CARGO_BIN_EXE_windhover"))
        .args(["run", "--config"])
        .arg(&cfg)
        .env("RUST_LOG", "info")
        .stderr(std::fs::File::create(d.join("daemon.log")).unwrap())
        .spawn()
        .unwrap();
    let results = d.join("results.jsonl");
    let g = s.gcs();
    g.wait(Duration::from_secs(3), |_, _| false);
    g.send(&user_1(1.0));
    let done = g.wait(Duration::from_secs(400), |_, _| {
        wait_for_records(&results, 3, Duration::ZERO).len() >= 3
    });
    let status = terminate(child);
    assert!(status.success(), "exit after SIGTERM: {status:?}");
    assert!(
        done,
        "{}",
        std::fs::read_to_string(d.join("daemon.log")).unwrap_or_default()
    );
    let records = wait_for_records(&results, 3, Duration::ZERO);
    for r in &records {
        report(&format!("profile at {:.0} m", r.alt_m_rel), r, 7.0, 250.0);
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples");
    std::fs::create_dir_all(&root).unwrap();
    let text = std::fs::read_to_string(&results).unwrap();
    std::fs::write(root.join("ardupilot-sitl-profile.jsonl"), text).unwrap();
    // The points' step samples, where the results file names them.
    let points = root.join("results-points");
    let _ = std::fs::remove_dir_all(&points);
    std::fs::create_dir_all(&points).unwrap();
    for e in std::fs::read_dir(d.join("results-points")).unwrap().flatten() {
        std::fs::copy(e.path(), points.join(e.file_name())).unwrap();
    }
    let bin = env!("CARGO_BIN_EXE_windhover");
    let ok = Command::new(bin)
        .args(["report", "-o"])
        .arg(root.join("ardupilot-sitl-profile.svg"))
        .arg(root.join("ardupilot-sitl-profile.jsonl"))
        .status()
        .unwrap();
    assert!(ok.success());
    let nc = root.join("uasdc");
    let _ = std::fs::remove_dir_all(&nc);
    let ok = Command::new(bin)
        .args(["export", "--operator-id", "001", "--airframe-id", "WH1", "-o"])
        .arg(&nc)
        .arg(root.join("ardupilot-sitl-profile.jsonl"))
        .status()
        .unwrap();
    assert!(ok.success());
    eprintln!("written: {}", root.display());
}

/// Inside a private network namespace (PX4 may broadcast): re-run this test
/// binary there, for the one test named, and hand back its output. None
/// when we already are inside (the caller then does the work).
fn in_private_netns(test: &str) -> Option<(bool, String)> {
    if std::env::var_os("WINDHOVER_IN_NETNS").is_some() {
        return None;
    }
    let exe = std::env::current_exe().unwrap();
    let out = Command::new("unshare")
        .args(["-n", "--"])
        .arg(&exe)
        .args([
            "--exact",
            test,
            "--nocapture",
            "--include-ignored",
            "--test-threads=1",
        ])
        .env("WINDHOVER_IN_NETNS", "1")
        .output();
    match out {
        Ok(o) => {
            let text = format!(
                "{}{}",
                String::from_utf8_lossy(&o.stdout),
                String::from_utf8_lossy(&o.stderr)
            );
            Some((o.status.success(), text))
        }
        Err(e) => Some((false, format!("unshare: {e}"))),
    }
}

/// Whether this process should fly PX4 for `test` itself: false when the
/// firmware is missing (skipped), or when the test was re-run inside a
/// private network namespace (its outcome asserted here).
fn px4_here(test: &str) -> bool {
    if firmware_dir().is_none() {
        return false;
    }
    let Some((ok, out)) = in_private_netns(test) else {
        return true;
    };
    eprintln!("{out}");
    if !ok && out.contains("unshare:") {
        // The firmware is there but this machine cannot isolate PX4's
        // network: never run it unconfined.
        eprintln!("skipped: cannot make a private network namespace here (unshare -n needs root)");
        return false;
    }
    assert!(ok, "the PX4 run inside its namespace failed");
    false
}

/// PX4 SITL with SIH, quadrotor X: wind from the environment at boot, take
/// off to 20 m (PX4 then holds: AUTO.LOITER, the mode windhover flies in).
fn px4_session(name: &str, wind_from_n: f64, wind_from_e: f64, params: &[(&str, f32)]) -> Option<Session> {
    let fw = firmware_dir()?;
    let dir = temp_dir(name);
    let _ = Command::new("ip").args(["link", "set", "lo", "up"]).status();
    let mut env: Vec<(String, String)> = vec![
        ("PX4_PARAM_SIH_WIND_N".into(), wind_from_n.to_string()),
        ("PX4_PARAM_SIH_WIND_E".into(), wind_from_e.to_string()),
        ("PX4_PARAM_SIH_KDV".into(), "0.3".into()),
        ("PX4_PARAM_MIS_TAKEOFF_ALT".into(), "20".into()),
        // No RC in a simulator: do not fail safe for the want of one.
        ("PX4_PARAM_COM_RC_IN_MODE".into(), "4".into()),
        ("PX4_PARAM_NAV_DLL_ACT".into(), "0".into()),
        // Lockstep at 4x real time holds on a 2-core machine and halves
        // the PX4 flights' wall time (16 steps: 6.00 m/s at 4x as at 2x).
        ("PX4_SIM_SPEED_FACTOR".into(), "4".into()),
    ];
    for (k, v) in params {
        env.push((format!("PX4_PARAM_{k}"), v.to_string()));
    }
    let sim = Firmware::start_px4(&fw.join("px4"), &dir, &env);
    // PX4's GCS link sends to 14550 and listens on 18570.
    let mut gcs = Gcs::connect("udpin:127.0.0.1:14550", Duration::from_secs(30));
    assert!(
        gcs.wait(Duration::from_secs(60), |_, m| matches!(
            m,
            MavMessage::HEARTBEAT(_)
        )),
        "no HEARTBEAT from PX4:\n{}",
        sim.log_tail()
    );
    // Position; and, to judge the heading, PX4's own attitude, SIH's truth
    // (HIL_STATE_QUATERNION) and the EKF's covariance (ODOMETRY).
    for (id, us) in [
        (33.0, 200_000.0),
        (30.0, 50_000.0),
        (115.0, 50_000.0),
        (331.0, 200_000.0),
    ] {
        gcs.command(
            MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            [id, us, 0.0, 0.0, 0.0, 0.0, 0.0],
        );
    }
    // Take off (AUTO.TAKEOFF to MIS_TAKEOFF_ALT) and arm, again on every
    // HEARTBEAT until it climbs: the EKF takes a while to allow arming.
    let up = gcs.wait(Duration::from_secs(180), |g, m| {
        if matches!(m, MavMessage::HEARTBEAT(_)) && g.alt_rel_m < 1.0 {
            let nan = f32::NAN;
            g.command(MavCmd::MAV_CMD_NAV_TAKEOFF, [nan, 0.0, 0.0, nan, nan, nan, nan]);
            g.command(
                MavCmd::MAV_CMD_COMPONENT_ARM_DISARM,
                [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
            );
        }
        // Hold = main mode 4 (AUTO), sub mode 3 (LOITER).
        g.alt_rel_m > 18.5 && windhover::telemetry::px4_main_sub(g.custom_mode) == (4, 3)
    });
    assert!(
        up,
        "PX4 did not take off and hold (at {:.1} m):\n{}",
        gcs.alt_rel_m,
        sim.log_tail()
    );
    Some(Session {
        dir,
        gcs: Some(gcs),
        pump: None,
        _firmware: sim,
        link: "udpin:127.0.0.1:14540".into(),
        airframe: "px4-sih-quadx.toml",
        points: 0,
    })
}

#[test]
fn px4_sih_sixteen_steps() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    if !px4_here("px4_sih_sixteen_steps") {
        return;
    }
    // PX4 in Hold smooths each yaw (MPC_YAWRAUTO_ACC, set to 90 below) and
    // then rings for a while. A ringing heading restarts the stopped-heading
    // rule's settle, so a 0.5 s settle cost 13 s a point (57.4-58.7 s with
    // a 1 s dwell); each dwell's acceleration comes out of its tilt anyway,
    // so a 0.1 s settle and a 1.4 s dwell: 44.6-44.7 s, more samples a step.
    let extra = std::env::var("FW_EXTRA")
        .map(|e| e.replace("\\n", "\n"))
        .unwrap_or_else(|_| "settle_s = 0.1\ndwell_s = 1.4".into());
    // 6 m/s from 240 deg: from-components north -3.0, east -5.2.
    let (speed, from) = (6.0_f64, 240.0_f64);
    let (n, e) = (speed * from.to_radians().cos(), speed * from.to_radians().sin());
    let Some(mut s) = px4_session("fw-px4", n, e, &[("MPC_YAWRAUTO_ACC", 90.0)]) else {
        return;
    };
    let (r, err) = s.measure(16, &extra);
    eprintln!("{err}");
    let truth = s.heading_error();
    if let Some((mean, sd, ysd)) = truth {
        eprintln!("PX4 heading error (SIH truth - ATTITUDE): mean {mean:+.1} deg, sd {sd:.1}; EKF yaw sd {ysd:.2} deg");
    }
    // Speed: the target is 0.15 m/s; SIH's drag is linear and small
    // (0.3 N per m/s on 1 kg), so 0.5 deg of PX4's tilt error is 0.3 m/s
    // here (measured 0.02 to 0.28 off in four runs with the settings above,
    // worst when PX4's heading was worst, 10 deg; 0.13 to 0.28 low with
    // settle 1 s and dwell 1.5 s; the bound leaves CI room for that). Direction: the EKF's heading error goes
    // straight in, checked below.
    let (_, df) = ok_within(
        "PX4 SIH 6 m/s from 240, 16 steps",
        &r,
        &err,
        speed,
        from,
        (0.45, 180.0),
    );
    let r = r.unwrap();
    assert_eq!(
        r.heading_sd_source.map(|s| s.to_string()).as_deref(),
        Some("ekf"),
        "PX4 reports its yaw variance"
    );
    // PX4 answers SCALED_IMU at the rate asked: the turbulence's series
    // is the accelerometers' (SIH's are noisy: several (m/s)^2 of white
    // noise in the wind, which the statistics measure and take out).
    let t = r.turbulence.as_ref().expect("the point's turbulence");
    assert_eq!(
        t.drag_from,
        Some(windhover::turbulence::DragFrom::Accelerometers),
        "{:?}",
        r.link
    );
    eprintln!(
        "turbulence from PX4's accelerometers: horizontal TKE {:.2} +- {:.2} (m/s)^2, noise {:.1} taken out",
        t.tke_horizontal.value, t.tke_horizontal.se, t.noise_var
    );
    // SIH simulates no GNSS heading: its absence is seen and said.
    assert_eq!(r.heading_source.as_str(), "autopilot");
    assert!(r.gnss_heading_offsets_deg.is_empty() && r.compass_error_deg.is_none());
    assert!(err.contains("no GNSS heading"), "the absence is not said:\n{err}");
    let (se, h) = (r.from_se_deg.unwrap(), r.heading_sd_deg.unwrap());
    eprintln!(
        "reported: heading sd {h:.2} deg (EKF), from_se_deg {se:.2}, heading test ratio {:?}; direction error {df:+.1} deg, {:.1} s of flight",
        r.heading_test_ratio, r.duration_s
    );
    assert!(h > 0.5, "the EKF's yaw sd is folded in: {h}");
    let tilt_truth = |s: &mut Session, r: &Record, what: &str| {
        let (t0, t1) = (r.vehicle_time_s - r.duration_s, r.vehicle_time_s);
        // SIH's drag is 0.3 N per m/s of air on 1 kg: at rest in the air
        // mass, speed = m g tan(tilt) / KDV.
        if let Some((t, e, g)) = s.mean_tilts_between(t0, t1) {
            let v = |tan: f64| 1.0 * 9.806 * tan / 0.3;
            // SIH's air velocity is the ground velocity plus SIH_WIND_N/E
            // (where the wind comes from): 6 m/s from 240.
            let from = 240f64.to_radians();
            let air = (g[0] + 6.0 * from.cos()).hypot(g[1] + 6.0 * from.sin());
            eprintln!(
                "{what}: SIH's true mean tilt says {:.2} m/s, PX4's attitude {:.2} m/s (the point: {:.2}); true mean ground velocity then {:+.2} N {:+.2} E m/s, true air speed then {air:.2} m/s",
                v(t),
                v(e),
                r.speed_mps.unwrap_or(f64::NAN),
                g[0],
                g[1],
            );
        }
    };
    tilt_truth(&mut s, &r, "first point");
    // Under a minute (57-58 s measured; 75-86 s before the PX4 settings).
    assert!(
        r.duration_s < 62.0,
        "a 16-step PX4 point took {:.1} s",
        r.duration_s
    );
    // PX4's EKF claims less than its actual heading error here (it says
    // about 2.9 deg; SIH's truth shows 4 to 13 deg, varying from run to
    // run), so no bound from the report holds. What must hold: the
    // direction error is the autopilot's heading error, with little of
    // ours on top (the heading error also varies with heading, and the
    // truth here is averaged over the whole point, yaws included: 0.2 to
    // 2.8 deg apart in the runs measured).
    let (mean, _, _) = truth.expect("SIH's true attitude (HIL_STATE_QUATERNION)");
    assert!(
        (df + mean).abs() <= 4.5,
        "direction {df:+.1} deg vs the autopilot's heading error {mean:+.1} deg"
    );

    // The cure: self-calibrate, and measure in the same run. The pattern's
    // ground velocities come from GNSS in the true frame, so the fit finds
    // PX4's heading error as it stood at the pattern's end (the legs are
    // referred to it through the gyros); the next point follows PX4's
    // heading through the gyros from there, and reports the correction's
    // error and the gyros' in its own.
    let control = "[control]\ntake_control = true\nallow_unsigned_take_control = true\n";
    let cp = s.calibrate_then_measure(16, &format!("{extra}\n{control}"));
    let (fs, ff) = cp
        .found
        .unwrap_or_else(|| panic!("self-calibration failed:\n{}", cp.log));
    let af = windhover::airframe::Airframe::load(&cp.calibrated).unwrap();
    let (bias, bias_se) = (af.heading_correction_deg, af.heading_correction_sd_deg);
    let at_end = s
        .heading_error_between(cp.pattern_end_s - 3.0, cp.pattern_end_s)
        .expect("SIH's truth at the pattern's end");
    eprintln!(
        "PX4 SIH self-calibration: wind {fs:.1} m/s from {ff:.0}; heading correction {bias:+.2} +- {bias_se:.2} deg, \
         PX4's heading error at the pattern's end {:+.1}",
        at_end.0
    );
    // The correction is true minus reported, as SIH truth minus ATTITUDE
    // is; it holds at the pattern's end, to within what referring the legs
    // there through the gyros leaves. SIH's bias-corrected rates integrate
    // 2-8 deg off its true turn over a pattern (`tools/px4_heading_truth.py`
    // on the ULogs' ground truth, 15 runs): over 12 runs the corrections
    // missed PX4's error at the end by 2.6 deg RMS (-3.1 to +2.9 in three
    // with the default legs, -3.2 to +6.1 in five with 3 and 6 m/s legs),
    // against the fit's own standard errors of 0.6-1.3: without the gyros'
    // part one run in three with the default legs failed this bound. The
    // reported standard error carries it (`yaw_track::REFERRAL_SD_DEG`,
    // 1.7 deg, in quadrature).
    assert!(
        bias_se >= windhover::yaw_track::REFERRAL_SD_DEG,
        "the gyros' part is in the correction's standard error: {bias_se}"
    );
    assert!(
        (bias - at_end.0).abs() <= 2.5 * bias_se + 1.0,
        "correction {bias:+.2} +- {bias_se:.2} against PX4's heading error {:+.1} at the pattern's end",
        at_end.0
    );
    assert!(angle_diff(ff, from).abs() < 6.0, "self-cal wind from {ff}");
    let r2 = cp.record;
    let t_point = r2
        .as_ref()
        .map(|r| (r.vehicle_time_s - r.duration_s, r.vehicle_time_s));
    let truth2 = t_point.and_then(|(t0, t1)| s.heading_error_between(t0, t1));
    // The pattern's drag fit moves the speed too (+0.05 to +0.49 m/s in
    // runs so far: its k is 5-10 % off SIH's 0.3); bounded loosely, printed.
    let (ds2, df2) = ok_within(
        "PX4 SIH 6 m/s from 240, 16 steps, self-calibrated in the same run",
        &r2,
        &cp.log,
        speed,
        from,
        (1.0, 180.0),
    );
    let r2 = r2.unwrap();
    tilt_truth(&mut s, &r2, "self-calibrated point");
    let se2 = r2.from_se_deg.unwrap();
    eprintln!(
        "self-calibrated: heading correction {:?} deg, PX4's heading moved {:?} deg against its gyros since, \
         heading sd {:.2} ({:?}), from_se_deg {se2:.2}; speed {ds2:+.2} m/s, direction error {df2:+.1} deg ({:.1} sigma), \
         PX4's heading error {:?}, {:.1} s",
        r2.heading_correction_deg,
        r2.heading_drift_deg,
        r2.heading_sd_deg.unwrap_or(f64::NAN),
        r2.heading_sd_source,
        df2.abs() / se2,
        truth2.map(|t| t.0),
        r2.duration_s
    );
    assert_eq!(
        r2.heading_sd_source.map(|s| s.to_string()).as_deref(),
        Some("ekf+correction+gyro")
    );
    assert_eq!(r2.heading_correction_deg, Some(bias));
    assert!(r2.duration_s < 62.0, "{:.1} s", r2.duration_s);
    // The bound: the direction error within the heading error the point
    // reports. Three of its standard errors: at two, one honest run in
    // twenty fails (one of the runs measured 2.2, the others 0.0-1.3).
    assert!(
        df2.abs() <= 3.0 * se2,
        "direction error {df2:+.1} deg against a reported {se2:.2} (1 sigma)"
    );
    // And the premise: over a minute (a pattern's end to a point), what the
    // tracker says the heading did against the gyros is what PX4's heading
    // error did. Pairs of steady-heading samples 60 s apart, one epoch.
    let g = s.gcs();
    let last_epoch = g.track.current().map(|d| d.epoch);
    let steady: Vec<(f64, f64, f64)> = g
        .series
        .iter()
        .filter_map(|(t, e, d)| {
            d.filter(|d| Some(d.epoch) == last_epoch)
                .map(|d| (*t, *e, e + d.deg))
        })
        .collect();
    let csv: String = steady
        .iter()
        .map(|(t, e, f)| format!("{t:.2},{e:.3},{f:.3}\n"))
        .collect();
    let _ = std::fs::write(
        s.dir.join("heading-error.csv"),
        format!("t_s,error_deg,error_plus_drift_deg\n{csv}"),
    );
    let (mut raw, mut left) = (Vec::new(), Vec::new());
    for (i, a) in steady.iter().enumerate() {
        if let Some(b) = steady[i..].iter().find(|b| b.0 >= a.0 + 60.0) {
            if b.0 < a.0 + 62.0 {
                raw.push(b.1 - a.1);
                left.push(b.2 - a.2);
            }
        }
    }
    let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len().max(1) as f64).sqrt();
    let (raw_rms, left_rms) = (rms(&raw), rms(&left));
    eprintln!(
        "PX4's heading error, change over 60 s (heading steady, {} pairs): rms {raw_rms:.2} deg; \
         less its drift against the gyros: rms {left_rms:.2}",
        raw.len()
    );
    // The spinning pattern's 168 s have no steady heading: the pairs come
    // from the points and the hovers around them (382 and 495 in two runs;
    // over 500 with the legs held).
    assert!(
        raw.len() > 200,
        "tracked over most of the steady part of the session: {} pairs",
        raw.len()
    );
    // Where PX4's heading wandered far beyond the tracker's own floor, the
    // tracker takes most of it out (0.39 and 0.51 of it left in two runs,
    // 4.04 of 15.98 in a third). The floor is what is left where it hardly
    // wandered: 2.61 of 3.00, 3.55 of 4.18, 4.43 of 4.83 and 3.92 of 3.10
    // in four runs, so the gain is asked for only above twice that. The floor is the gyros': SIH's
    // bias-corrected rates integrate 1.3 to 4.0 deg RMS off its true turn
    // over 60 s (`tools/px4_heading_truth.py`, 17 runs), and truth and
    // ATTITUDE are not sampled together. Below, the tracking must not add
    // to the error beyond that floor (5 deg: over the largest left, 4.43).
    const TRACKER_FLOOR_DEG: f64 = 5.0;
    if raw_rms >= 8.0 {
        assert!(left_rms < 0.6 * raw_rms, "{left_rms} vs {raw_rms}");
    } else {
        assert!(
            left_rms <= raw_rms.max(TRACKER_FLOOR_DEG),
            "{left_rms} vs {raw_rms}"
        );
    }
}

/// The newest file with extension `ext` under `dir` (one level of
/// subfolders too: PX4 logs into log/<date>/).
fn newest_log(dir: &Path, ext: &str) -> Option<PathBuf> {
    let mut found = Vec::new();
    for e in std::fs::read_dir(dir).ok()?.filter_map(Result::ok) {
        let p = e.path();
        if p.is_dir() {
            found.extend(
                std::fs::read_dir(&p)
                    .into_iter()
                    .flatten()
                    .filter_map(Result::ok)
                    .map(|e| e.path()),
            );
        } else {
            found.push(p);
        }
    }
    found
        .into_iter()
        .filter(|p| p.extension().is_some_and(|x| x.eq_ignore_ascii_case(ext)))
        .max_by_key(|p| std::fs::metadata(p).and_then(|m| m.modified()).ok())
}

/// The same pattern, fitted offline from the log the
/// firmware itself wrote (ArduPilot DataFlash, PX4 ULog), finds the wind
/// the daemon found in flight.
fn refit_from_firmware_log(log: &Path, airframe: &str, in_flight: (f64, f64)) {
    let bytes = std::fs::read(log).unwrap();
    let segments =
        windhover::replay::pattern_segments(&bytes).unwrap_or_else(|e| panic!("{}: {e}", log.display()));
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("config/airframes").join(airframe)).unwrap();
    let af = windhover::airframe::Airframe::from_str_uncalibrated(Path::new(airframe), &text).unwrap();
    let cal = windhover::selfcal::self_calibrate(&af, &segments, &windhover::selfcal::SelfCalSpec::default())
        .unwrap_or_else(|e| panic!("{}: {} legs: {e}", log.display(), segments.len()));
    eprintln!(
        "{}: {} steady legs; wind {:.2} m/s from {:.1} (in flight {:.2} from {:.1})",
        log.display(),
        segments.len(),
        cal.wind_speed_mps,
        cal.wind_from_deg,
        in_flight.0,
        in_flight.1
    );
    assert!(segments.len() >= 8, "{} legs", segments.len());
    assert!((cal.wind_speed_mps - in_flight.0).abs() < 0.5);
    assert!(angle_diff(cal.wind_from_deg, in_flight.1).abs() < 10.0);
}

/// The daemon flies its self-calibration pattern on real ArduCopter
/// (GUIDED velocity targets) and finds the wind the firmware blows.
#[test]
fn ardupilot_sitl_self_calibration_pattern_then_mission() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    // FW_AP_FROM: the wind's direction (default 200 deg), to see how the
    // pattern's fit varies with it.
    let from0: f64 = std::env::var("FW_AP_FROM")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(200.0);
    let Some(mut s) = ardupilot_session("fw-ap-selfcal", 5.0, from0, &[]) else {
        return;
    };
    let (found, err) = s.self_calibrate("");
    let (speed, from) = found.unwrap_or_else(|| panic!("self-calibrate failed:\n{err}"));
    eprintln!(
        "ArduCopter SITL self-calibration: wind {speed:.2} m/s from {from:.1} (truth 5.00 from {from0})"
    );
    assert!((speed - 5.0).abs() < 0.6, "{speed}\n{err}");
    assert!(angle_diff(from, from0).abs() < 8.0, "{from}\n{err}");
    let bin = newest_log(&s.dir.join("logs"), "bin").expect("ArduCopter's DataFlash log");
    refit_from_firmware_log(&bin, s.airframe, (speed, from));
    // Left holding in GUIDED, the mode it was found in.
    let g = s.gcs();
    g.wait(Duration::from_secs(3), |_, _| false);
    assert_eq!(g.custom_mode, 4, "still GUIDED");
    // The same vehicle measures with a continuous turn:
    // CONDITION_YAW aimed 120 deg ahead at the rate asked.
    let (r, err) = s.measure(16, "mode = \"continuous\"");
    ok_within(
        &format!("ArduCopter SITL 5 m/s from {from0}, continuous"),
        &r,
        &err,
        5.0,
        from0,
        (0.3, 5.0),
    );
    let r = r.unwrap();
    assert_eq!(r.turn_mode, windhover::manoeuvre::TurnMode::Continuous);
    assert!(r.duration_s <= 25.0, "{:.1} s", r.duration_s);
    fly_mission(&mut s, false, (5.0, from0));
}

/// On the real firmware: `windhover run` with `[trigger] mission`
/// measures at three waypoints of a mission flown in AUTO (ArduCopter) or
/// AUTO.MISSION (PX4), gives the mission back after each (both resume with
/// the next item), and the mission's last item (RTL; PX4: LAND) lands the
/// vehicle. `px4`: the session is PX4's.
fn fly_mission(s: &mut Session, px4: bool, truth: (f64, f64)) {
    use MavCmd::*;
    let g = s.gcs();
    g.wait(Duration::from_secs(1), |_, _| false);
    let here = g.lat_lon_e7;
    // ArduPilot's item 0 is home; PX4 numbers its first item 0.
    let mut items = Vec::new();
    if !px4 {
        items.push(mission_item(0, MAV_CMD_NAV_WAYPOINT, here, 0.0, 0.0));
    }
    let first = items.len() as u16;
    for alt in [24.0, 28.0, 32.0] {
        items.push(mission_item(
            items.len() as u16,
            MAV_CMD_NAV_WAYPOINT,
            here,
            alt,
            2.0,
        ));
    }
    let end = if px4 {
        MAV_CMD_NAV_LAND
    } else {
        MAV_CMD_NAV_RETURN_TO_LAUNCH
    };
    items.push(mission_item(items.len() as u16, end, here, 0.0, 0.0));
    let ack = g.upload_mission(&items);
    assert_eq!(ack, Some(apm::MavMissionResult::MAV_MISSION_ACCEPTED));
    let d = s.dir.join("mission");
    std::fs::create_dir_all(&d).unwrap();
    let extra = "[control]\ntake_control = true\nallow_unsigned_take_control = true\n\
                 [trigger]\nmission = true\n";
    let cfg = windhover_config(&d, &s.link, s.airframe, 4, extra);
    let child = spawn_daemon(&cfg);
    // The daemon is up and has found the autopilot before the mission starts.
    std::thread::sleep(Duration::from_secs(3));
    let g = s.gcs();
    let (mission_mode, main, sub) = if px4 {
        (windhover::telemetry::px4_custom_mode(4, 4), 4.0, 4.0)
    } else {
        (3, 3.0, 0.0)
    };
    let started = g.wait(Duration::from_secs(20), |g, m| {
        if matches!(m, MavMessage::HEARTBEAT(_)) && g.custom_mode != mission_mode {
            g.command(MavCmd::MAV_CMD_DO_SET_MODE, [1.0, main, sub, 0.0, 0.0, 0.0, 0.0]);
        }
        g.custom_mode == mission_mode
    });
    assert!(started, "the autopilot did not start the mission");
    let mut reached = Vec::new();
    let landed = g.wait(Duration::from_secs(300), |g, m| {
        if let MavMessage::MISSION_ITEM_REACHED(r) = m {
            if reached.last() != Some(&r.seq) {
                reached.push(r.seq);
            }
        }
        !g.armed
    });
    let recs = wait_for_records(&d.join("results.jsonl"), 3, Duration::from_secs(5));
    let status = terminate(child);
    assert!(status.success(), "exit after SIGTERM: {status:?}");
    let who = if px4 { "PX4 SIH" } else { "ArduCopter SITL" };
    for r in &recs {
        eprintln!(
            "{who} mission point at {:.1} m: {} {:.2} m/s from {:.1} (truth {:.2} from {:.1}), {:.1} s",
            r.alt_m_rel,
            r.status,
            r.speed_mps.unwrap_or(f64::NAN),
            r.from_deg.unwrap_or(f64::NAN),
            truth.0,
            truth.1,
            r.duration_s
        );
    }
    assert!(
        landed,
        "{who}: the mission did not land the vehicle; items reached {reached:?}"
    );
    assert_eq!(
        &reached[..3],
        &[first, first + 1, first + 2],
        "{who}: each waypoint once, in order"
    );
    assert_eq!(recs.len(), 3, "{who}: {recs:?}");
    for (r, want) in recs.iter().zip([24.0, 28.0, 32.0]) {
        assert_eq!(r.status, windhover::point::Status::Ok, "{who}");
        assert!(
            (r.alt_m_rel - want).abs() < 2.0,
            "{who}: point at {} m, waypoint {want}",
            r.alt_m_rel
        );
        let speed = r.speed_mps.unwrap_or(f64::NAN);
        assert!((speed - truth.0).abs() < 1.0, "{who}: {speed} m/s");
    }
}

/// The same on PX4 SIH: OFFBOARD with streamed setpoints, then HOLD.
#[test]
fn px4_sih_self_calibration_pattern_then_mission() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    if !px4_here("px4_sih_self_calibration_pattern_then_mission") {
        return;
    }
    let (speed, from) = (5.0_f64, 200.0_f64);
    let (n, e) = (speed * from.to_radians().cos(), speed * from.to_radians().sin());
    let Some(mut s) = px4_session("fw-px4-selfcal", n, e, &[]) else {
        return;
    };
    let control = "[control]\ntake_control = true\nallow_unsigned_take_control = true";
    let (found, err) = s.self_calibrate(control);
    eprintln!("{err}");
    let (fs, ff) = found.unwrap_or_else(|| panic!("self-calibrate failed"));
    eprintln!("PX4 SIH self-calibration: wind {fs:.2} m/s from {ff:.1} (truth {speed:.2} from {from:.1})");
    let ulg = newest_log(&s.dir.join("log"), "ulg").expect("PX4's ULog");
    refit_from_firmware_log(&ulg, s.airframe, (fs, ff));
    assert!((fs - speed).abs() < 0.6, "{fs}");
    // PX4's heading error goes into the direction (see px4_sih_sixteen_steps).
    assert!(angle_diff(ff, from).abs() < 15.0, "{ff}");
    let g = s.gcs();
    g.wait(Duration::from_secs(3), |_, _| false);
    assert_eq!(
        windhover::telemetry::px4_main_sub(g.custom_mode),
        (4, 3),
        "handed back to HOLD"
    );
    // A continuous turn in HOLD: DO_REPOSITION yaw 120 deg ahead, turned
    // at PX4's own MPC_YAWRAUTO_MAX. Direction: PX4's heading error goes
    // straight in (px4_sih_sixteen_steps), so only the speed is bounded.
    let (r, err) = s.measure(16, "mode = \"continuous\"");
    eprintln!("{err}");
    ok_within(
        "PX4 SIH 5 m/s from 200, continuous",
        &r,
        &err,
        speed,
        from,
        (0.45, 180.0),
    );
    let r = r.unwrap();
    assert_eq!(r.turn_mode, windhover::manoeuvre::TurnMode::Continuous);
    assert!(r.duration_s <= 25.0, "{:.1} s", r.duration_s);
    fly_mission(&mut s, true, (speed, from));
}

/// A lossy link between a companion and the autopilot, as mavlink-router
/// over Wi-Fi gives one: the autopilot's TCP port on one side, a UDP port
/// on loopback on the other, each MAVLink frame one datagram, and a share
/// of them lost each way (a fixed xorshift sequence per seed).
struct LossyRelay {
    port: u16,
    stop: Arc<AtomicBool>,
    /// Frames passed and lost, (down, up): autopilot to companion and back.
    counts: Arc<std::sync::Mutex<[(u64, u64); 2]>>,
}

impl LossyRelay {
    fn start(autopilot_tcp: &str, loss_pct: f64, seed: u64) -> LossyRelay {
        use std::io::{Read, Write};
        let tcp = std::net::TcpStream::connect(autopilot_tcp).expect("the autopilot's TCP port");
        tcp.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        let udp = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
        udp.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
        let port = udp.local_addr().unwrap().port();
        let stop = Arc::new(AtomicBool::new(false));
        let counts = Arc::new(std::sync::Mutex::new([(0, 0); 2]));
        let mut x = seed.max(1);
        let mut lose = move || {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x % 10_000) as f64 / 100.0 < loss_pct
        };
        let (st, c) = (stop.clone(), counts.clone());
        std::thread::spawn(move || {
            let mut tcp_w = tcp.try_clone().unwrap();
            let mut tcp_r = tcp;
            let mut peer: Option<std::net::SocketAddr> = None;
            let mut buf: Vec<u8> = Vec::new();
            let mut chunk = [0u8; 4096];
            while !st.load(Ordering::Relaxed) {
                // Companion to autopilot.
                while let Ok((n, from)) = udp.recv_from(&mut chunk) {
                    peer = Some(from);
                    let lost = lose();
                    let mut k = c.lock().unwrap();
                    if lost {
                        k[1].1 += 1;
                    } else {
                        k[1].0 += 1;
                        let _ = tcp_w.write_all(&chunk[..n]);
                    }
                    udp.set_read_timeout(Some(Duration::from_millis(1))).unwrap();
                }
                udp.set_read_timeout(Some(Duration::from_millis(20))).unwrap();
                // Autopilot to companion, cut into frames.
                match tcp_r.read(&mut chunk) {
                    Ok(0) => break,
                    Ok(n) => buf.extend_from_slice(&chunk[..n]),
                    Err(_) => {}
                }
                loop {
                    let Some(start) = buf.iter().position(|&b| b == 0xFD || b == 0xFE) else {
                        buf.clear();
                        break;
                    };
                    buf.drain(..start);
                    if buf.len() < 3 {
                        break;
                    }
                    let len = usize::from(buf[1]);
                    let total = if buf[0] == 0xFD {
                        12 + len + if buf[2] & 1 != 0 { 13 } else { 0 }
                    } else {
                        8 + len
                    };
                    if buf.len() < total {
                        break;
                    }
                    let frame: Vec<u8> = buf.drain(..total).collect();
                    let Some(to) = peer else { continue };
                    let lost = lose();
                    let mut k = c.lock().unwrap();
                    if lost {
                        k[0].1 += 1;
                    } else {
                        k[0].0 += 1;
                        let _ = udp.send_to(&frame, to);
                    }
                }
            }
        });
        LossyRelay { port, stop, counts }
    }

    /// The daemon's link address.
    fn link(&self) -> String {
        format!("udpout:127.0.0.1:{}", self.port)
    }

    /// Share of frames lost, percent, (down, up).
    fn lost_pct(&self) -> (f64, f64) {
        let k = self.counts.lock().unwrap();
        let pct = |(passed, lost): (u64, u64)| 100.0 * lost as f64 / (passed + lost).max(1) as f64;
        (pct(k[0]), pct(k[1]))
    }
}

impl Drop for LossyRelay {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// ArduCopter SITL's companion port reached through a relay that loses
/// frames each way. At 10 % `measure` starts every time (different loss
/// patterns, 4-step points); at 30 % a 16-step point ends ok, about as
/// accurate and not much slower than on the clean link, and its record
/// says the link lost about 30 %.
#[test]
fn ardupilot_sitl_through_a_lossy_relay() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let Some(mut s) = ardupilot_session("fw-ap-lossy", 6.2, 230.0, &[]) else {
        return;
    };
    let tcp = s.link.trim_start_matches("tcpout:").to_string();
    // `measure` must start every time: ten loss patterns, each a short
    // 4-step point (its start is what is judged; the 16-step point below
    // judges the accuracy).
    for seed in 1..=10u64 {
        let relay = LossyRelay::start(&tcp, 10.0, seed);
        let (r, err) = s.measure_over(&relay.link(), 4, "settle_s = 0.5\ndwell_s = 1.0");
        let r = r.unwrap_or_else(|| panic!("10 % loss, pattern {seed}: no record:\n{err}"));
        assert_eq!(
            r.status,
            windhover::point::Status::Ok,
            "10 % loss, pattern {seed}:\n{err}"
        );
        eprintln!("10 % loss, pattern {seed}: lost {:?} %", relay.lost_pct());
    }
    let (clean, err) = s.measure(16, "");
    ok_within("clean link, 16 steps", &clean, &err, 6.2, 230.0, (0.3, 5.0));
    let clean_time = clean.as_ref().unwrap().duration_s;
    let relay = LossyRelay::start(&tcp, 30.0, 42);
    let (r, err) = s.measure_over(&relay.link(), 16, "");
    ok_within("30 % loss each way, 16 steps", &r, &err, 6.2, 230.0, (0.3, 5.0));
    let r = r.unwrap();
    let link = r.link.as_ref().expect("the link's figures");
    let (down, up) = relay.lost_pct();
    eprintln!(
        "30 % loss: the relay lost {down:.1} % down and {up:.1} % up; the record says {:.1} %, {} ACKs inferred, \
         {:.0} s against {clean_time:.0} s clean",
        link.loss_pct, link.inferred_acks, r.duration_s
    );
    assert!((link.loss_pct - down).abs() < 5.0, "{link:?}");
    assert!(
        r.duration_s <= 1.5 * clean_time,
        "{:.0} s against {clean_time:.0} s on a clean link",
        r.duration_s
    );
}

/// ArduCopter SITL's moving-baseline pair (its autotest's
/// copter-gps-for-yaw parameters: two simulated u-blox receivers 0.4 m
/// apart across the frame, the second a rover that gives the heading in
/// GPS2_RAW), with the compass's declination set 10 deg wrong: the EKF on
/// the compass (EK3_SRC1_YAW 1) then holds a heading 10 deg off, while the
/// GNSS heading is right.
const GPS_FOR_YAW: [(&str, f32); 16] = [
    ("GPS_AUTO_CONFIG", 0.0),
    ("GPS1_TYPE", 17.0),
    ("GPS2_TYPE", 18.0),
    ("GPS1_POS_Y", -0.2),
    ("GPS2_POS_Y", 0.2),
    ("SIM_GPS1_POS_Y", -0.2),
    ("SIM_GPS2_POS_Y", 0.2),
    ("SIM_GPS2_ENABLE", 1.0),
    ("SIM_GPS2_HDG", 1.0),
    ("SIM_GPS1_HDG", 4.0),
    ("EK3_SRC1_YAW", 1.0),
    ("COMPASS_AUTODEC", 0.0),
    // Not the WMM table's declination (EK3_MAG_EF_LIM > 0 makes EKF3 use
    // the table's and ignore COMPASS_DEC).
    ("EK3_MAG_EF_LIM", 0.0),
    // Heading fusion of the compass alone (no learnt earth field), so that
    // the flight's GNSS velocities do not slowly pull the yaw back.
    ("EK3_MAG_CAL", 2.0),
    // The declination added to the magnetic heading, radians: 22.5 deg
    // where the field at SITL's home (Canberra, the WMM's) declines about
    // 12.5 deg, so the compass reads 10 deg clockwise of the truth.
    ("COMPASS_DEC", std::f32::consts::FRAC_PI_8),
    ("ARMING_CHECK", 0.0),
];

/// A copy of `airframe` (in config/airframes) in `dir` with `[direction]
/// heading_source` set, by its absolute path.
fn airframe_with_heading_source(dir: &Path, airframe: &str, source: &str) -> String {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(root.join("config/airframes").join(airframe)).unwrap();
    assert!(
        text.contains("[direction]\n"),
        "{airframe} has no [direction] table"
    );
    let text = text.replace(
        "[direction]\n",
        &format!("[direction]\nheading_source = \"{source}\"\n"),
    );
    let path = dir.join(format!("airframe-{source}.toml"));
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

/// A compass error of 10 deg, the EKF on the compass, a GNSS heading
/// present: the direction from the GNSS heading is within 1.5 deg of the
/// truth, the same flight's "autopilot" point about 10 deg off, and the
/// daemon warns that the compass is off. With the EKF fusing the GNSS yaw
/// instead, the two headings agree and the direction holds within 1 deg in
/// light and strong wind.
#[test]
fn ardupilot_sitl_gnss_heading_corrects_a_compass_error() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let Some(mut s) = ardupilot_boot_session("fw-ap-gnss-yaw", "x", 6.2, 230.0, &GPS_FOR_YAW, &[]) else {
        return;
    };
    let dir = s.dir.clone();
    let (r, err) = s.measure(16, "");
    let (_, df) = ok_within(
        "GNSS heading, compass 10 deg off",
        &r,
        &err,
        6.2,
        230.0,
        (0.3, 1.5),
    );
    let r = r.unwrap();
    assert_eq!(r.heading_source.as_str(), "gnss", "{:?}", r.heading_fallback);
    assert_eq!(
        r.heading_sd_source.map(|s| s.to_string()).as_deref(),
        Some("gnss")
    );
    let compass = r.compass_error_deg.expect("the compass error");
    eprintln!("compass error the GNSS heading saw: {compass:+.1} deg");
    assert!((compass.abs() - 10.0).abs() < 2.5, "{compass:+.1} deg");
    assert!(r.compass_off, "{r:?}");
    assert!(
        err.contains("off the GNSS heading"),
        "no warning in the log:\n{err}"
    );

    let autopilot = airframe_with_heading_source(&dir, "ardupilot-sitl-quad.toml", "autopilot");
    let (ra, err) = s.measure_with(&autopilot, 16, "");
    let ra = ra.unwrap_or_else(|| panic!("autopilot heading: no record:\n{err}"));
    let (_, dfa) = report("the same flight, autopilot heading", &ra, 6.2, 230.0);
    assert_eq!(ra.heading_source.as_str(), "autopilot");
    assert!(
        (dfa.abs() - 10.0).abs() < 3.0,
        "autopilot heading off by {dfa:+.1} deg"
    );
    assert!(df.abs() < dfa.abs() - 5.0);

    drop(s);

    // The EKF fusing the GNSS yaw from boot (EK3_SRC1_YAW 2: the source is
    // chosen at start), the compass still 10 deg off: both headings agree.
    let mut fused = GPS_FOR_YAW;
    for p in fused.iter_mut().filter(|p| p.0 == "EK3_SRC1_YAW") {
        p.1 = 2.0;
    }
    let Some(mut s) = ardupilot_boot_session("fw-ap-gnss-fused", "x", 2.0, 120.0, &fused, &[]) else {
        return;
    };
    for (wind, from) in [(2.0, 120.0), (8.0, 300.0)] {
        ardupilot_wind(&mut s, wind, from, 0.0);
        let (r, err) = s.measure(16, "");
        let what = format!("EKF on the GNSS yaw, {wind} m/s");
        ok_within(&what, &r, &err, wind, from, (0.3, 1.0));
        let r = r.unwrap();
        let c = r.compass_error_deg.expect("the headings compared");
        assert!(c.abs() < 1.5, "{what}: the headings differ by {c:+.1} deg");
        assert!(!r.compass_off);
    }
}

/// What the gusts below gave ArduCopter SITL: (vehicle time s, speed m/s,
/// from deg) from each PARAM_SET on.
type Gusts = Vec<(f64, f64, f64)>;

/// The wind SITL flies in at `t`: each commanded speed and direction
/// through its own first-order lag (SITL_State.cpp: `wind_speed_active`
/// and `wind_direction_active` follow SIM_WIND_SPD and SIM_WIND_DIR with
/// `calc_lowpass_alpha_dt(dt, 1 / SIM_WIND_TC)`, every millisecond or
/// so), as the air's velocity north and east, m/s, every `dt` s from
/// `t0` to `t1`.
fn sitl_wind(gusts: &Gusts, start: (f64, f64), tc: f64, t0: f64, t1: f64, dt: f64) -> Vec<[f64; 2]> {
    let rc = tc.max(0.1) / std::f64::consts::TAU;
    let (mut spd, mut dir) = start;
    let (mut target, mut k) = (start, 0);
    let mut out = Vec::new();
    let first = gusts.first().map_or(t0, |g| g.0.min(t0));
    let (mut t, mut next_out) = (first, t0);
    let step = 0.001;
    while t <= t1 {
        while k < gusts.len() && gusts[k].0 <= t {
            target = (gusts[k].1, gusts[k].2);
            k += 1;
        }
        let alpha = step / (step + rc);
        spd += (target.0 - spd) * alpha;
        dir += windhover::estimator::circular::wrap_180(target.1 - dir) * alpha;
        if t >= next_out {
            next_out += dt;
            // Where the air goes: opposite to where it comes from.
            let r = dir.to_radians();
            out.push([-spd * r.cos(), -spd * r.sin()]);
        }
        t += step;
    }
    out
}

/// Half the sum of the along- and cross-wind variances of `w`.
fn horizontal_tke(w: &[[f64; 2]]) -> f64 {
    let n = w.len().max(1) as f64;
    let mn = w.iter().map(|v| v[0]).sum::<f64>() / n;
    let me = w.iter().map(|v| v[1]).sum::<f64>() / n;
    w.iter()
        .map(|v| (v[0] - mn).powi(2) + (v[1] - me).powi(2))
        .sum::<f64>()
        / n
        / 2.0
}

/// ArduCopter SITL's own wind made gusty: its SIM_WIND_TURB is white at
/// the physics' rate and SIM_WIND_TURB_FREQ is not in this build, so a
/// thread drives SIM_WIND_SPD and SIM_WIND_DIR every 0.2 s of the
/// vehicle's clock from two Gauss-Markov processes (sigma 1 m/s along and
/// across a 6 m/s wind from 230, 3 s), SIM_WIND_TC 0.5 s, while the daemon
/// measures a 16-step point. The truth is the commanded series through
/// SITL's own lag over the point's window. The point's horizontal TKE,
/// from ArduCopter's accelerometers (SCALED_IMU), is within 25 % of it.
#[test]
fn ardupilot_sitl_turbulence_against_the_gusts_it_was_given() {
    gusts_point("fw-ap-gusts", "");
}

/// The same gusts and point flown in four passes (0, 90, 180, 270 deg
/// clockwise, then back from 292.5 to 22.5, ...): ArduCopter yaws a
/// quarter turn the short way back as well as clockwise, and the point's
/// TKE is within 25 % of what it flew in.
#[test]
fn ardupilot_sitl_turbulence_in_four_passes_against_the_gusts_it_was_given() {
    gusts_point("fw-ap-gusts-passes", "passes = 4\n");
}

/// And in eight (0, 180, 202.5, 22.5, 45, ... deg): half turns clockwise,
/// the configuration for turbulence.
#[test]
fn ardupilot_sitl_turbulence_in_eight_passes_against_the_gusts_it_was_given() {
    gusts_point("fw-ap-gusts-eight", "passes = 8\n");
}

/// One 16-step point (`extra`: keys of `[manoeuvre]`) in the gusts above;
/// its TKE within 25 % of the truth.
fn gusts_point(name: &str, extra: &str) {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|p| p.into_inner());
    let (mean, from, tc) = (6.0, 230.0, 0.5);
    let Some(mut s) = ardupilot_session(name, mean, from, &[("SIM_WIND_TC", tc as f32)]) else {
        return;
    };
    s.gcs();
    let mut g = s.gcs.take().expect("the session's ground station");
    let stop = Arc::new(AtomicBool::new(false));
    let st = stop.clone();
    let pump = std::thread::spawn(move || {
        // xorshift64* and Box-Muller: a seeded, repeatable series.
        let mut x: u64 = 0x9e37_79b9_7f4a_7c15;
        let mut uniform = move || {
            x ^= x >> 12;
            x ^= x << 25;
            x ^= x >> 27;
            (x.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut normal =
            move || (-2.0 * uniform().max(1e-300).ln()).sqrt() * (std::f64::consts::TAU * uniform()).cos();
        let (sigma, tau, every) = (1.0f64, 3.0f64, 0.2f64);
        let a = (-every / tau).exp();
        let (mut u, mut v) = (0.0f64, 0.0f64);
        let (un, ue) = {
            let r = f64::to_radians(from);
            (-r.cos(), -r.sin())
        };
        let mut gusts: Gusts = Vec::new();
        let mut next = 0.0;
        while !st.load(Ordering::Relaxed) {
            let Some(MavMessage::GLOBAL_POSITION_INT(p)) = g.pump() else {
                continue;
            };
            let t = f64::from(p.time_boot_ms) / 1000.0;
            if t < next {
                continue;
            }
            next = t + every;
            u = a * u + sigma * (1.0 - a * a).sqrt() * normal();
            v = a * v + sigma * (1.0 - a * a).sqrt() * normal();
            // The air's velocity, along plus across the mean.
            let (n, e) = ((mean + u) * un - v * ue, (mean + u) * ue + v * un);
            let speed = n.hypot(e);
            let from_deg = (-e).atan2(-n).to_degrees().rem_euclid(360.0);
            g.set_param_once("SIM_WIND_SPD", speed as f32);
            g.set_param_once("SIM_WIND_DIR", from_deg as f32);
            gusts.push((t, speed, from_deg));
        }
        (g, gusts)
    });
    let d = s.dir.join("gusts");
    std::fs::create_dir_all(&d).unwrap();
    let (r, err) = measure(&d, &s.link, s.airframe, 16, extra);
    stop.store(true, Ordering::Relaxed);
    let (g, gusts) = pump.join().unwrap();
    s.gcs = Some(g);
    let r = r.unwrap_or_else(|| panic!("no record:\n{err}"));
    assert_eq!(r.status, windhover::point::Status::Ok, "{err}");
    let t = r.turbulence.as_ref().expect("the point's turbulence");
    assert_eq!(
        t.drag_from,
        Some(windhover::turbulence::DragFrom::Accelerometers),
        "ArduCopter sends SCALED_IMU"
    );
    if let Some(passes) = extra
        .strip_prefix("passes = ")
        .and_then(|p| p.trim().parse::<usize>().ok())
    {
        // The order flown: each stop a pass's step on over the first pass,
        // one step of the turn on to the second's first, and the second
        // back a pass's step at a time.
        let h: Vec<f64> = r.steps.iter().map(|s| s.heading_deg).collect();
        let per = 16 / passes;
        let pass_step = 360.0 / per as f64;
        let turned = |k: usize| windhover::estimator::circular::angle_diff(h[k], h[k - 1]);
        assert!(h.len() == 16, "headings {h:?}");
        assert!((turned(1).abs() - pass_step).abs() < 10.0, "headings {h:?}");
        assert!((turned(per) - 22.5).abs() < 10.0, "headings {h:?}");
        if per > 2 {
            assert!((turned(per + 1) + pass_step).abs() < 10.0, "headings {h:?}");
        }
    }
    let (t1, t0) = (r.vehicle_time_s, r.vehicle_time_s - r.duration_s);
    assert!(gusts.len() > 100, "{} gusts sent", gusts.len());
    let truth = horizontal_tke(&sitl_wind(&gusts, (mean, from), tc, t0, t1, 0.1));
    eprintln!(
        "ArduCopter SITL gusts{}: horizontal TKE {:.3} +- {:.3} against the {truth:.3} it flew in ({} gusts, {:.0} s, noise {:.4})",
        if extra.is_empty() { String::new() } else { format!(", {}", extra.trim()) },
        t.tke_horizontal.value,
        t.tke_horizontal.se,
        gusts.len(),
        t.duration_s,
        t.noise_var
    );
    let rel = (t.tke_horizontal.value - truth) / truth;
    assert!(rel.abs() < 0.25, "horizontal TKE off by {:+.0} %", 100.0 * rel);
}
