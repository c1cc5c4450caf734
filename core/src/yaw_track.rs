//! The autopilot's heading held against its own gyros.
//!
//! An EKF's heading moves for two reasons: the vehicle turned (the gyros
//! see it), or the filter changed its mind (a magnetometer innovation, a
//! yaw reset, a heading-dependent compass deviation; the gyros see
//! nothing). Summing, sample by sample, the change of the reported heading
//! minus the turn the body rates integrate to gives the second part alone:
//! the heading's *drift* against the gyros. Against PX4 SIH it followed
//! the EKF's true heading error to within about 2 deg while that error
//! wandered between -3 and +9 deg over five minutes (docs/src/method.md,
//! "What limits the direction").
//!
//! What it is for: a self-calibration fits a compass correction at one
//! time; the drift since then says how far the autopilot's heading has
//! moved away from where the correction was fitted, so later points (and
//! the pattern's own legs, referred to its end) take that out. ATTITUDE's
//! rates are the bias-corrected gyro rates on both ArduPilot and PX4.
//!
//! The gyros are not perfect: a residual rate bias and a scale-factor
//! error grow the referred heading's uncertainty with time and with the
//! rotation since the anchor ([`GYRO_BIAS_DPS`], [`GYRO_SCALE_SD`]).
//! A gap in the attitude stream longer than [`MAX_GAP_MS`] (or the vehicle
//! clock going back: a reboot) starts a new epoch; drifts of different
//! epochs are not comparable.

use crate::estimator::circular::wrap_180;
use crate::input::Attitude;

/// The longest gap between attitude samples integrated across, ms: at
/// 25 Hz a 0.5 s gap is a dozen lost messages; beyond it the turn in
/// between is not known well enough.
pub const MAX_GAP_MS: u64 = 500;

/// A yaw rate beyond this, deg/s, is not believed (the manoeuvres turn at
/// 60-120 deg/s; ATTITUDE's own range check lets 2800 through), and the
/// heading moving against the gyros by more than [`MAX_STEP_DRIFT_DEG`]
/// between two samples is not a filter's correction but bad data: either
/// starts a new epoch rather than carry a wrong turn into every later point.
pub const MAX_RATE_DPS: f64 = 400.0;

/// See [`MAX_RATE_DPS`].
pub const MAX_STEP_DRIFT_DEG: f64 = 20.0;

/// 1-sigma residual gyro rate bias after the autopilot's own bias
/// estimation, deg/s (18 deg/h: a consumer MEMS gyro's in-run bias
/// instability is a few to 20 deg/h).
pub const GYRO_BIAS_DPS: f64 = 0.005;

/// 1-sigma gyro scale-factor error (0.5 %: the sensitivity tolerance of
/// the common flight-controller IMUs; neither autopilot calibrates it).
pub const GYRO_SCALE_SD: f64 = 0.005;

/// 1-sigma of what referring a pattern's legs to its end through the gyros
/// leaves in a compass correction fitted to them, deg. Measured on PX4
/// SIH, the only autopilot here whose heading wanders enough to need it:
/// its bias-corrected rates integrated 2 to 8 deg off its true turn over
/// one pattern, and each leg's error as referred, averaged over the legs,
/// missed PX4's heading error at the end by 1.7 deg RMS (15 runs,
/// `tools/px4_heading_truth.py` on the ULogs' ground truth). The fit's
/// own standard error (0.6-1.3 deg there) cannot see it: the error is
/// common to neighbouring legs, not scatter. A real IMU's share depends
/// on its bias stability and scale factor; this is the figure measured.
pub const REFERRAL_SD_DEG: f64 = 1.7;

/// Where the tracker stood at one moment (or, averaged, over a step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YawDrift {
    /// Tracking epoch: drifts are comparable only within one.
    pub epoch: u32,
    /// Reported heading change minus the gyros' turn, summed, deg.
    pub deg: f64,
    /// The gyros' turn, summed (signed), deg.
    pub turned_deg: f64,
    /// Vehicle time, ms.
    pub t_ms: f64,
}

impl YawDrift {
    /// How far the heading moved against the gyros since `anchor`, and the
    /// 1-sigma of that figure from the gyros' own errors, deg; None across
    /// epochs.
    pub fn since(&self, anchor: &YawDrift) -> Option<(f64, f64)> {
        (self.epoch == anchor.epoch).then(|| {
            let age_s = (self.t_ms - anchor.t_ms).abs() / 1000.0;
            let turned = (self.turned_deg - anchor.turned_deg).abs();
            let sd = (GYRO_BIAS_DPS * age_s).hypot(GYRO_SCALE_SD * turned);
            (self.deg - anchor.deg, sd)
        })
    }
}

