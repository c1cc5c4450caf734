//! Ground truth for tests and the `--truth` file: what really happened, as
//! opposed to what the autopilot reported.
//!
//! The truth file is JSON lines. Each line is an object with `"kind"`:
//! `"turbulence"` (a [`TurbulenceTruth`], once, first, with the von Kármán
//! model only), `"state"` (a [`TruthState`], every 0.1 s of simulated time)
//! or `"command"` (a [`TruthEvent`], for every command or setpoint received).
//!
//! [`realised_turbulence`] (or [`RealisedTurbulence::from_samples`] for a
//! truth file's state lines) gives what the vehicle met over a window, to
//! set beside the model's [`TurbulenceTruth`] and an estimate.

use serde::Serialize;

/// The true state of vehicle and air at one instant.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TruthState {
    /// Simulated seconds since start.
    pub t_s: f64,
    /// Latitude, deg.
    pub lat_deg: f64,
    /// Longitude, deg.
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_m_msl: f64,
    /// Height above the start point, m.
    pub alt_m_rel: f64,
    /// Position north of the start point, m.
    pub north_m: f64,
    /// Position east of the start point, m.
    pub east_m: f64,
    /// Ground velocity north, m/s.
    pub vn_mps: f64,
    /// Ground velocity east, m/s.
    pub ve_mps: f64,
    /// Ground velocity down, m/s.
    pub vd_mps: f64,
    /// True wind at the vehicle (mean + turbulence + gusts), north component (where the air goes), m/s.
    pub wind_n_mps: f64,
    /// True wind at the vehicle, east component, m/s.
    pub wind_e_mps: f64,
    /// True wind at the vehicle, down component, m/s.
    pub wind_d_mps: f64,
    /// Horizontal speed of the true wind at the vehicle, m/s.
    pub wind_speed_mps: f64,
    /// Where the true wind at the vehicle blows from, deg clockwise from north, [0, 360).
    pub wind_from_deg: f64,
    /// Mean wind (no turbulence, no gusts) at the vehicle's height, speed, m/s.
    pub mean_wind_speed_mps: f64,
    /// Mean wind at the vehicle's height, from-direction, deg, [0, 360).
    pub mean_wind_from_deg: f64,
    /// True roll, deg.
    pub roll_deg: f64,
    /// True pitch, deg.
    pub pitch_deg: f64,
    /// True heading, deg clockwise from north, [0, 360).
    pub yaw_deg: f64,
    /// Angle of the body's thrust axis (body -z) from the vertical, deg.
    pub tilt_deg: f64,
    /// Angle of the rotors' total force from the vertical, deg: differs from
    /// `tilt_deg` by the flapping lean and the H-force.
    pub thrust_tilt_deg: f64,
    /// Electrical power of each motor, W (M1 first).
    pub motor_power_w: Vec<f64>,
    /// Thrust of each rotor, N.
    pub motor_thrust_n: Vec<f64>,
    /// Rotor speed of each motor, rpm.
    pub motor_rpm: Vec<f64>,
    /// Flight mode by name ("GUIDED", "LOITER", "HOLD", ...).
    pub mode: String,
    /// Motors armed.
    pub armed: bool,
    /// Resting on the ground.
    pub on_ground: bool,
    /// Air density at the vehicle, kg/m^3.
    pub air_density_kg_m3: f64,
    /// Battery terminal voltage, V.
    pub battery_v: f64,
    /// Battery current, A.
    pub battery_a: f64,
}

/// A command or setpoint received from the companion, and what was done with it.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TruthEvent {
    /// Simulated seconds since start.
    pub t_s: f64,
    /// Sender's system id.
    pub from_system: u32,
    /// Sender's component id.
    pub from_component: u8,
    /// Command or message name ("MAV_CMD_CONDITION_YAW", "SET_POSITION_TARGET_LOCAL_NED", ...).
    pub command: String,
    /// Its parameters (param1..param7 for commands; the message's fields by
    /// name for setpoints), NaN written as null.
    pub params: serde_json::Value,
    /// The MAV_RESULT sent back ("MAV_RESULT_ACCEPTED", ...), or "APPLIED" /
    /// "IGNORED" for setpoints, which MAVLink does not acknowledge.
    pub result: String,
}

/// The von Kármán turbulence's parameters and what its spectra imply: the
/// truth an estimate of turbulence intensity or eddy dissipation is judged
/// against. The spectra and the constants are set out at
/// `atmosphere::VonKarman`; the field is isotropic, so the three sigmas are
/// the scenario's `wind.turbulence_sd_mps`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct TurbulenceTruth {
    /// `"von_karman"`.
    pub model: String,
    /// Integral length scale L of all three components, m.
    pub length_m: f64,
    /// Along-wind sigma of the spectrum, m/s.
    pub sigma_u_mps: f64,
    /// Cross-wind sigma, m/s.
    pub sigma_v_mps: f64,
    /// Vertical sigma, m/s.
    pub sigma_w_mps: f64,
    /// Turbulent kinetic energy per unit mass, (sigma_u^2 + sigma_v^2 + sigma_w^2) / 2, m^2/s^2.
    pub tke_m2_s2: f64,
    /// Eddy dissipation rate epsilon from the inertial-subrange asymptote of
    /// the along-wind spectrum, F_u(k) -> C1 epsilon^(2/3) k^(-5/3) with
    /// C1 = (18/55) C: [sigma^2 (2L/pi) (a L)^(-5/3) / C1]^(3/2) = 0.7118
    /// sigma^3 / L, a = 1.339, m^2/s^3.
    pub epsilon_m2_s3: f64,
    /// Eddy dissipation rate as aviation reports it, EDR = epsilon^(1/3), m^(2/3)/s.
    pub edr_m23_s: f64,
    /// Kolmogorov's constant C of the energy spectrum behind epsilon (1.5):
    /// the longitudinal structure function is D_LL(r) = C2 (epsilon r)^(2/3)
    /// with C2 = 4.018 (18/55) C = 1.97.
    pub kolmogorov_c: f64,
    /// Along-wind sigma the field's modes carry, m/s: the spectrum's
    /// variance between `k_min_rad_m` and `k_max_rad_m`, to which the
    /// variance over a long stretch of air converges (0.5 to 3.5 % of the
    /// variance lies outside, the more the shorter L: 1 % at L = 100 m).
    pub resolved_sigma_u_mps: f64,
    /// Cross-wind sigma the modes carry, m/s.
    pub resolved_sigma_v_mps: f64,
    /// Vertical sigma the modes carry, m/s.
    pub resolved_sigma_w_mps: f64,
    /// Lowest along-wind wavenumber of the modes (0.01 / L), rad/m.
    pub k_min_rad_m: f64,
    /// Highest wavenumber of the modes (a 0.5 m wavelength), rad/m.
    pub k_max_rad_m: f64,
    /// Fourier modes per component.
    pub modes_per_component: usize,
}

