//! Subcommands. anyhow lives here and in `main` only.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand, ValueEnum};

use windhover::airframe::{Airframe, DirectionMethod, SpeedModel};
use windhover::config::DaemonConfig;
use windhover::daemon::{DaemonError, RunMode};
use windhover::estimator::{self, Options};
use windhover::samples;

fn load_config(path: &std::path::Path, link: Option<String>) -> anyhow::Result<DaemonConfig> {
    let mut cfg = DaemonConfig::load(path)?;
    if let Some(l) = link {
        windhover::config::check_address(&l).map_err(|e| anyhow::anyhow!("--link: {e}"))?;
        mavlink::ConnectionAddress::parse_address(&l).with_context(|| format!("--link {l}"))?;
        cfg.link.address = l;
    }
    Ok(cfg)
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    // The main loop runs on this thread (block_on) and the link's reader
    // on one worker, so the socket keeps being drained while the loop is
    // busy: a self-calibration fit took 1.4 s in a debug build (0.1 s
    // optimised here, a few times that on a Pi), and on one thread the
    // autopilot's frames meanwhile overflowed the socket buffer and were
    // lost (a 4.3 s hole in PX4 SIH's attitude at 4x real time). One
    // worker only: a Pi's other cores are better left to the payload.
    Ok(tokio::runtime::Builder::new_multi_thread()
        .worker_threads(1)
        .enable_all()
        .build()?)
}

/// Resolves on SIGINT or SIGTERM (systemd stops services with SIGTERM).
async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{signal, SignalKind};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
    tracing::info!("signal received: handing back and stopping");
}

