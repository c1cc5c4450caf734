//! `windhover calibrate`: fit the drag model offline, from turns with a known reference wind or,
//! with `--self`, from pattern segments or flight logs with the wind unknown; prints the
//! airframe TOML. It owns the options that force a model and the tables printed on stderr.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, ValueEnum};

use windhover::airframe::Airframe;
use windhover::calibrate::{self, Criterion, FitSpec, RefTurn, Selection, TiltTerm};
use windhover::samples;
use windhover::selfcal::{self, SelfCalSpec};

use super::common::print_selfcal;

/// Fit the drag model from turns with a known reference wind (or, with
/// --self, from pattern segments at known ground velocities, wind
/// unknown); prints the airframe TOML.
#[derive(Debug, Args)]
#[command(after_help = concat!(
    "Examples:\n  windhover calibrate --airframe quad.toml --reference ref.csv turn1.csv turn2.csv turn3.csv turn4.csv > calibrated.toml\n  \
     windhover calibrate --self --airframe quad.toml --params drag.parm flight.tlog > selfcal.toml\n\n",
    "Without --model, --harmonics or --tilt-*, the model is chosen by leave-one-turn-out ",
    "cross-validation and the table of candidates is printed (stderr). ",
    "Exit codes: 0 calibrated; 2 the data cannot calibrate (too few steps, a degenerate or refused fit) or a bad argument."
))]
pub(super) struct CalibrateArgs {
    /// Airframe TOML (its [speed.drag] may be missing; with --self it is the starting guess).
    #[arg(long)]
    airframe: PathBuf,
    /// Reference CSV: file,speed_mps,from_deg (one row per turn file).
    #[arg(long, required_unless_present = "self_cal")]
    reference: Option<PathBuf>,
    /// Self-calibration: the files are pattern segments (one row per
    /// steady leg, the `estimate` format) or flight logs (.tlog,
    /// ArduPilot DataFlash .bin, PX4 .ulg) whose steady legs are found;
    /// fits the wind, the drag model and the compass bias together, no
    /// reference needed.
    #[arg(long = "self")]
    self_cal: bool,
    /// With --self: write the autopilots' drag parameters (EK3_DRAG_*,
    /// EKF2_*COEF*) as NAME VALUE lines to this file.
    #[arg(long)]
    params: Option<PathBuf>,
    /// Force the drag form instead of choosing it by cross-validation
    /// (with --harmonics unset: the harmonic orders the steps allow).
    #[arg(long, value_enum, conflicts_with_all = ["tilt_term", "tilt_coeff"])]
    model: Option<ModelArg>,
    /// Force the highest harmonic order of CdA(heading) (0 = none)
    /// instead of choosing the orders by cross-validation.
    #[arg(long)]
    harmonics: Option<u32>,
    /// Force the drag area's tilt term (`tilt_coeff`: C_D A times 1 +
    /// gamma tan^2 of the tilt) to be fitted, with the linear term.
    #[arg(long, conflicts_with = "tilt_coeff")]
    tilt_term: bool,
    /// Force the tilt term held at this gamma, with the linear term
    /// (0: quadratic plus linear; -1: the cross-flow value).
    #[arg(long, allow_hyphen_values = true)]
    tilt_coeff: Option<f64>,
    /// Turn samples CSVs (the `estimate` format).
    turns: Vec<PathBuf>,
}

/// A drag form `calibrate --model` forces.
#[derive(Debug, Clone, Copy, PartialEq, ValueEnum)]
enum ModelArg {
    /// 1/2 rho C_D A V^2 alone.
    Quadratic,
    /// Quadratic plus linear (k V).
    Linear,
    /// Quadratic plus linear with the cross-flow tilt term (gamma = -1).
    #[value(name = "cross_flow")]
    CrossFlow,
    /// Quadratic plus linear with the tilt term fitted.
    Tilt,
}

/// What the command line forces of `calibrate`'s model (None: chosen by
/// the data).
struct Forced {
    tilt: Option<TiltTerm>,
    linear: bool,
    orders: Option<u32>,
}

