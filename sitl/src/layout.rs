//! Motor layouts: the `vehicle.motors` table of a scenario (a preset or a
//! list), resolved and checked for controllability. A leaf: the scenario
//! and the physics both build on it.

use nalgebra::{Matrix4, Vector3, Vector4};
use serde::Deserialize;

/// A motor layout: a preset name or an explicit list.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(untagged)]
pub enum MotorsSpec {
    /// "quad-x-ardupilot" | "quad-x-px4" | "hexa-x" | "octo-x".
    Preset(String),
    /// Motors in output order (M1 first).
    List(Vec<MotorSpec>),
}

/// One motor of an explicit layout.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MotorSpec {
    /// Azimuth clockwise from the nose, deg.
    pub azimuth_deg: f64,
    /// Spin direction seen from above.
    pub spin: Spin,
}

/// Propeller spin direction seen from above.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Spin {
    /// Clockwise: its reaction torque yaws the body counter-clockwise.
    Cw,
    /// Counter-clockwise: its reaction torque yaws the body clockwise.
    Ccw,
}

impl Default for MotorsSpec {
    fn default() -> Self {
        Self::Preset("quad-x-ardupilot".to_owned())
    }
}

/// A motor layout, M1 first.
#[derive(Debug, Clone, PartialEq)]
pub struct Layout {
    /// Azimuths (deg clockwise from the nose) and spin directions.
    pub motors: Vec<MotorSpec>,
}

fn m(azimuth_deg: f64, spin: Spin) -> MotorSpec {
    MotorSpec { azimuth_deg, spin }
}

impl Layout {
    /// Resolves a preset name or explicit list.
    ///
    /// Presets follow ArduPilot's AP_MotorsMatrix (angles converted to
    /// 0..360 clockwise from the nose). PX4's default quad-x airframe numbers
    /// its motors the same way (1 front-right CCW, 2 rear-left CCW,
    /// 3 front-left CW, 4 rear-right CW), so the two quad presets coincide.
    pub fn from_spec(spec: &MotorsSpec) -> Result<Layout, String> {
        use Spin::{Ccw, Cw};
        let motors = match spec {
            MotorsSpec::Preset(name) => match name.as_str() {
                "quad-x-ardupilot" | "quad-x-px4" | "quad-x" => {
                    vec![m(45.0, Ccw), m(225.0, Ccw), m(315.0, Cw), m(135.0, Cw)]
                }
                "hexa-x" => vec![
                    m(90.0, Cw),
                    m(270.0, Ccw),
                    m(330.0, Cw),
                    m(150.0, Ccw),
                    m(30.0, Ccw),
                    m(210.0, Cw),
                ],
                "octo-x" => vec![
                    m(22.5, Cw),
                    m(202.5, Cw),
                    m(67.5, Ccw),
                    m(157.5, Ccw),
                    m(337.5, Ccw),
                    m(247.5, Ccw),
                    m(292.5, Cw),
                    m(112.5, Cw),
                ],
                other => {
                    return Err(format!(
                        "vehicle.motors: unknown preset {other:?} (expected \"quad-x-ardupilot\", \"quad-x-px4\", \"hexa-x\", \"octo-x\" or a list)"
                    ))
                }
            },
            MotorsSpec::List(list) => list.clone(),
        };
        if motors.len() < 3 || motors.len() > 12 {
            return Err(format!("vehicle.motors: need 3..12 motors, got {}", motors.len()));
        }
        if motors.iter().any(|m| !m.azimuth_deg.is_finite()) {
            return Err("vehicle.motors: azimuth_deg must be finite".into());
        }
        let layout = Layout { motors };
        // Reject layouts that cannot produce all four controls: the
        // allocation's Gram matrix must be well away from singular (a
        // tolerance, because sin(180 deg) is not exactly zero in floating point).
        let gram = allocation_gram(&layout.positions(1.0), &layout.yaw_signs(), 0.016);
        if gram.symmetric_eigenvalues().min() < 1e-6 {
            return Err(
                "vehicle.motors: this layout cannot control roll, pitch, yaw and thrust independently"
                    .to_owned(),
            );
        }
        Ok(layout)
    }

    pub(crate) fn positions(&self, arm_m: f64) -> Vec<Vector3<f64>> {
        self.motors
            .iter()
            .map(|m| {
                let a = m.azimuth_deg.to_radians();
                Vector3::new(arm_m * a.cos(), arm_m * a.sin(), 0.0)
            })
            .collect()
    }

    pub(crate) fn yaw_signs(&self) -> Vec<f64> {
        self.motors
            .iter()
            .map(|m| match m.spin {
                Spin::Ccw => 1.0,
                Spin::Cw => -1.0,
            })
            .collect()
    }
}

/// The Gram matrix of the allocation from motor thrusts to (thrust, roll,
/// pitch, yaw): singular when a layout cannot control all four.
pub(crate) fn allocation_gram(pos: &[Vector3<f64>], yaw: &[f64], kq: f64) -> Matrix4<f64> {
    let mut g = Matrix4::zeros();
    for (p, s) in pos.iter().zip(yaw) {
        let col = Vector4::new(1.0, -p.y, p.x, kq * s);
        g += col * col.transpose();
    }
    g
}
