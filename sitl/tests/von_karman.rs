//! The von Kármán turbulence against its spectra: the variance, the
//! inertial subrange's r^(2/3) structure function and the EDR it implies,
//! isotropy across the wind; the field the vehicle meets in flight, what it
//! met over a window and the truth file; and the Dryden default left
//! exactly as it was. The spectral tests sample the field directly, not a
//! flight.

use nalgebra::Vector3;
use windhover_sitl::atmosphere::{self, Dryden, Turbulence, VonKarman};
use windhover_sitl::scenario::{TurbulenceModel, WindConfig};
use windhover_sitl::{realised_turbulence, RealisedTurbulence, Scenario, Sim, StopReason, PHYSICS_HZ};

fn von_karman(sigma: f64, length_m: f64) -> WindConfig {
    WindConfig {
        turbulence_model: TurbulenceModel::VonKarman,
        turbulence_sd_mps: sigma,
        turbulence_length_m: length_m,
        ..Default::default()
    }
}

/// Mean square increment of `x` over `lag` samples.
fn structure(x: &[f64], lag: usize) -> f64 {
    x.windows(lag + 1).map(|p| (p[lag] - p[0]).powi(2)).sum::<f64>() / (x.len() - lag) as f64
}

/// Least-squares slope of ln y against ln x.
fn log_slope(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = points.iter().map(|(x, y)| (x.ln(), y.ln())).unzip();
    let (mx, my) = (lx.iter().sum::<f64>() / n, ly.iter().sum::<f64>() / n);
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

/// Over 1000 L of air the variance of each component is the key's sigma^2
/// (10 %); the modes carry the spectrum between their wavenumber limits,
/// 1 % short of sigma^2 at L = 100 m.
#[test]
fn the_realised_sigma_over_a_long_stretch_is_the_keys() {
    let (sigma, l) = (1.2, 100.0);
    let vk = VonKarman::new(&von_karman(sigma, l), 11);
    // Every L/10: a coarse sampling aliases the short waves but leaves each
    // mode's variance as it is.
    let n = 10_000;
    let xs: Vec<Vector3<f64>> = (0..n).map(|i| vk.sample(i as f64 * 0.1 * l, 0.0, 0.0)).collect();
    for (axis, name) in ["u", "v", "w"].iter().enumerate() {
        let mean = xs.iter().map(|x| x[axis]).sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x[axis] - mean).powi(2)).sum::<f64>() / n as f64;
        let sd = var.sqrt();
        assert!(
            (sd / sigma - 1.0).abs() < 0.1,
            "sigma_{name} {sd:.3} against {sigma}"
        );
    }
    let t = vk.truth();
    assert_eq!(
        (t.sigma_u_mps, t.sigma_v_mps, t.sigma_w_mps),
        (sigma, sigma, sigma)
    );
    for resolved in [
        t.resolved_sigma_u_mps,
        t.resolved_sigma_v_mps,
        t.resolved_sigma_w_mps,
    ] {
        assert!(
            (resolved / sigma - 0.995).abs() < 0.003,
            "resolved sigma {resolved:.4} against {sigma}"
        );
    }
    assert!((t.tke_m2_s2 - 1.5 * sigma * sigma).abs() < 1e-12);
}

/// A vertical sigma of its own scales w and only w: u and v are the same
/// draws as the isotropic field's, and the truth's sigma_w and TKE follow.
#[test]
fn a_vertical_sigma_scales_the_vertical_component_alone() {
    let (sigma, l, sigma_w) = (1.2, 100.0, 0.6);
    let iso = VonKarman::new(&von_karman(sigma, l), 11);
    let cfg = WindConfig {
        turbulence_vertical_sd_mps: Some(sigma_w),
        ..von_karman(sigma, l)
    };
    let low = VonKarman::new(&cfg, 11);
    for i in 0..200 {
        let (s, y, z) = (i as f64 * 3.7, i as f64 * 0.3, -(i as f64) * 0.1);
        let (a, b) = (iso.sample(s, y, z), low.sample(s, y, z));
        assert_eq!((a.x, a.y), (b.x, b.y), "u and v at {s} m");
        assert!((b.z - a.z * sigma_w / sigma).abs() < 1e-12, "w at {s} m");
    }
    let t = low.truth();
    assert_eq!(
        (t.sigma_u_mps, t.sigma_v_mps, t.sigma_w_mps),
        (sigma, sigma, sigma_w)
    );
    assert!((t.tke_m2_s2 - (sigma * sigma + 0.5 * sigma_w * sigma_w)).abs() < 1e-12);
    assert!((t.resolved_sigma_w_mps / t.resolved_sigma_u_mps - sigma_w / sigma).abs() < 0.05);
}