/// Calibrates against the reference, or with `--self` without one.
pub(super) fn execute(args: CalibrateArgs) -> anyhow::Result<ExitCode> {
    if args.self_cal {
        return self_calibrate(&args.airframe, args.params.as_deref(), &args.turns);
    }
    let reference = args
        .reference
        .ok_or_else(|| anyhow::anyhow!("calibrate needs --reference (or --self)"))?;
    let tilt = match (args.tilt_term, args.tilt_coeff, args.model) {
        (true, _, _) | (_, _, Some(ModelArg::Tilt)) => Some(TiltTerm::Fitted),
        (false, Some(g), _) if g.is_finite() && windhover::airframe::TILT_COEFF_RANGE.contains(&g) => {
            Some(TiltTerm::Held(g))
        }
        (false, Some(g), _) => anyhow::bail!("--tilt-coeff {g}: must be in -1.4..3"),
        (false, None, Some(ModelArg::CrossFlow)) => {
            Some(TiltTerm::Held(windhover::airframe::CROSS_FLOW_TILT_COEFF))
        }
        (false, None, Some(_)) => Some(TiltTerm::Held(0.0)),
        (false, None, None) => None,
    };
    let forced = Forced {
        tilt,
        linear: args.model != Some(ModelArg::Quadratic),
        orders: args.harmonics,
    };
    with_reference(&args.airframe, &reference, forced, &args.turns)
}

/// `windhover calibrate --self`: wind and drag from pattern segments.
fn self_calibrate(airframe: &Path, params: Option<&Path>, files: &[PathBuf]) -> anyhow::Result<ExitCode> {
    let af_text =
        std::fs::read_to_string(airframe).with_context(|| format!("reading {}", airframe.display()))?;
    let af = Airframe::from_str_uncalibrated(airframe, &af_text)?;
    let mut segments = Vec::new();
    for f in files {
        let bytes = std::fs::read(f).with_context(|| format!("reading {}", f.display()))?;
        let is_log = f.extension().is_some_and(|e| e.eq_ignore_ascii_case("tlog"))
            || windhover::replay::LogFormat::of(&bytes) != windhover::replay::LogFormat::Tlog;
        if is_log {
            // A flight log (tlog, DataFlash or ULog): its steady legs are the segments.
            let legs =
                windhover::replay::pattern_segments(&bytes).with_context(|| f.display().to_string())?;
            eprintln!("{}: {} steady legs", f.display(), legs.len());
            segments.extend(legs);
            continue;
        }
        let text =
            String::from_utf8(bytes).with_context(|| format!("{}: not a CSV nor a log", f.display()))?;
        segments.extend(samples::parse_csv(&text, af.motors.len()).with_context(|| f.display().to_string())?);
    }
    let (cal, sel) = selfcal::select(&af, &segments, &SelfCalSpec::default())?;
    for line in calibrate::selection_table(&sel.rows(), sel.chosen, &sel.reason, "leg") {
        eprintln!("{line}");
    }
    print_selfcal(&cal);
    if let Some(p) = params {
        std::fs::write(p, selfcal::autopilot_params(af.mass_kg, &cal.drag))
            .with_context(|| format!("writing {}", p.display()))?;
        eprintln!("autopilot parameters: {}", p.display());
    }
    let out = selfcal::airframe_toml(&af_text, &cal).map_err(|e| anyhow::anyhow!(e))?;
    println!(
        "# self-calibrated by `windhover calibrate --self` from {} segments",
        cal.segments
    );
    print!("{out}");
    Ok(ExitCode::SUCCESS)
}

