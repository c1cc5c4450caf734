//! Calibration judged on turns that our simulator did not fly: ArduCopter
//! SITL's own physics, recorded by `record_ardupilot_turns` in
//! tests/firmware.rs into `tests/data/ardupilot-turns.jsonl.gz` (both quad
//! frames, steady and turbulent wind, 1-12 m/s, 16 and 5 steps, the wind
//! the firmware was told to blow as the reference).
//!
//! Shared by the accuracy bench (its "recorded ArduPilot SITL" tables) and
//! `tests/calibrate_recorded.rs` (which holds the selection to them);
//! each uses a part of it.
#![allow(dead_code)]

use std::io::Read as _;
use std::path::Path;

use windhover::airframe::{Airframe, DirectionMethod, SpeedModel};
use windhover::calibrate::{calibrate_spec, default_orders, select, FitSpec, RefTurn, TiltTerm};
use windhover::estimator::{estimate, Options};

/// The recorded turns, the gzipped JSON lines.
pub const FIXTURE: &str = "tests/data/ardupilot-turns.jsonl.gz";

/// The airframe the turns were flown and are calibrated with: ArduCopter
/// SITL's 3 kg quad (both frames have its mass); its drag is what the
/// calibrations fit.
pub const AIRFRAME: &str = "config/airframes/ardupilot-sitl-quad.toml";

/// One recorded turn.
#[derive(Debug, Clone)]
pub struct Recorded {
    /// "+" or "x".
    pub frame: String,
    /// SIM_WIND_TURB, m/s.
    pub turbulence_mps: f64,
    /// The turn with its reference wind.
    pub turn: RefTurn,
}

/// Every recorded turn, in the order recorded.
pub fn load(root: &Path) -> Result<Vec<Recorded>, String> {
    let path = root.join(FIXTURE);
    let bytes = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut text = String::new();
    flate2::read::GzDecoder::new(&bytes[..])
        .read_to_string(&mut text)
        .map_err(|e| format!("{}: {e}", path.display()))?;
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, l)| {
            let v: serde_json::Value = serde_json::from_str(l).map_err(|e| format!("line {}: {e}", i + 1))?;
            let num = |k: &str| v[k].as_f64().ok_or(format!("line {}: no {k}", i + 1));
            let text = |k: &str| {
                v[k].as_str()
                    .map(str::to_string)
                    .ok_or(format!("line {}: no {k}", i + 1))
            };
            let steps = windhover::samples::parse_csv(&text("samples_csv")?, 4)
                .map_err(|e| format!("line {}: {e}", i + 1))?;
            Ok(Recorded {
                frame: text("frame")?,
                turbulence_mps: num("turbulence_mps")?,
                turn: RefTurn {
                    name: text("name")?,
                    steps,
                    speed_mps: num("speed_mps")?,
                    from_deg: num("from_deg")?,
                },
            })
        })
        .collect()
}

/// The uncalibrated airframe (its drag table removed).
pub fn airframe(root: &Path) -> Result<(Airframe, String), String> {
    let path = root.join(AIRFRAME);
    let text = std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let af = Airframe::from_str_uncalibrated(&path, &text).map_err(|e| e.to_string())?;
    Ok((af, text))
}

/// A model a calibration can be made with.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    /// Chosen by `calibrate::select` (what `windhover calibrate` does).
    Selected,
    /// Forced: (linear, tilt held at -1 or fitted or 0, with the default harmonic orders).
    Forced {
        /// The linear term fitted.
        linear: bool,
        /// 0: gamma 0; 1: held at -1; 2: fitted.
        tilt: u8,
        /// With the default harmonic orders (else none).
        harmonics: bool,
    },
}

impl Model {
    /// Every model the tables compare, the selection first.
    pub fn all() -> Vec<Model> {
        let mut v = vec![Model::Selected];
        for harmonics in [false, true] {
            for (linear, tilt) in [(false, 0), (true, 0), (true, 1), (true, 2)] {
                v.push(Model::Forced {
                    linear,
                    tilt,
                    harmonics,
                });
            }
        }
        v
    }

    /// The plain model every other is compared with: quadratic plus
    /// linear, no harmonics (`--model linear --harmonics 0`).
    pub const PLAIN: Model = Model::Forced {
        linear: true,
        tilt: 0,
        harmonics: false,
    };