/// The running tracker, fed every attitude sample.
#[derive(Debug, Clone, Default)]
pub struct YawTrack {
    /// (time ms, reported heading deg, Euler yaw rate deg/s) of the last sample.
    last: Option<(u64, f64, f64)>,
    epoch: u32,
    drift: f64,
    turned: f64,
}

impl YawTrack {
    /// Add an attitude sample at vehicle time `now_ms`. Non-finite or
    /// near-vertical samples are skipped (they say nothing of the heading).
    pub fn feed(&mut self, now_ms: u64, a: &Attitude) {
        let [_, q, r] = a.rates_dps;
        let (phi, theta) = (a.roll_deg.to_radians(), a.pitch_deg.to_radians());
        if ![q, r, phi, theta, a.yaw_deg].iter().all(|v| v.is_finite()) || theta.cos() < 0.2 {
            return;
        }
        // Body rates to the Euler heading rate: psi' = (q sin phi + r cos phi) / cos theta.
        let rate = (q * phi.sin() + r * phi.cos()) / theta.cos();
        let believable = rate.abs() <= MAX_RATE_DPS;
        match self.last {
            Some((t0, _, _)) if now_ms == t0 => return,
            Some((t0, y0, r0)) if believable && now_ms > t0 && now_ms - t0 <= MAX_GAP_MS => {
                let turn = 0.5 * (rate + r0) * (now_ms - t0) as f64 / 1000.0;
                let step = wrap_180(a.yaw_deg - y0) - turn;
                if step.abs() > MAX_STEP_DRIFT_DEG {
                    self.new_epoch();
                } else {
                    self.drift += step;
                    self.turned += turn;
                }
            }
            Some(_) => self.new_epoch(),
            None => {}
        }
        if !believable {
            // Nothing to integrate from: the next sample starts afresh.
            self.last = None;
            return;
        }
        self.last = Some((now_ms, a.yaw_deg, rate));
    }

    fn new_epoch(&mut self) {
        self.epoch += 1;
        self.drift = 0.0;
        self.turned = 0.0;
    }

    /// Where it stands, once it has a sample.
    pub fn current(&self) -> Option<YawDrift> {
        self.last.map(|(t, _, _)| YawDrift {
            epoch: self.epoch,
            deg: self.drift,
            turned_deg: self.turned,
            t_ms: t as f64,
        })
    }
}

/// The mean drift over a step or a leg: None when nothing was tracked or
/// the step spans two epochs.
#[derive(Debug, Clone, Default)]
pub struct DriftSum {
    epoch: Option<u32>,
    mixed: bool,
    n: u32,
    deg: f64,
    turned: f64,
    t_ms: f64,
}

impl DriftSum {
    /// Add the tracker's state at one sample.
    pub fn add(&mut self, d: Option<YawDrift>) {
        let Some(d) = d else { return };
        match self.epoch {
            Some(e) if e != d.epoch => self.mixed = true,
            _ => self.epoch = Some(d.epoch),
        }
        self.n += 1;
        self.deg += d.deg;
        self.turned += d.turned_deg;
        self.t_ms += d.t_ms;
    }