/// `windhover calibrate --reference`: drag from turns with a known wind.
fn with_reference(
    airframe: &Path,
    reference: &Path,
    forced: Forced,
    turns: &[PathBuf],
) -> anyhow::Result<ExitCode> {
    let af_text =
        std::fs::read_to_string(airframe).with_context(|| format!("reading {}", airframe.display()))?;
    let af = Airframe::from_str_uncalibrated(airframe, &af_text)?;
    let ref_text =
        std::fs::read_to_string(reference).with_context(|| format!("reading {}", reference.display()))?;
    let refs =
        calibrate::parse_reference(&ref_text).map_err(|e| anyhow::anyhow!("{}: {e}", reference.display()))?;
    let mut set = Vec::new();
    for t in turns {
        let name = t
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .to_string();
        let Some((_, speed, from)) = refs
            .iter()
            .find(|(f, _, _)| f == &name || Path::new(f) == t.as_path())
        else {
            anyhow::bail!("{}: no row for {name} in {}", t.display(), reference.display());
        };
        let text = std::fs::read_to_string(t).with_context(|| format!("reading {}", t.display()))?;
        let steps = samples::parse_csv(&text, af.motors.len()).with_context(|| t.display().to_string())?;
        set.push(RefTurn {
            name,
            steps,
            speed_mps: *speed,
            from_deg: *from,
        });
    }
    let is_forced = forced.tilt.is_some() || !forced.linear || forced.orders.is_some();
    let (cal, spec) = if is_forced {
        let spec = FitSpec {
            orders: match forced.orders {
                Some(n) => (1..=n).collect(),
                None => calibrate::default_orders(&af, &set),
            },
            tilt: forced.tilt.unwrap_or(TiltTerm::Held(0.0)),
            linear: forced.linear,
            even_split: false,
        };
        eprintln!("model forced by the command line: {}", spec.label());
        if let Some(why) = calibrate::too_few(&set) {
            eprintln!("note: {why}");
        }
        (calibrate::calibrate_spec(&af, &set, &spec)?, spec)
    } else {
        let (cal, sel) = calibrate::select(&af, &set)?;
        print_selection(&sel);
        let spec = sel.scores[sel.chosen].spec.clone();
        (cal, spec)
    };
    let rms = calibrate::speed_rms;
    eprintln!("turn                      ref m/s   fit m/s  dir err   loo m/s  loo dir");
    for r in &cal.residuals {
        let l = cal.leave_one_out.iter().find(|l| l.name == r.name);
        eprintln!(
            "{:<24} {:>8.2} {:>9.2} {:>8.1} {:>9} {:>8}",
            r.name,
            r.ref_speed_mps,
            r.speed_mps,
            r.from_error_deg,
            l.map_or("-".into(), |l| format!("{:.2}", l.speed_mps)),
            l.map_or("-".into(), |l| format!("{:.1}", l.from_error_deg)),
        );
    }
    let sd_source = if calibrate::too_few(&set).is_some() {
        "the turns' own scatter carried through the fit (too few turns for a leave-one-out figure)"
    } else {
        "the leave-one-out error beyond the turns' scatter"
    };
    eprintln!(
        "speed RMS error: {:.3} m/s on the fit, {:.3} m/s leave-one-out ({} turns); model_sd_mps {:.3} m/s: {sd_source}",
        rms(&cal.residuals),
        rms(&cal.leave_one_out),
        set.len(),
        cal.drag.model_sd_mps
    );
    let out = calibrate::airframe_toml_with(&af_text, &cal.drag).map_err(|e| anyhow::anyhow!(e))?;
    println!(
        "# calibrated by `windhover calibrate` from {} turns: {}",
        set.len(),
        spec.label()
    );
    print!("{out}");
    Ok(ExitCode::SUCCESS)
}

/// The candidate models' table, the one chosen and why, on stderr.
fn print_selection(sel: &Selection) {
    if let Some(why) = &sel.too_few {
        eprintln!("note: {why}");
    }
    let by = match sel.criterion {
        Criterion::CrossValidation => "chosen by leave-one-turn-out cross-validation",
        Criterion::WhatTheTurnsDetermine => "chosen by what the turns determine",
        Criterion::Forced => "forced by the command line",
    };
    let reason = format!("{by}: {}", sel.reason);
    for line in calibrate::selection_table(&sel.rows(), sel.chosen, &reason, "turn") {
        eprintln!("{line}");
    }
}