/// In the inertial subrange (0.5 m << r << L) the second-order structure
/// function grows as r^(2/3) (fitted slope 0.67 +- 0.1), and its level,
/// D_LL(r) = C2 (epsilon r)^(2/3) with C2 = 2.0 for u along the wind and
/// 4/3 of that for v and w, gives back the truth's EDR within 20 %.
#[test]
fn the_structure_function_has_an_inertial_subrange() {
    let (sigma, l) = (1.0, 100.0);
    let vk = VonKarman::new(&von_karman(sigma, l), 5);
    let truth = vk.truth();
    let ds = 0.25;
    let n = 16_000; // 40 L of air
    let xs: Vec<Vector3<f64>> = (0..n).map(|i| vk.sample(i as f64 * ds, 0.0, 0.0)).collect();
    // r = 2, 4, 8, 16 m.
    let lags = [8usize, 16, 32, 64];
    for (axis, c2) in [(0, 2.0), (1, 2.0 * 4.0 / 3.0), (2, 2.0 * 4.0 / 3.0)] {
        let x: Vec<f64> = xs.iter().map(|v| v[axis]).collect();
        let d: Vec<(f64, f64)> = lags
            .iter()
            .map(|&lag| (lag as f64 * ds, structure(&x, lag)))
            .collect();
        let slope = log_slope(&d);
        assert!(
            (slope - 2.0 / 3.0).abs() < 0.1,
            "axis {axis}: D(r) grows as r^{slope:.3}, not r^(2/3): {d:?}"
        );
        let level = d.iter().map(|(r, dr)| dr / r.powf(2.0 / 3.0)).sum::<f64>() / d.len() as f64;
        let edr = (level / c2).sqrt();
        assert!(
            (edr / truth.edr_m23_s - 1.0).abs() < 0.2,
            "axis {axis}: EDR {edr:.4} from D(r), truth {:.4}",
            truth.edr_m23_s
        );
    }
    // The truth's own arithmetic: epsilon = 0.7118 sigma^3 / L, EDR its cube root.
    assert!((truth.epsilon_m2_s3 / (0.7118 * sigma.powi(3) / l) - 1.0).abs() < 1e-3);
    assert!((truth.edr_m23_s.powi(3) / truth.epsilon_m2_s3 - 1.0).abs() < 1e-12);
}

/// Across the wind and vertically the field decorrelates as isotropic
/// turbulence does: in the inertial subrange an increment of u across the
/// separation is 4/3 of one along it (averaged over four fields, 2..8 m,
/// both cross directions; one field's random transverse wavenumbers leave
/// it within about 1.15..1.65).
#[test]
fn increments_across_the_wind_are_four_thirds_of_those_along_it() {
    let l = 100.0;
    let ds = 0.5;
    let n = 4_000; // 20 L of air
    let lags = [4usize, 8, 16];
    let mut ratios = Vec::new();
    for seed in 1..=4 {
        let vk = VonKarman::new(&von_karman(1.0, l), seed);
        let u = |y: f64, z: f64| -> Vec<f64> { (0..n).map(|i| vk.sample(i as f64 * ds, y, z).x).collect() };
        let base = u(0.0, 0.0);
        for &lag in &lags {
            let r = lag as f64 * ds;
            let along = structure(&base, lag);
            for (y, z) in [(r, 0.0), (0.0, r)] {
                let across = u(y, z)
                    .iter()
                    .zip(&base)
                    .map(|(a, b)| (a - b).powi(2))
                    .sum::<f64>()
                    / n as f64;
                ratios.push(across / along);
            }
        }
    }
    let mean = ratios.iter().sum::<f64>() / ratios.len() as f64;
    assert!(
        (1.1..1.6).contains(&mean),
        "D_NN / D_LL = {mean:.3} (isotropy: 4/3); {ratios:.3?}"
    );
}

