//! What `check-config` says about an airframe. A line each for the mass and
//! motors, the speed model, the direction method and where the numbers come
//! from, and a warning when they are not known to be this vehicle's.

use super::{AirDensity, Airframe, Calibration, DirectionMethod, HeadingSource, SpeedModel};

impl Airframe {
    /// What `check-config` says about the airframe, a line each: mass,
    /// motors and power signal; the speed model with its numbers rounded;
    /// the direction method; and where the numbers come from.
    pub fn summary(&self) -> Vec<String> {
        let layout = match &self.motor_layout {
            Some(name) => format!("{} motors, {name}", self.motors.len()),
            None => {
                let az: Vec<f64> = self.motors.iter().map(|m| m.azimuth_deg).collect();
                format!(
                    "{} motors at {} deg (motor 1 first)",
                    self.motors.len(),
                    list(&az, 1)
                )
            }
        };
        let density = match self.air_density {
            AirDensity::Samples => "air density from the samples".to_string(),
            AirDensity::Isa => "air density from the ISA".to_string(),
            AirDensity::Fixed(v) => format!("air density {} kg/m^3", num(v, 3)),
        };
        let speed = match (self.speed_model, &self.drag) {
            (SpeedModel::Paper, _) => "paper model (eqs. 11-12)".to_string(),
            (SpeedModel::Drag, None) => "drag model, no [speed.drag] yet".to_string(),
            (SpeedModel::Drag, Some(d)) => {
                let mut s = format!(
                    "drag model: C_D A {} m^2, linear {} N/(m/s)",
                    num(d.cd_area_m2, 4),
                    num(d.linear_coeff, 3)
                );
                if d.tilt_coeff != 0.0 {
                    s.push_str(&format!(", tilt term {}", num(d.tilt_coeff, 3)));
                }
                for (what, set) in [("harmonics", &d.harmonics), ("side force", &d.side_harmonics)] {
                    if !set.is_empty() {
                        let orders: Vec<String> = set.iter().map(|h| h.order.to_string()).collect();
                        s.push_str(&format!(", {what} of order {}", orders.join(", ")));
                    }
                }
                if d.model_sd_mps > 0.0 {
                    s.push_str(&format!(", model error {} m/s", num(d.model_sd_mps, 3)));
                }
                s
            }
        };
        let mut direction = self.direction_method.as_str().to_string();
        if self.direction_method == DirectionMethod::Table {
            direction.push_str(&format!(
                " (powers within {} of the spread count as equal)",
                num(self.tie_tolerance, 2)
            ));
        }
        if self.heading_correction_deg != 0.0 || self.heading_correction_sd_deg != 0.0 {
            direction.push_str(&format!(
                ", heading correction {} deg (+- {})",
                num(self.heading_correction_deg, 2),
                num(self.heading_correction_sd_deg, 2)
            ));
        }
        direction.push_str(&format!(
            ", headings from {}",
            match self.heading_source {
                HeadingSource::Autopilot => "the autopilot",
                HeadingSource::Gnss => "the GNSS heading",
                HeadingSource::Auto => "the GNSS heading where present, else the autopilot",
            }
        ));
        let calibration = match self.calibration {
            Some(Calibration::Calibrated) => "calibrated against this vehicle",
            Some(Calibration::Example) => "example numbers from another vehicle",
            Some(Calibration::Uncalibrated) => {
                "uncalibrated: a guess for this vehicle, never fitted in flight"
            }
            None => "not stated (no calibration key)",
        };
        vec![
            format!(
                "airframe: \"{}\", {} kg, {layout}, power signal {}, harder side {}",
                self.name,
                num(self.mass_kg, 3),
                self.power_source.as_str(),
                self.harder_side.as_str()
            ),
            format!("speed: {speed}; {density}"),
            format!("direction: {direction}"),
            format!("calibration: {calibration}"),
        ]
    }

    /// The warning `check-config` gives when the airframe's numbers are not
    /// known to be this vehicle's: its speeds may then be far off, and
    /// nothing in a result would show it.
    pub fn calibration_warning(&self) -> Option<String> {
        const CALIBRATE: &str =
            "calibrate this vehicle (windhover calibrate or self-calibrate) before trusting its speeds";
        let name = &self.name;
        match self.calibration {
            Some(Calibration::Calibrated) => None,
            Some(Calibration::Example) => Some(format!("airframe \"{name}\": example numbers: {CALIBRATE}")),
            Some(Calibration::Uncalibrated) => Some(format!(
                "airframe \"{name}\": uncalibrated numbers (a guess, never fitted in flight): {CALIBRATE}"
            )),
            None => Some(format!(
                "airframe \"{name}\": its file does not say where its numbers come from (no calibration \
                 key): unless they were calibrated against this vehicle, {CALIBRATE}; a file that was says \
                 calibration = \"calibrated\""
            )),
        }
    }
}

/// `v` with at most `decimals` decimals and no trailing zeros ("2", "0.055"),
/// for the lines a person reads (`check-config`).
pub fn num(v: f64, decimals: usize) -> String {
    let s = format!("{:.*}", decimals, v);
    let s = if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    };
    if s == "-0" {
        "0".to_string()
    } else {
        s
    }
}

/// Numbers as a list a person reads: "45, 225, 315, 135".
fn list(v: &[f64], decimals: usize) -> String {
    v.iter().map(|x| num(*x, decimals)).collect::<Vec<_>>().join(", ")
}