/// Turns a multicopter into a wind sensor.
#[derive(Debug, Parser)]
#[command(name = "windhover", version, about)]
pub struct Cli {
    /// More logging (-v debug, -vv trace).
    #[arg(short, long, action = clap::ArgAction::Count, global = true)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

impl Cli {
    /// The default tracing filter for the chosen verbosity.
    pub fn log_level(&self) -> &'static str {
        match self.verbose {
            0 => "info",
            1 => "debug",
            _ => "trace",
        }
    }
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum SpeedArg {
    Paper,
    Drag,
}

/// A drag form `calibrate --model` forces.
#[derive(Debug, Clone, Copy, PartialEq, ValueEnum)]
enum ModelArg {
    /// 1/2 rho C_D A V^2 alone.
    Quadratic,
    /// Quadratic plus linear (k V).
    Linear,
    /// Quadratic plus linear with the cross-flow tilt term (gamma = -1).
    CrossFlow,
    /// Quadratic plus linear with the tilt term fitted.
    Tilt,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum DirectionArg {
    Table,
    PowerVector,
    Tilt,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ExportFormat {
    /// WMO UAS Demonstration Campaign netCDF, a file per flight into -o.
    Uasdc,
    /// The spreadsheet CSV (as `report --csv`), into the file -o.
    Csv,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the daemon: wait for triggers, measure, publish, record.
    Run {
        /// Daemon config TOML.
        #[arg(long)]
        config: PathBuf,
        /// Override [link] address.
        #[arg(long)]
        link: Option<String>,
    },
    /// Connect, measure once at the current point, print the result line.
    Measure {
        /// Daemon config TOML.
        #[arg(long)]
        config: PathBuf,
        /// Override [link] address.
        #[arg(long)]
        link: Option<String>,
    },
    /// Fly the self-calibration pattern around the current position, fit
    /// the airframe and the wind together, write the calibrated airframe.
    SelfCalibrate {
        /// Daemon config TOML.
        #[arg(long)]
        config: PathBuf,
        /// Override [link] address.
        #[arg(long)]
        link: Option<String>,
        /// Write the calibrated airframe here (default: [calibration]
        /// output, else beside the results); the autopilots' parameters go
        /// beside it as .parm.
        #[arg(short, long)]
        output: Option<PathBuf>,
    },
    /// Fly one measurement against the bundled simulator and print the result.
    #[cfg(feature = "demo")]
    Demo(crate::demo::DemoArgs),
    /// Fit the drag model from turns with a known reference wind (or, with
    /// --self, from pattern segments at known ground velocities, wind
    /// unknown); prints the airframe TOML.
    Calibrate {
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
    },
    /// Find the hover-and-turn segments in a flight log (.tlog, ArduPilot
    /// DataFlash .bin, PX4 .ulg: told apart by their first bytes) and
    /// estimate each; JSON lines.
    Replay {
        /// Airframe TOML: find the turns in any tlog by their heading
        /// plateaus (or the daemon's markers) and estimate each.
        #[arg(long, required_unless_present = "config", conflicts_with = "config")]
        airframe: Option<PathBuf>,
        /// The daemon's config: replay the daemon's own tlog through its
        /// own core, giving the records it wrote (same samples, same code).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Also write each turn's step samples here (the `estimate` CSV format).
        #[arg(long)]
        samples_dir: Option<PathBuf>,
        /// Override the airframe's speed model.
        #[arg(long, value_enum)]
        speed_model: Option<SpeedArg>,
        /// Override the airframe's direction method.
        #[arg(long, value_enum)]
        direction: Option<DirectionArg>,
        /// The log.
        tlog: PathBuf,
    },
    /// The vertical profile as a picture (SVG), or the results as CSV for spreadsheets.
    Report {
        /// Results file (JSON lines).
        results: PathBuf,
        /// Output file (SVG; CSV with --csv); default stdout.
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Write CSV instead of SVG.
        #[arg(long)]
        csv: bool,
    },
    /// Export the results for a weather service: one netCDF file per flight
    /// in the WMO UAS Demonstration Campaign convention (`--format uasdc`).
    Export {
        /// Output convention.
        #[arg(long, value_enum, default_value = "uasdc")]
        format: ExportFormat,
        /// Daemon config whose `[export]` gives operator_id and airframe_id.
        #[arg(long)]
        config: Option<PathBuf>,
        /// The campaign's operator id (3 digits); overrides the config.
        #[arg(long)]
        operator: Option<String>,
        /// The airframe id (1-5 letters or digits); overrides the config.
        #[arg(long)]
        airframe: Option<String>,
        /// Folder for the files (uasdc), or the file (csv).
        #[arg(short, long)]
        output: PathBuf,
        /// Results file (JSON lines).
        results: PathBuf,
    },
    /// Check a daemon config (and the airframe it names) without flying.
    CheckConfig {
        /// Daemon config TOML (or an airframe TOML with --airframe).
        file: PathBuf,
        /// The file is an airframe, not a daemon config.
        #[arg(long)]
        airframe: bool,
    },
    /// Estimate the wind from one turn's step samples (CSV); prints JSON.
    Estimate {
        /// Airframe TOML.
        #[arg(long)]
        airframe: PathBuf,
        /// Samples CSV: t_s,heading_deg,roll_deg,pitch_deg,p1..pN[,pressure_pa,temperature_c,vn_mps,ve_mps,alt_m_msl].
        samples: PathBuf,
        /// Override the airframe's speed model.
        #[arg(long, value_enum)]
        speed_model: Option<SpeedArg>,
        /// Override the airframe's direction method.
        #[arg(long, value_enum)]
        direction: Option<DirectionArg>,
    },
}

/// Run the chosen subcommand.
pub fn dispatch(cli: Cli) -> anyhow::Result<ExitCode> {
    match cli.command {
        Command::Run { config, link } => {
            let cfg = load_config(&config, link)?;
            let rt = runtime()?;
            rt.block_on(windhover::daemon::run(&cfg, RunMode::Daemon, shutdown_signal()))?;
            tracing::info!("stopped");
            Ok(ExitCode::SUCCESS)
        }
        Command::Measure { config, link } => {
            let cfg = load_config(&config, link)?;
            let rt = runtime()?;
            match rt.block_on(windhover::daemon::run(
                &cfg,
                RunMode::MeasureOnce,
                shutdown_signal(),
            )) {
                Ok(records) => {
                    for r in records {
                        println!("{}", serde_json::to_string(&r)?);
                    }
                    Ok(ExitCode::SUCCESS)
                }
                Err(DaemonError::Aborted { reason, record }) => {
                    println!("{}", serde_json::to_string(&record)?);
                    eprintln!("windhover: measurement aborted: {reason}");
                    Ok(ExitCode::from(1))
                }
                Err(e) => Err(e.into()),
            }
        }
        Command::Export {
            format: ExportFormat::Csv,
            output,
            results,
            ..
        } => {
            let text = std::fs::read_to_string(&results)
                .with_context(|| format!("reading {}", results.display()))?;
            let (records, _) = windhover::results::read_records(&text);
            std::fs::write(&output, windhover::report::to_csv(&records))
                .with_context(|| format!("writing {}", output.display()))?;
            println!("{}", output.display());
            Ok(ExitCode::SUCCESS)
        }
        Command::Export {
            format: ExportFormat::Uasdc,
            config,
            operator,
            airframe,
            output,
            results,
        } => {
            let from_config = match &config {
                Some(c) => load_config(c, None)?.export,
                None => None,
            };
            let operator = operator.or_else(|| from_config.as_ref().map(|i| i.operator_id.clone()));
            let airframe = airframe.or_else(|| from_config.as_ref().map(|i| i.airframe_id.clone()));
            let (Some(operator), Some(airframe)) = (operator, airframe) else {
                anyhow::bail!(
                    "export needs the campaign's operator and airframe ids: [export] operator_id and \
                     airframe_id in --config, or --operator and --airframe"
                );
            };
            let level = from_config.as_ref().map_or("c1", |i| i.processing_level.as_str());
            let ids = windhover::export::UasdcIds::new(&operator, &airframe)?.with_level(level)?;
            let text = std::fs::read_to_string(&results)
                .with_context(|| format!("reading {}", results.display()))?;
            let (records, torn) = windhover::results::read_records(&text);
            if torn > 0 {
                eprintln!("{}: {torn} unreadable lines skipped", results.display());
            }
            let files = windhover::export::export_uasdc(&records, &ids, &output)?;
            if files.is_empty() {
                anyhow::bail!("{}: no point with a wind to export", results.display());
            }
            for f in &files {
                println!("{}", f.display());
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::SelfCalibrate { config, link, output } => {
            let mut cfg = load_config(&config, link)?;
            if output.is_some() {
                cfg.calibration_output = output;
            }
            let rt = runtime()?;
            let c = rt.block_on(windhover::daemon::self_calibrate(&cfg, shutdown_signal()))?;
            eprintln!(
                "pattern: {} of {} legs at {} m/s, {:.0} s (the legs {:.0} s, the return {:.0} s), farthest {:.1} m from the start, tilt up to {:.1} deg (max_tilt_deg {:.0})",
                c.pattern.segments.len(),
                c.pattern.legs_planned,
                windhover::pattern::speeds_text(&c.pattern.speeds_mps),
                c.pattern.ended_ms.saturating_sub(c.pattern.started_ms) as f64 / 1000.0,
                c.pattern.legs_ended_ms.saturating_sub(c.pattern.started_ms) as f64 / 1000.0,
                c.pattern.ended_ms.saturating_sub(c.pattern.legs_ended_ms) as f64 / 1000.0,
                c.pattern.max_radius_m,
                c.pattern.max_tilt_deg,
                cfg.manoeuvre.safety.max_tilt_deg
            );
            if let Some(p) = &c.samples_file {
                eprintln!(
                    "segments: {} (redo offline: windhover calibrate --self)",
                    p.display()
                );
            }
            match &c.fit {
                Ok(cal) => {
                    print_selfcal(cal);
                    for (what, p) in [
                        ("airframe", &c.airframe_file),
                        ("autopilot parameters", &c.params_file),
                    ] {
                        if let Some(p) = p {
                            eprintln!("{what}: {}", p.display());
                        }
                    }
                    if c.airframe_file.is_none() {
                        // Not written: the text goes to stdout rather than nowhere.
                        print!("{}", c.airframe_toml.as_deref().unwrap_or_default());
                    }
                    Ok(ExitCode::SUCCESS)
                }
                Err(why) => {
                    eprintln!("windhover: self-calibration failed: {why}");
                    Ok(ExitCode::from(1))
                }
            }
        }
        #[cfg(feature = "demo")]
        Command::Demo(args) => crate::demo::run(args),
        Command::Calibrate {
            airframe,
            self_cal: true,
            params,
            turns,
            ..
        } => self_calibrate(&airframe, params.as_deref(), &turns),
        Command::Calibrate {
            airframe,
            reference,
            model,
            harmonics,
            tilt_term,
            tilt_coeff,
            turns,
            ..
        } => {
            use windhover::calibrate::TiltTerm;
            let reference =
                reference.ok_or_else(|| anyhow::anyhow!("calibrate needs --reference (or --self)"))?;
            let tilt = match (tilt_term, tilt_coeff, model) {
                (true, _, _) | (_, _, Some(ModelArg::Tilt)) => Some(TiltTerm::Fitted),
                (false, Some(g), _)
                    if g.is_finite() && windhover::airframe::TILT_COEFF_RANGE.contains(&g) =>
                {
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
                linear: model != Some(ModelArg::Quadratic),
                orders: harmonics,
            };
            calibrate(&airframe, &reference, forced, &turns)
        }
        Command::Replay {
            airframe,
            config,
            samples_dir,
            speed_model,
            direction,
            tlog,
        } => {
            let bytes = std::fs::read(&tlog).with_context(|| format!("reading {}", tlog.display()))?;
            let mut out = match (config, airframe) {
                (Some(cfg), _) => {
                    if speed_model.is_some() || direction.is_some() {
                        anyhow::bail!("--speed-model and --direction go with --airframe; with --config the daemon's own choices are replayed");
                    }
                    let cfg = DaemonConfig::load(&cfg)?;
                    windhover::rerun::rerun(&bytes, &cfg)
                }
                (None, Some(airframe)) => {
                    let af = Airframe::load(&airframe)?;
                    let opts = options(&af, speed_model, direction);
                    windhover::replay::replay(&bytes, &af, opts)
                }
                (None, None) => anyhow::bail!("replay needs --airframe or --config"),
            }
            .with_context(|| tlog.display().to_string())?;
            if out.bad_frames > 0 {
                tracing::warn!("{}: {} damaged stretches skipped", tlog.display(), out.bad_frames);
            }
            if let Some(dir) = &samples_dir {
                std::fs::create_dir_all(dir).with_context(|| dir.display().to_string())?;
            }
            let stem = tlog
                .file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("turn")
                .to_string();
            for (i, (rec, samples)) in out.records.iter_mut().zip(&out.samples).enumerate() {
                if let Some(dir) = &samples_dir {
                    let p = dir.join(format!("{stem}-turn{i}.csv"));
                    std::fs::write(&p, samples::to_csv(samples)).with_context(|| p.display().to_string())?;
                    rec.samples_file = Some(p.display().to_string());
                }
                println!("{}", serde_json::to_string(rec)?);
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Report { results, output, csv } => {
            let text = std::fs::read_to_string(&results)
                .with_context(|| format!("reading {}", results.display()))?;
            let (records, bad) = windhover::results::read_records(&text);
            if bad > 0 {
                tracing::warn!("{}: {bad} unreadable line(s) skipped", results.display());
            }
            let body = if csv {
                windhover::report::to_csv(&records)
            } else {
                let samples = windhover::report::load_samples(&results, &records);
                windhover::report::render_svg_with_samples(&records, &samples)?
            };
            match output {
                Some(p) => std::fs::write(&p, body).with_context(|| p.display().to_string())?,
                None => print!("{body}"),
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::CheckConfig { file, airframe } => {
            if airframe {
                let a = Airframe::load(&file)?;
                println!(
                    "{}: ok ({} motors, speed model {}, direction {})",
                    file.display(),
                    a.motors.len(),
                    a.speed_model.as_str(),
                    a.direction_method.as_str()
                );
            } else {
                let c = DaemonConfig::load(&file)?;
                windhover::signing::check(&c.link).map_err(|e| anyhow::anyhow!(e))?;
                println!(
                    "{}: ok (link {}, {} motors, {} steps, results {})",
                    file.display(),
                    c.link.address,
                    c.airframe.motors.len(),
                    c.manoeuvre.steps,
                    c.output.results.display()
                );
                println!("control: {}", c.control_summary());
                if let Some(k) = windhover::point::aliased_order(c.manoeuvre.steps, c.airframe.motors.len()) {
                    println!(
                        "turn: {} steps on a {}-arm frame sample its arms' windage at one phase \
                         (harmonic {k} lands in the mean); {} steps avoid it (a quad's short turn: \
                         steps = 5, dwell_s = 4.0)",
                        c.manoeuvre.steps,
                        c.airframe.motors.len(),
                        c.manoeuvre.steps + 1
                    );
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Estimate {
            airframe,
            samples: path,
            speed_model,
            direction,
        } => {
            let airframe = Airframe::load(&airframe)?;
            let text =
                std::fs::read_to_string(&path).with_context(|| format!("reading {}", path.display()))?;
            let steps = samples::parse_csv(&text, airframe.motors.len())
                .with_context(|| format!("{}", path.display()))?;
            let opts = options(&airframe, speed_model, direction);
            let est = estimator::estimate(&airframe, &steps, opts)
                .with_context(|| format!("{}", path.display()))?;
            println!("{}", serde_json::to_string_pretty(&est)?);
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// `windhover calibrate --self`: wind and drag from pattern segments.
fn self_calibrate(
    airframe: &std::path::Path,
    params: Option<&std::path::Path>,
    files: &[PathBuf],
) -> anyhow::Result<ExitCode> {
    use windhover::selfcal::{autopilot_params, self_calibrate, SelfCalSpec};
    let af_text =
        std::fs::read_to_string(airframe).with_context(|| format!("reading {}", airframe.display()))?;
    let af = windhover::airframe::Airframe::from_str_uncalibrated(airframe, &af_text)?;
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
    let cal = self_calibrate(&af, &segments, &SelfCalSpec::default())?;
    print_selfcal(&cal);
    if let Some(p) = params {
        std::fs::write(p, autopilot_params(af.mass_kg, &cal.drag))
            .with_context(|| format!("writing {}", p.display()))?;
        eprintln!("autopilot parameters: {}", p.display());
    }
    let out = windhover::selfcal::airframe_toml(&af_text, &cal).map_err(|e| anyhow::anyhow!(e))?;
    println!(
        "# self-calibrated by `windhover calibrate --self` from {} segments",
        cal.segments
    );
    print!("{out}");
    Ok(ExitCode::SUCCESS)
}

/// What a self-calibration found, on stderr: the wind, the parameters with
/// their standard errors, the residuals and the leave-one-out figure.
fn print_selfcal(cal: &windhover::selfcal::SelfCalibration) {
    use windhover::selfcal::rms;
    eprintln!(
        "wind during the pattern: {:.2} m/s from {:.1} deg (speed +- {:.2} with the drag free; north {:+.2} +- {:.2}, east {:+.2} +- {:.2} m/s with it held, where the air goes)",
        cal.wind_speed_mps, cal.wind_from_deg, cal.wind_speed_se_mps, cal.wind_n.value, cal.wind_n.se, cal.wind_e.value, cal.wind_e.se
    );
    eprintln!(
        "cd_area_m2 {:.5} +- {:.5}, linear_coeff {:.4} +- {:.4}{}",
        cal.cd_area.value,
        cal.cd_area.se,
        cal.linear.value,
        cal.linear.se,
        cal.heading_bias_deg.map_or(String::new(), |b| format!(
            ", heading bias (true - reported) {:+.2} +- {:.2} deg",
            b.value, b.se
        ))
    );
    eprintln!("segment   air speed (wind)  from tilt   loo from tilt");
    for (i, (r, l)) in cal
        .residuals
        .iter()
        .zip(cal.leave_one_out.iter().map(Some).chain(std::iter::repeat(None)))
        .enumerate()
    {
        eprintln!(
            "{i:>7} {:>12.2} {:>12.2} {:>12}",
            r.0,
            r.1,
            l.map_or("-".into(), |l| format!("{:.2}", l.1))
        );
    }
    eprintln!(
        "{} segments; speed RMS {:.3} m/s on the fit, {:.3} m/s leave-one-out; normalised residual RMS {:.2}",
        cal.segments,
        rms(&cal.residuals),
        rms(&cal.leave_one_out),
        cal.normalised_rms
    );
}

/// What the command line forces of `calibrate`'s model (None: chosen by
/// the data).
struct Forced {
    tilt: Option<windhover::calibrate::TiltTerm>,
    linear: bool,
    orders: Option<u32>,
}

fn calibrate(
    airframe: &std::path::Path,
    reference: &std::path::Path,
    forced: Forced,
    turns: &[PathBuf],
) -> anyhow::Result<ExitCode> {
    use windhover::calibrate::{airframe_toml_with, parse_reference, FitSpec, RefTurn, TiltTerm};
    let af_text =
        std::fs::read_to_string(airframe).with_context(|| format!("reading {}", airframe.display()))?;
    let af = Airframe::from_str_uncalibrated(airframe, &af_text)?;
    let ref_text =
        std::fs::read_to_string(reference).with_context(|| format!("reading {}", reference.display()))?;
    let refs = parse_reference(&ref_text).map_err(|e| anyhow::anyhow!("{}: {e}", reference.display()))?;
    let mut set = Vec::new();
    for t in turns {
        let name = t
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .to_string();
        let Some((_, speed, from)) = refs
            .iter()
            .find(|(f, _, _)| f == &name || std::path::Path::new(f) == t.as_path())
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
                None => windhover::calibrate::default_orders(&af, &set),
            },
            tilt: forced.tilt.unwrap_or(TiltTerm::Held(0.0)),
            linear: forced.linear,
        };
        eprintln!("model forced by the command line: {}", spec.label());
        if let Some(why) = windhover::calibrate::too_few(&set) {
            eprintln!("note: {why}");
        }
        (windhover::calibrate::calibrate_spec(&af, &set, &spec)?, spec)
    } else {
        let (cal, sel) = windhover::calibrate::select(&af, &set)?;
        print_selection(&sel);
        let spec = sel.scores[sel.chosen].spec.clone();
        (cal, spec)
    };
    let rms = windhover::calibrate::speed_rms;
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
    let sd_source = if windhover::calibrate::too_few(&set).is_some() {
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
    let out = airframe_toml_with(&af_text, &cal.drag).map_err(|e| anyhow::anyhow!(e))?;
    println!(
        "# calibrated by `windhover calibrate` from {} turns: {}",
        set.len(),
        spec.label()
    );
    print!("{out}");
    Ok(ExitCode::SUCCESS)
}

/// The candidate models' table, the one chosen and why, on stderr.
fn print_selection(sel: &windhover::calibrate::Selection) {
    use windhover::calibrate::Criterion;
    if let Some(why) = &sel.too_few {
        eprintln!("note: {why}");
    }
    eprintln!(
        "{:<46} {:>6} {:>8} {:>17} {:>8}",
        "candidate model", "params", "fit m/s", "loo m/s (+- se)", "loo deg"
    );
    for (i, s) in sel.scores.iter().enumerate() {
        let cv =
            s.cv.map_or("-".to_string(), |(v, se)| format!("{v:.3} (+- {se:.3})"));
        let dir = s.cv_dir_deg.map_or("-".to_string(), |d| format!("{d:.1}"));
        let mark = if i == sel.chosen { "  <- chosen" } else { "" };
        match &s.error {
            Some(e) => eprintln!(
                "{:<46} {:>6} not fitted: {e}",
                s.spec.label(),
                s.spec.parameters()
            ),
            None => eprintln!(
                "{:<46} {:>6} {:>8.3} {cv:>17} {dir:>8}{mark}",
                s.spec.label(),
                s.spec.parameters(),
                s.fit_rms_mps
            ),
        }
    }
    let by = match sel.criterion {
        Criterion::CrossValidation => "leave-one-turn-out cross-validation",
        Criterion::WhatTheTurnsDetermine => "the turns",
        Criterion::Forced => "the command line",
    };
    eprintln!(
        "chosen by {by}: {}, {}",
        sel.scores[sel.chosen].spec.label(),
        sel.reason
    );
}

/// The airframe's estimator options with the command line's overrides.
fn options(af: &Airframe, speed: Option<SpeedArg>, direction: Option<DirectionArg>) -> Options {
    let mut opts = Options::from_airframe(af);
    if let Some(s) = speed {
        opts.speed_model = match s {
            SpeedArg::Paper => SpeedModel::Paper,
            SpeedArg::Drag => SpeedModel::Drag,
        };
    }
    if let Some(d) = direction {
        opts.direction_method = match d {
            DirectionArg::Table => DirectionMethod::Table,
            DirectionArg::PowerVector => DirectionMethod::PowerVector,
            DirectionArg::Tilt => DirectionMethod::Tilt,
        };
    }
    opts
}
