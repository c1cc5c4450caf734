//! The time line every log reader fills (tlog in `replay`, `dataflash`,
//! `ulog`) and `replay` finds turns on: attitude, position, air data, ESC,
//! servo, the autopilot's wind and the daemon's markers, each series in
//! time order (ms), with what was rejected.

use crate::marker::Marker;
use crate::telemetry::Telemetry;

/// A marker of the daemon's that bounds a turn (`crate::marker`'s grammar;
/// the step-progress lines add nothing the plateaus do not show).
pub(crate) fn marker(text: &str) -> Option<Marker> {
    Marker::parse(text).filter(|m| !matches!(m, Marker::StepDone { .. }))
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Att {
    pub(crate) t: f64,
    pub(crate) us: u64,
    pub(crate) roll: f64,
    pub(crate) pitch: f64,
    pub(crate) yaw: f64,
    pub(crate) yaw_rate: f64,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Pos {
    pub(crate) t: f64,
    pub(crate) lat: f64,
    pub(crate) lon: f64,
    pub(crate) alt_msl: f64,
    pub(crate) alt_rel: f64,
    pub(crate) vn: f64,
    pub(crate) ve: f64,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Press {
    pub(crate) t: f64,
    pub(crate) p: f64,
    pub(crate) temp: f64,
}

#[derive(Debug, Clone, Copy)]
pub(crate) struct Esc {
    pub(crate) t: f64,
    pub(crate) index: usize,
    pub(crate) volt: f64,
    pub(crate) curr: f64,
    pub(crate) rpm: f64,
}

#[derive(Debug, Clone)]
pub(crate) struct Servo {
    pub(crate) t: f64,
    pub(crate) pwm: Vec<f64>,
}

/// The autopilot's wind estimate: where the air goes, m/s north and east.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Wind {
    pub(crate) t: f64,
    pub(crate) n: f64,
    pub(crate) e: f64,
}

#[derive(Debug, Clone)]
pub(crate) struct Mark {
    pub(crate) t: f64,
    pub(crate) kind: Marker,
}

/// Everything the replay uses, on one time line (ms): what every log
/// reader (tlog here, `dataflash`, `ulog`) fills.
#[derive(Debug, Default)]
pub(crate) struct Log {
    pub(crate) att: Vec<Att>,
    pub(crate) pos: Vec<Pos>,
    pub(crate) press: Vec<Press>,
    pub(crate) esc: Vec<Esc>,
    pub(crate) servo: Vec<Servo>,
    pub(crate) markers: Vec<Mark>,
    /// The autopilot's own wind estimate.
    pub(crate) wind: Vec<Wind>,
    pub(crate) rejected: Vec<f64>,
    pub(crate) frames: usize,
    pub(crate) bad_frames: usize,
}

impl Log {
    /// Keep a typed sample, at time line `t` (ms) and UTC `us`.
    pub(crate) fn ingest_telemetry(&mut self, t: f64, us: u64, tel: Telemetry) {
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
            Some(Telemetry::Rejected(_)) => self.rejected.push(t),
            _ => {}
        }
    }

    /// Sort every series by time, and drop repeated markers (a log that
    /// holds the daemon's text twice, from two links).
    pub(crate) fn finish(&mut self) {
        let by_t = |a: f64, b: f64| a.total_cmp(&b);
        self.att.sort_by(|a, b| by_t(a.t, b.t));
        self.pos.sort_by(|a, b| by_t(a.t, b.t));
        self.press.sort_by(|a, b| by_t(a.t, b.t));
        self.esc.sort_by(|a, b| by_t(a.t, b.t));
        self.servo.sort_by(|a, b| by_t(a.t, b.t));
        self.markers.sort_by(|a, b| by_t(a.t, b.t));
        self.wind.sort_by(|a, b| by_t(a.t, b.t));
        self.rejected.sort_by(|a, b| by_t(*a, *b));
        self.markers.dedup_by(|later, earlier| {
            later.kind == earlier.kind && later.t - earlier.t < DUPLICATE_MARKER_MS
        });
    }
}

/// The same marker again within this is a copy, ms.
const DUPLICATE_MARKER_MS: f64 = 500.0;