    /// The mean.
    pub fn mean(&self) -> Option<YawDrift> {
        let k = f64::from(self.n);
        match self.epoch {
            Some(epoch) if !self.mixed && self.n > 0 => Some(YawDrift {
                epoch,
                deg: self.deg / k,
                turned_deg: self.turned / k,
                t_ms: self.t_ms / k,
            }),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn att(yaw: f64, r: f64) -> Attitude {
        Attitude {
            roll_deg: 0.0,
            pitch_deg: 0.0,
            yaw_deg: yaw.rem_euclid(360.0),
            rates_dps: [0.0, 0.0, r],
        }
    }

    #[test]
    fn a_real_turn_is_no_drift_and_a_filter_change_is() {
        let mut t = YawTrack::default();
        // Turn at 30 deg/s through north for 20 s at 25 Hz: the reported
        // heading follows the gyros, so no drift, 600 deg turned.
        for i in 0..=500u64 {
            t.feed(i * 40, &att(350.0 + 30.0 * i as f64 * 0.04, 30.0));
        }
        let d = t.current().unwrap();
        assert!(d.deg.abs() < 1e-6, "{d:?}");
        assert!((d.turned_deg - 600.0).abs() < 1e-6, "{d:?}");
        // It stops (half a sample's turn at the mean rate), then stays
        // still while the filter walks its heading 5 deg east over 10 s.
        let base = 350.0 + 600.0 + 0.6;
        t.feed(20_040, &att(base, 0.0));
        let d = t.current().unwrap();
        assert!(d.deg.abs() < 1e-6, "{d:?}");
        for i in 1..=250u64 {
            t.feed(20_040 + i * 40, &att(base + 5.0 * i as f64 / 250.0, 0.0));
        }
        let e = t.current().unwrap();
        let (moved, sd) = e.since(&d).unwrap();
        assert!((moved - 5.0).abs() < 1e-6, "{e:?}");
        // 10 s of age, nothing turned: the bias term alone.
        assert!((sd - GYRO_BIAS_DPS * 10.0).abs() < 1e-9, "{sd}");
    }

    #[test]
    fn the_rates_are_euler_rates_when_tilted() {
        // Banked 20 deg, a pure heading turn at 10 deg/s shows in the body
        // as q = 10 sin 20, r = 10 cos 20 (level pitch).
        let mut t = YawTrack::default();
        let phi = 20f64.to_radians();
        for i in 0..=100u64 {
            let a = Attitude {
                roll_deg: 20.0,
                pitch_deg: 0.0,
                yaw_deg: (10.0 * i as f64 * 0.04).rem_euclid(360.0),
                rates_dps: [0.0, 10.0 * phi.sin(), 10.0 * phi.cos()],
            };
            t.feed(i * 40, &a);
        }
        assert!(t.current().unwrap().deg.abs() < 1e-6);
    }

    #[test]
    fn gaps_and_reboots_start_a_new_epoch() {
        let mut t = YawTrack::default();
        t.feed(1000, &att(10.0, 0.0));
        t.feed(1040, &att(11.0, 0.0));
        let a = t.current().unwrap();
        assert_eq!((a.epoch, a.deg), (0, 1.0));
        t.feed(1040 + MAX_GAP_MS + 1, &att(12.0, 0.0));
        let b = t.current().unwrap();
        assert_eq!((b.epoch, b.deg), (1, 0.0));
        assert!(b.since(&a).is_none());
        t.feed(500, &att(12.0, 0.0));
        assert_eq!(t.current().unwrap().epoch, 2);
        // Bad samples are skipped, not integrated.
        t.feed(540, &att(f64::NAN, 0.0));
        t.feed(580, &att(13.0, f64::INFINITY));
        assert_eq!(t.current().unwrap().t_ms, 500.0);
    }

    #[test]
    fn a_rate_glitch_or_a_jump_starts_a_new_epoch_instead_of_a_wrong_turn() {
        let mut t = YawTrack::default();
        t.feed(0, &att(10.0, 0.0));
        t.feed(40, &att(10.0, 0.0));
        // 40 rad/s passes ATTITUDE's range check; not this one.
        t.feed(80, &att(10.0, 2300.0));
        t.feed(120, &att(10.0, 0.0));
        let d = t.current().unwrap();
        assert_eq!((d.epoch, d.deg), (1, 0.0), "{d:?}");
        // A heading that jumps 90 deg in one sample with no turn.
        t.feed(160, &att(100.0, 0.0));
        let e = t.current().unwrap();
        assert_eq!((e.epoch, e.deg), (2, 0.0), "{e:?}");
        // A filter's small correction is tracked.
        t.feed(200, &att(102.0, 0.0));
        assert_eq!(t.current().unwrap().deg, 2.0);
    }

    #[test]
    fn a_step_across_epochs_has_no_mean() {
        let d = |epoch, deg| YawDrift {
            epoch,
            deg,
            turned_deg: 0.0,
            t_ms: 0.0,
        };
        let mut s = DriftSum::default();
        assert!(s.mean().is_none());
        s.add(Some(d(0, 1.0)));
        s.add(Some(d(0, 3.0)));
        assert_eq!(s.mean().unwrap().deg, 2.0);
        s.add(Some(d(1, 0.0)));
        assert!(s.mean().is_none());
    }
}