    /// The spec this model fits to `turns`.
    fn spec(self, af: &Airframe, turns: &[RefTurn]) -> Option<FitSpec> {
        match self {
            Model::Selected => None,
            Model::Forced {
                linear,
                tilt,
                harmonics,
            } => Some(FitSpec {
                orders: if harmonics {
                    default_orders(af, turns)
                } else {
                    Vec::new()
                },
                tilt: tilt_term(tilt),
                linear,
                even_split: false,
            }),
        }
    }

    /// The row label.
    pub fn label(self) -> String {
        match self {
            Model::Selected => "selected (`windhover calibrate`)".into(),
            Model::Forced {
                linear,
                tilt,
                harmonics,
            } => {
                let mut s = FitSpec {
                    orders: Vec::new(),
                    tilt: tilt_term(tilt),
                    linear,
                    even_split: false,
                }
                .label();
                if harmonics {
                    s.push_str(", default harmonics");
                }
                s
            }
        }
    }
}

/// The tilt term a `Model::Forced` names: 0 held at 0, 1 held at -1, else fitted.
fn tilt_term(tilt: u8) -> TiltTerm {
    match tilt {
        0 => TiltTerm::Held(0.0),
        1 => TiltTerm::Held(windhover::airframe::CROSS_FLOW_TILT_COEFF),
        _ => TiltTerm::Fitted,
    }
}

/// One calibration's airframe and the model label it used.
pub fn calibrate(af: &Airframe, model: Model, turns: &[RefTurn]) -> Option<(Airframe, String)> {
    let (cal, label) = match model.spec(af, turns) {
        None => {
            let (cal, sel) = select(af, turns).ok()?;
            (cal, sel.scores[sel.chosen].spec.label())
        }
        Some(spec) => (calibrate_spec(af, turns, &spec).ok()?, spec.label()),
    };
    let mut a = af.clone();
    a.drag = Some(cal.drag);
    Some((a, label))
}

/// A held-out turn under a calibrated airframe: speed error, m/s, the
/// point's own speed_se_mps (with the calibration's model_sd_mps), and
/// the turn's scatter alone (without it).
#[derive(Debug, Clone, Copy)]
pub struct Heldout {
    /// Estimated minus reference speed, m/s.
    pub error_mps: f64,
    /// The speed standard error the point reports, m/s.
    pub se_mps: f64,
    /// The same without the calibration's term, m/s.
    pub scatter_se_mps: f64,
}

/// `turn` estimated with `af` as the daemon would (drag + tilt).
pub fn held_out(af: &Airframe, turn: &RefTurn) -> Option<Heldout> {
    let opts = Options {
        speed_model: SpeedModel::Drag,
        direction_method: DirectionMethod::Tilt,
    };
    let e = estimate(af, &turn.steps, opts).ok()?;
    let model = af.drag.as_ref().map_or(0.0, |d| d.model_sd_mps);
    let se = e.speed_se_mps;
    Some(Heldout {
        error_mps: e.speed_mps - turn.speed_mps,
        se_mps: se,
        scatter_se_mps: (se * se - model * model).max(0.0).sqrt(),
    })
}

/// Calibration set sizes the bench and the test judge.
pub const SIZES: [usize; 3] = [2, 3, 5];

/// Calibration sets per frame and size.
pub const SETS: usize = 40;

/// The bench's calibration sets of `SIZES[k]` turns from `pool`: the same
/// sets in the bench's table and in the test that holds the selection to it.
pub fn bench_sets(pool: &[usize], k: usize) -> Vec<Vec<usize>> {
    subsets(pool, SIZES[k], SETS, 0x9e37_79b9 + k as u64)
}

/// The calibration sets of `n` turns drawn from `pool` (indices), `count`
/// of them, reproducibly (a fixed xorshift sequence), each set distinct.
pub fn subsets(pool: &[usize], n: usize, count: usize, seed: u64) -> Vec<Vec<usize>> {
    let mut x = seed.max(1);
    let mut next = move || {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x
    };
    let mut out: Vec<Vec<usize>> = Vec::new();
    let mut tries = 0;
    while out.len() < count && tries < 100 * count && n <= pool.len() {
        tries += 1;
        let mut set: Vec<usize> = Vec::new();
        while set.len() < n {
            let c = pool[(next() % pool.len() as u64) as usize];
            if !set.contains(&c) {
                set.push(c);
            }
        }
        set.sort_unstable();
        if !out.contains(&set) {
            out.push(set);
        }
    }
    out
}