/// What the vehicle met over a window: the variances of the true wind at
/// the vehicle (mean + turbulence + gusts, as [`TruthState`] carries it),
/// in the axes of the window's mean wind. Everything that moved the wind
/// at the vehicle within the window counts, so a gust, or a climb through
/// a shear, adds to them as turbulence does.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct RealisedTurbulence {
    /// Samples in the window.
    pub samples: usize,
    /// Horizontal speed of the window's mean wind, m/s.
    pub mean_speed_mps: f64,
    /// Where the window's mean wind blows from, deg, [0, 360) (0 in a calm).
    pub mean_from_deg: f64,
    /// Variance along the window's mean wind, m^2/s^2.
    pub var_u_m2_s2: f64,
    /// Variance across it (horizontal), m^2/s^2.
    pub var_v_m2_s2: f64,
    /// Variance of the vertical component, m^2/s^2.
    pub var_w_m2_s2: f64,
    /// Their square roots, m/s.
    pub sigma_u_mps: f64,
    /// Cross-wind sigma, m/s.
    pub sigma_v_mps: f64,
    /// Vertical sigma, m/s.
    pub sigma_w_mps: f64,
    /// (var_u + var_v + var_w) / 2, m^2/s^2.
    pub tke_m2_s2: f64,
}

impl RealisedTurbulence {
    /// From wind samples `(t_s, [north, east, down])` (NED, where the air
    /// goes, m/s), those with `from_s <= t_s <= to_s`; None with fewer
    /// than two. Variances are about the window's means, over the samples'
    /// count.
    pub fn from_samples(
        samples: impl IntoIterator<Item = (f64, [f64; 3])>,
        from_s: f64,
        to_s: f64,
    ) -> Option<Self> {
        let sel: Vec<[f64; 3]> = samples
            .into_iter()
            .filter(|(t, _)| (from_s..=to_s).contains(t))
            .map(|(_, w)| w)
            .collect();
        if sel.len() < 2 {
            return None;
        }
        let n = sel.len() as f64;
        let mut mean = [0.0_f64; 3];
        for w in &sel {
            for (m, x) in mean.iter_mut().zip(w) {
                *m += x / n;
            }
        }
        let speed = mean[0].hypot(mean[1]);
        // Along-wind axis (c, s) where the mean air goes; north in a calm.
        let (c, s) = if speed > 1e-9 {
            (mean[0] / speed, mean[1] / speed)
        } else {
            (1.0, 0.0)
        };
        let (mut var_u, mut var_v, mut var_w) = (0.0, 0.0, 0.0);
        for w in &sel {
            let (dn, de, dd) = (w[0] - mean[0], w[1] - mean[1], w[2] - mean[2]);
            let (u, v) = (c * dn + s * de, -s * dn + c * de);
            var_u += u * u / n;
            var_v += v * v / n;
            var_w += dd * dd / n;
        }
        let mean_from_deg = if speed > 1e-9 {
            (-mean[1]).atan2(-mean[0]).to_degrees().rem_euclid(360.0) % 360.0
        } else {
            0.0
        };
        Some(Self {
            samples: sel.len(),
            mean_speed_mps: speed,
            mean_from_deg,
            var_u_m2_s2: var_u,
            var_v_m2_s2: var_v,
            var_w_m2_s2: var_w,
            sigma_u_mps: var_u.sqrt(),
            sigma_v_mps: var_v.sqrt(),
            sigma_w_mps: var_w.sqrt(),
            tke_m2_s2: 0.5 * (var_u + var_v + var_w),
        })
    }
}

/// What the vehicle met over simulated times [from_s, to_s], from truth
/// states (as tests collect them, every 0.1 s); None with fewer than two
/// states in the window.
pub fn realised_turbulence(states: &[TruthState], from_s: f64, to_s: f64) -> Option<RealisedTurbulence> {
    RealisedTurbulence::from_samples(
        states
            .iter()
            .map(|s| (s.t_s, [s.wind_n_mps, s.wind_e_mps, s.wind_d_mps])),
        from_s,
        to_s,
    )
}

/// One line of the truth file.
#[derive(Debug, Clone, Serialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum TruthLine<'a> {
    /// The turbulence model's truth (von Kármán only), the file's first line.
    Turbulence(&'a TurbulenceTruth),
    /// A state sample.
    State(&'a TruthState),
    /// A received command.
    Command(&'a TruthEvent),
}