fn flight(seed: u64) -> Scenario {
    let text = format!(
        "[wind]\nspeed_mps = 8\nfrom_deg = 240\nturbulence_model = \"von_karman\"\n\
         turbulence_sd_mps = 0.8\nturbulence_length_m = 20\n[run]\nseed = {seed}\n"
    );
    Scenario::from_toml_str(&text, "von-karman.toml").unwrap_or_else(|e| panic!("{e}"))
}

/// In flight the wind at the vehicle is the mean wind plus the frozen field
/// where the vehicle's air is (carried downwind at the mean wind, moved
/// with the vehicle's own motion), and over 290 s (116 L of air) what it
/// met has the model's sigmas (25 %) round the mean wind.
#[test]
fn the_vehicle_meets_the_field_where_its_air_is() {
    let mut sim = Sim::new(flight(3)).unwrap();
    let truth = sim.turbulence_truth().expect("a von Kármán truth");
    let mean = atmosphere::wind_vector(8.0, 240.0);
    let (c, s) = (mean.x / 8.0, mean.y / 8.0);
    let mut states = Vec::new();
    for _ in 0..3000 {
        sim.step(0.1);
        while sim.poll_outgoing().is_some() {}
        let t = sim.truth();
        let Turbulence::VonKarman(vk) = sim.turbulence() else {
            panic!("the scenario asks for von Kármán");
        };
        let [along, across, down] = vk.air_position_m();
        let f = vk.sample(along, across, down);
        let expect = Vector3::new(c * f.x - s * f.y, s * f.x + c * f.y, f.z);
        let turb = Vector3::new(t.wind_n_mps, t.wind_e_mps, t.wind_d_mps) - mean;
        assert!(
            (turb - expect).norm() < 1e-9,
            "t {:.1}: wind at the vehicle {turb:?}, field {expect:?}",
            t.t_s
        );
        states.push(t);
    }
    let Turbulence::VonKarman(vk) = sim.turbulence() else {
        unreachable!()
    };
    // 300 s at 8 m/s: the air at the vehicle is 2400 m upwind in the field
    // (the vehicle holds its position within a few metres).
    let [along, _, down] = vk.air_position_m();
    assert!(
        (along + 2400.0).abs() < 10.0,
        "along-wind position in the field {along:.1} m"
    );
    assert!((down + 20.0).abs() < 3.0, "depth in the field {down:.1} m");

    // States every 0.1 s from 0.1 s: 10.0 ..= 300.0 s (the margins keep
    // the ends in whatever the clock's rounding).
    let met = realised_turbulence(&states, 9.95, 300.05).expect("states in the window");
    assert_eq!(met.samples, 2901);
    assert!((met.mean_speed_mps - 8.0).abs() < 0.5, "{met:?}");
    assert!((met.mean_from_deg - 240.0).abs() < 5.0, "{met:?}");
    for (name, sd, model) in [
        ("u", met.sigma_u_mps, truth.sigma_u_mps),
        ("v", met.sigma_v_mps, truth.sigma_v_mps),
        ("w", met.sigma_w_mps, truth.sigma_w_mps),
    ] {
        assert!(
            (sd / model - 1.0).abs() < 0.25,
            "sigma_{name} met {sd:.3}, model {model}"
        );
    }
    let tke = 0.5 * (met.var_u_m2_s2 + met.var_v_m2_s2 + met.var_w_m2_s2);
    assert!((met.tke_m2_s2 - tke).abs() < 1e-12);

    // The same seed flies the same air.
    let mut again = Sim::new(flight(3)).unwrap();
    again.step(20.0);
    assert_eq!(again.truth().wind_n_mps, states[199].wind_n_mps);
}

