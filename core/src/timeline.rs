//! The time line every log reader fills (tlog in `replay`, `dataflash`,
//! `ulog`) and `replay` finds turns on: attitude, position, air data, ESC,
//! servo, the autopilot's wind and the daemon's markers, each series in
//! time order (ms), with what was rejected.

use crate::input::Telemetry;
use crate::marker::Marker;

/// A marker of the daemon's that bounds a turn (`crate::marker`'s grammar;
/// the step-progress lines add nothing the plateaus do not show).
pub fn marker(text: &str) -> Option<Marker> {
    Marker::parse(text).filter(|m| !matches!(m, Marker::StepDone { .. }))
}

#[derive(Debug, Clone, Copy)]
pub struct Att {
    pub t: f64,
    pub us: u64,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    pub yaw_rate: f64,
}

impl Att {
    /// The yaw rate (deg/s) from the previous sample `(t ms, yaw deg)` to
    /// this one, for logs whose attitude carries no rates (0 for the first).
    pub fn yaw_rate_since(last: Option<(f64, f64)>, t: f64, yaw: f64) -> f64 {
        last.map_or(0.0, |(lt, ly)| {
            let dt = (t - lt) / 1000.0;
            if dt > 0.0 {
                crate::estimator::circular::wrap_180(yaw - ly) / dt
            } else {
                0.0
            }
        })
    }
}

#[derive(Debug, Clone, Copy)]
pub struct Pos {
    pub t: f64,
    pub lat: f64,
    pub lon: f64,
    pub alt_msl: f64,
    pub alt_rel: f64,
    pub vn: f64,
    pub ve: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct Press {
    pub t: f64,
    pub p: f64,
    pub temp: f64,
}

#[derive(Debug, Clone, Copy)]
pub struct Esc {
    pub t: f64,
    pub index: usize,
    pub volt: f64,
    pub curr: f64,
    pub rpm: f64,
}

#[derive(Debug, Clone)]
pub struct Servo {
    pub t: f64,
    pub pwm: Vec<f64>,
}

/// The accelerometers' body-frame horizontal specific force, m/s^2.
#[derive(Debug, Clone, Copy)]
pub struct Imu {
    pub t: f64,
    pub forward: f64,
    pub right: f64,
}

/// The autopilot's wind estimate: where the air goes, m/s north and east.
#[derive(Debug, Clone, Copy)]
pub struct Wind {
    pub t: f64,
    pub n: f64,
    pub e: f64,
}

/// A GNSS heading sample (a dual-antenna receiver's).
#[derive(Debug, Clone)]
pub struct GnssHdg {
    pub t: f64,
    /// Degrees from true north.
    pub heading: f64,
    /// The receiver's accuracy estimate, degrees.
    pub acc: Option<f64>,
}

#[derive(Debug, Clone)]
pub struct Mark {
    pub t: f64,
    pub kind: Marker,
}

/// Everything the replay uses, on one time line (ms): what every log
/// reader (tlog here, `dataflash`, `ulog`) fills.
#[derive(Debug, Default)]
pub struct Log {
    pub att: Vec<Att>,
    pub pos: Vec<Pos>,
    /// The accelerometers, where the log has them.
    pub imu: Vec<Imu>,
    pub press: Vec<Press>,
    pub esc: Vec<Esc>,
    pub servo: Vec<Servo>,
    pub markers: Vec<Mark>,
    /// The autopilot's own wind estimate.
    pub wind: Vec<Wind>,
    /// GNSS headings, from every receiver that gives one.
    pub gnss: Vec<GnssHdg>,
    pub rejected: Vec<f64>,
    pub frames: usize,
    pub bad_frames: usize,
}

impl Log {
    /// Keep a typed sample, at time line `t` (ms) and UTC `us`.
    pub fn ingest_telemetry(&mut self, t: f64, us: u64, tel: Telemetry) {
        match Some(tel) {
            Some(Telemetry::Attitude(a)) => self.att.push(Att {
                t,
                us,
                roll: a.roll_deg,
                pitch: a.pitch_deg,
                yaw: a.yaw_deg,
                yaw_rate: a.rates_dps[2],
            }),
            Some(Telemetry::Position(p)) => self.pos.push(Pos {
                t,
                lat: p.lat_deg,
                lon: p.lon_deg,
                alt_msl: p.alt_msl_m,
                alt_rel: p.alt_rel_m,
                vn: p.vel_ned_mps[0],
                ve: p.vel_ned_mps[1],
            }),
            Some(Telemetry::Imu(f)) => self.imu.push(Imu {
                t,
                forward: f.body_mps2[0],
                right: f.body_mps2[1],
            }),
            Some(Telemetry::Pressure {
                pressure_pa,
                temperature_c,
            }) => self.press.push(Press {
                t,
                p: pressure_pa,
                temp: temperature_c,
            }),
            Some(Telemetry::Esc(readings)) => {
                for r in readings {
                    self.esc.push(Esc {
                        t,
                        index: r.index,
                        volt: r.voltage_v,
                        curr: r.current_a,
                        rpm: r.rpm,
                    });
                }
            }
            Some(Telemetry::Servo(pwm)) => self.servo.push(Servo { t, pwm }),
            Some(Telemetry::Gps { heading: Some(h), .. }) => self.gnss.push(GnssHdg {
                t,
                heading: h.heading_deg,
                acc: h.accuracy_deg,
            }),
            Some(Telemetry::Rejected(_)) => self.rejected.push(t),
            _ => {}
        }
    }

    /// Sort every series by time, and drop repeated markers (a log that
    /// holds the daemon's text twice, from two links).
    pub fn finish(&mut self) {
        let by_t = |a: f64, b: f64| a.total_cmp(&b);
        self.att.sort_by(|a, b| by_t(a.t, b.t));
        self.pos.sort_by(|a, b| by_t(a.t, b.t));
        self.imu.sort_by(|a, b| by_t(a.t, b.t));
        self.press.sort_by(|a, b| by_t(a.t, b.t));
        self.esc.sort_by(|a, b| by_t(a.t, b.t));
        self.servo.sort_by(|a, b| by_t(a.t, b.t));
        self.markers.sort_by(|a, b| by_t(a.t, b.t));
        self.wind.sort_by(|a, b| by_t(a.t, b.t));
        self.gnss.sort_by(|a, b| by_t(a.t, b.t));
        self.rejected.sort_by(|a, b| by_t(*a, *b));
        self.markers.dedup_by(|later, earlier| {
            later.kind == earlier.kind && later.t - earlier.t < DUPLICATE_MARKER_MS
        });
    }
}

/// The same marker again within this is a copy, ms.
const DUPLICATE_MARKER_MS: f64 = 500.0;