/// How one model fares over the calibration sets of one size.
#[derive(Debug, Clone, Default)]
pub struct Fared {
    /// Per calibration set, the held-out turns' speed RMSE, m/s.
    pub rmse: Vec<f64>,
    /// Every held-out error, m/s, and its reported se.
    pub errors: Vec<(f64, f64)>,
    /// The held-out turns' own scatter (the se without the calibration's
    /// term), per set: their RMS, m/s.
    pub scatter: Vec<f64>,
    /// Per calibration set, the held-out 16-step turns flown as 4-step
    /// turns (every 4th step): their speed RMSE, m/s.
    pub rmse4: Vec<f64>,
    /// Calibrations that failed.
    pub failed: usize,
    /// The models chosen, with how often.
    pub chosen: Vec<(String, usize)>,
}

impl Fared {
    /// Mean over the sets of their RMSE.
    pub fn mean_rmse(&self) -> f64 {
        self.rmse.iter().sum::<f64>() / self.rmse.len().max(1) as f64
    }

    /// The fraction of held-out errors within `k` reported se.
    pub fn coverage(&self, k: f64) -> f64 {
        let n = self.errors.len().max(1) as f64;
        self.errors.iter().filter(|(e, se)| e.abs() <= k * se).count() as f64 / n
    }

    /// Mean over the sets of their 4-step RMSE.
    pub fn mean_rmse4(&self) -> f64 {
        self.rmse4.iter().sum::<f64>() / self.rmse4.len().max(1) as f64
    }

    /// Mean over the sets of the held-out turns' own scatter.
    pub fn mean_scatter(&self) -> f64 {
        self.scatter.iter().sum::<f64>() / self.scatter.len().max(1) as f64
    }
}

/// Calibrate `model` on each set of `sets` (indices into `turns`), and
/// estimate every other turn of `heldout` with it.
pub fn fare(
    af: &Airframe,
    model: Model,
    turns: &[&RefTurn],
    sets: &[Vec<usize>],
    heldout: &[usize],
) -> Fared {
    let mut f = Fared::default();
    for set in sets {
        let cal: Vec<RefTurn> = set.iter().map(|&i| turns[i].clone()).collect();
        let Some((a, label)) = calibrate(af, model, &cal) else {
            f.failed += 1;
            continue;
        };
        match f.chosen.iter_mut().find(|(l, _)| *l == label) {
            Some((_, n)) => *n += 1,
            None => f.chosen.push((label, 1)),
        }
        let (mut sq, mut sc, mut n) = (0.0, 0.0, 0usize);
        let (mut sq4, mut n4) = (0.0, 0usize);
        for &j in heldout.iter().filter(|j| !set.contains(j)) {
            if turns[j].steps.len() == 16 {
                for k in 0..4 {
                    let part = RefTurn {
                        steps: turns[j].steps.iter().skip(k).step_by(4).cloned().collect(),
                        ..turns[j].clone()
                    };
                    if let Some(h) = held_out(&a, &part).filter(|h| h.error_mps.is_finite()) {
                        sq4 += h.error_mps * h.error_mps;
                        n4 += 1;
                    }
                }
            }
            if let Some(h) = held_out(&a, turns[j]) {
                if h.error_mps.is_finite() {
                    sq += h.error_mps * h.error_mps;
                    sc += h.scatter_se_mps * h.scatter_se_mps;
                    n += 1;
                    f.errors.push((h.error_mps, h.se_mps));
                }
            }
        }
        if n4 > 0 {
            f.rmse4.push((sq4 / n4 as f64).sqrt());
        }
        if n > 0 {
            f.rmse.push((sq / n as f64).sqrt());
            f.scatter.push((sc / n as f64).sqrt());
        }
    }
    f.chosen.sort_by_key(|c| std::cmp::Reverse(c.1));
    f
}

/// The pools of one frame: the calibration candidates (16-step turns in
/// 2.5 m/s or more: a reference turn in calm air calibrates nothing) and
/// the held-out turns (all of that frame's turns).
pub fn pools(rec: &[Recorded], frame: &str) -> (Vec<usize>, Vec<usize>) {
    let all: Vec<usize> = (0..rec.len()).filter(|&i| rec[i].frame == frame).collect();
    let cal = all
        .iter()
        .copied()
        .filter(|&i| rec[i].turn.steps.len() == 16 && rec[i].turn.speed_mps >= 2.5)
        .collect();
    (cal, all)
}