/// The window's variances are in the axes of its mean wind.
#[test]
fn realised_turbulence_is_in_the_mean_winds_axes() {
    let mean = atmosphere::wind_vector(5.0, 240.0);
    let (c, s) = (mean.x / 5.0, mean.y / 5.0);
    let samples = (0..100).map(|i| {
        let sign = if i % 2 == 0 { 1.0 } else { -1.0 };
        let (u, v, w) = (sign, 0.5 * sign, -0.2 * sign);
        (
            i as f64 * 0.1,
            [mean.x + c * u - s * v, mean.y + s * u + c * v, w],
        )
    });
    let r = RealisedTurbulence::from_samples(samples, 0.0, 100.0).unwrap();
    assert_eq!(r.samples, 100);
    assert!((r.mean_speed_mps - 5.0).abs() < 1e-12, "{r:?}");
    assert!((r.mean_from_deg - 240.0).abs() < 1e-9, "{r:?}");
    assert!((r.var_u_m2_s2 - 1.0).abs() < 1e-12, "{r:?}");
    assert!((r.var_v_m2_s2 - 0.25).abs() < 1e-12, "{r:?}");
    assert!((r.var_w_m2_s2 - 0.04).abs() < 1e-12, "{r:?}");
    assert!((r.tke_m2_s2 - 0.645).abs() < 1e-12, "{r:?}");
    assert!(RealisedTurbulence::from_samples([(0.0, [1.0, 0.0, 0.0])], 0.0, 1.0).is_none());
}

/// The default run is bit for bit the Dryden generator stepped on its own
/// stream (process 1 of the run seed, as the simulator derives it): no von
/// Kármán field is built, so its stream is never drawn from, and naming
/// the default model changes nothing.
#[test]
fn the_dryden_default_is_untouched() {
    let scenario = Scenario::default();
    assert_eq!(scenario.wind.turbulence_model, TurbulenceModel::Dryden);
    let mut sim = Sim::new(scenario.clone()).unwrap();
    assert!(sim.turbulence_truth().is_none());
    assert!(matches!(sim.turbulence(), Turbulence::Dryden(_)));
    // The simulator's sub_seed(run.seed, 1).
    let stream = scenario
        .run
        .seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(1);
    let mut dryden = Dryden::new(&scenario.wind, stream);
    let mean = atmosphere::wind_vector(scenario.wind.speed_mps, scenario.wind.from_deg);
    let dt = 1.0 / PHYSICS_HZ;
    // At 20 m the turbulence is not faded, and there are no gusts: the
    // simulator's own sum, mean + turbulence x fade + gusts.
    let (fade, gusts) = (1.0_f64, Vector3::<f64>::zeros());
    for step in 0..2000 {
        sim.step(dt);
        while sim.poll_outgoing().is_some() {}
        let turb = dryden.step(dt, &mean);
        let expect = mean + turb * fade + gusts;
        let t = sim.truth();
        assert_eq!(
            [t.wind_n_mps, t.wind_e_mps, t.wind_d_mps],
            [expect.x, expect.y, expect.z],
            "step {step}"
        );
    }
    let named = Scenario::from_toml_str("[wind]\nturbulence_model = \"dryden\"\n", "d.toml").unwrap();
    let (mut a, mut b) = (Sim::new(Scenario::default()).unwrap(), Sim::new(named).unwrap());
    a.step(10.0);
    b.step(10.0);
    assert_eq!(a.truth(), b.truth());
}

/// With von Kármán the truth file opens with the model's truth.
#[tokio::test]
async fn the_truth_file_opens_with_the_model_truth() {
    let dir = std::env::temp_dir().join(format!("windhover-sitl-von-karman-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("truth.jsonl");
    let mut s = flight(2);
    s.run.speedup = 50.0;
    s.run.duration_s = Some(0.5);
    let server = windhover_sitl::bind(s, "udpin:127.0.0.1:0").await.unwrap();
    let summary = server
        .run(Some(path.clone()), std::future::pending::<()>())
        .await
        .unwrap();
    assert_eq!(summary.reason, StopReason::Duration);
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<serde_json::Value> = text.lines().map(|l| serde_json::from_str(l).unwrap()).collect();
    let first = &lines[0];
    assert_eq!(first["kind"], "turbulence");
    assert_eq!(first["model"], "von_karman");
    assert_eq!(first["sigma_u_mps"], 0.8);
    assert_eq!(first["length_m"], 20.0);
    let eps = first["epsilon_m2_s3"].as_f64().unwrap();
    assert!(
        (eps / (0.7118 * 0.8f64.powi(3) / 20.0) - 1.0).abs() < 1e-3,
        "{first}"
    );
    let edr = first["edr_m23_s"].as_f64().unwrap();
    assert!((edr - eps.cbrt()).abs() < 1e-12, "{first}");
    assert!(lines[1..].iter().all(|l| l["kind"] != "turbulence"));
    assert!(lines.iter().filter(|l| l["kind"] == "state").count() >= 5);
    std::fs::remove_dir_all(&dir).ok();
}
