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

/// The version `--version` prints: the package's and the commit it was
/// built from (build.rs).
const VERSION: &str = concat!(env!("CARGO_PKG_VERSION"), " (", env!("WINDHOVER_COMMIT"), ")");

/// The exit codes every subcommand shares, for the end of its --help.
const EXIT_CODES: &str =
    "Exit codes: 0 done; 1 the measurement or check ran and failed (an aborted point, a refused \
                          calibration); 2 it could not run (a bad config, file or argument).";

/// Turns a multicopter into a wind sensor.
#[derive(Debug, Parser)]
#[command(name = "windhover", version = VERSION, about, after_help = EXIT_CODES)]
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

/// The speed models, spelt as the airframe file's `speed.model`.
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
    #[value(name = "cross_flow")]
    CrossFlow,
    /// Quadratic plus linear with the tilt term fitted.
    Tilt,
}

/// The direction methods, spelt as the airframe file's `direction.method`
/// (`power-vector`, the older spelling, is still read, with a warning).
#[derive(Debug, Clone, Copy, ValueEnum)]
enum DirectionArg {
    Table,
    #[value(name = "power_vector", alias = "power-vector")]
    PowerVector,
    Tilt,
}

#[derive(Debug, Clone, Copy, ValueEnum)]
enum ExportFormat {
    /// WMO UAS Demonstration Campaign netCDF, a file per flight into the folder -o.
    Uasdc,
    /// The spreadsheet CSV (as `report --csv`), into the file -o or stdout.
    Csv,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run the daemon: wait for triggers, measure, publish, record.
    #[command(after_help = concat!(
        "Examples:\n  windhover run --config /etc/windhover/windhover.toml\n  \
         windhover run --config windhover.toml --link udpin:0.0.0.0:14550\n\n",
        "Runs until SIGINT or SIGTERM (systemd: systemctl start windhover). ",
        "Exit codes: 0 stopped by a signal; 2 could not start (config, link)."
    ))]
    Run {
        /// Daemon config TOML.
        #[arg(long)]
        config: PathBuf,
        /// Override [link] address.
        #[arg(long)]
        link: Option<String>,
    },
    /// Connect, measure once at the current point, print the result line.
    #[command(after_help = concat!(
        "Examples:\n  windhover measure --config /etc/windhover/windhover.toml\n  \
         windhover measure --config windhover.toml --link tcpout:127.0.0.1:5763 > point.json\n\n",
        "Exit codes: 0 measured; 1 aborted (the record, with its reason, is printed all the same); ",
        "2 could not start."
    ))]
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
    #[command(after_help = concat!(
        "Examples:\n  windhover self-calibrate --config /etc/windhover/windhover.toml\n  \
         windhover self-calibrate --config windhover.toml -o /var/lib/windhover/airframes/selfcal.toml\n\n",
        "It ends with where it wrote the airframe and the command that adopts it. ",
        "Exit codes: 0 fitted; 1 the pattern aborted or the fit was refused (the reason is printed); ",
        "2 could not start."
    ))]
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
    /// Make a calibrated airframe (what `self-calibrate` or `calibrate`
    /// wrote) the one a daemon config flies with: it replaces the file the
    /// config's `[airframe] file` names, the old one kept beside it.
    #[command(after_help = concat!(
        "Examples:\n  sudo windhover adopt --config /etc/windhover/windhover.toml /var/lib/windhover/airframe-selfcal-20261223T101500Z.toml\n  \
         windhover adopt --config windhover.toml calibrated.toml\n\n",
        "Then restart the daemon (systemctl restart windhover). ",
        "Exit codes: 0 adopted; 2 the airframe or the config does not load (nothing is changed)."
    ))]
    Adopt {
        /// Daemon config TOML whose airframe is replaced.
        #[arg(long)]
        config: PathBuf,
        /// The calibrated airframe TOML.
        airframe: PathBuf,
    },
    /// Fly one measurement against the bundled simulator and print the result.
    #[cfg(feature = "demo")]
    #[command(after_help = concat!(
        "Examples:\n  windhover demo\n  \
         windhover demo --flavour px4 --steps 5 --wind-speed 9 --turbulence 0.8\n\n",
        "Exit codes: 0 measured; 1 the point aborted; 2 the simulator or the daemon could not start."
    ))]
    Demo(crate::demo::DemoArgs),
    /// Fit the drag model from turns with a known reference wind (or, with
    /// --self, from pattern segments at known ground velocities, wind
    /// unknown); prints the airframe TOML.
    #[command(after_help = concat!(
        "Examples:\n  windhover calibrate --airframe quad.toml --reference ref.csv turn1.csv turn2.csv turn3.csv turn4.csv > calibrated.toml\n  \
         windhover calibrate --self --airframe quad.toml --params drag.parm flight.tlog > selfcal.toml\n\n",
        "Without --model, --harmonics or --tilt-*, the model is chosen by leave-one-turn-out ",
        "cross-validation and the table of candidates is printed (stderr). ",
        "Exit codes: 0 calibrated; 2 the data cannot calibrate (too few steps, a degenerate or refused fit) or a bad argument."
    ))]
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
    #[command(after_help = concat!(
        "Examples:\n  windhover replay --airframe quad.toml flight.BIN > turns.jsonl\n  \
         windhover replay --config /etc/windhover/windhover.toml /var/lib/windhover/link.tlog\n\n",
        "Exit codes: 0 replayed; 2 unreadable log, no turn found, or a bad argument."
    ))]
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
        /// The log: .tlog, ArduPilot DataFlash (.bin, or its text form), PX4 .ulg.
        #[arg(value_name = "LOG")]
        log: PathBuf,
    },
    /// The vertical profile as a picture (SVG), or the results as CSV for spreadsheets.
    #[command(after_help = concat!(
        "Examples:\n  windhover report /var/lib/windhover/results.jsonl -o profile.svg\n  \
         windhover report --csv results.jsonl > results.csv\n\n",
        "Exit codes: 0 written; 2 unreadable results or output."
    ))]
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
    #[command(after_help = concat!(
        "Examples:\n  windhover export --config /etc/windhover/windhover.toml -o out/ /var/lib/windhover/results.jsonl\n  \
         windhover export --operator-id 001 --airframe-id WH1 -o out/ results.jsonl\n  \
         windhover export --format csv results.jsonl > results.csv\n\n",
        "Exit codes: 0 written (the files are listed on stdout); 2 no ids, nothing to export, or unwritable output."
    ))]
    Export {
        /// Output convention.
        #[arg(long, value_enum, default_value = "uasdc")]
        format: ExportFormat,
        /// Daemon config whose `[export]` gives operator_id and airframe_id.
        #[arg(long)]
        config: Option<PathBuf>,
        /// The campaign's operator id (3 digits); overrides the config.
        #[arg(long)]
        operator_id: Option<String>,
        /// The campaign's airframe id (1-5 letters or digits); overrides the config.
        #[arg(long)]
        airframe_id: Option<String>,
        /// Deprecated spelling of --operator-id.
        #[arg(long, hide = true, conflicts_with = "operator_id")]
        operator: Option<String>,
        /// Deprecated spelling of --airframe-id.
        #[arg(long, hide = true, conflicts_with = "airframe_id")]
        airframe: Option<String>,
        /// The folder for the files (uasdc, required), or the file (csv; default stdout).
        #[arg(short, long)]
        output: Option<PathBuf>,
        /// Results file (JSON lines).
        results: PathBuf,
    },
    /// Check a daemon config (and the airframe it names), or an airframe
    /// file alone, without flying.
    #[command(after_help = concat!(
        "Examples:\n  windhover check-config --config /etc/windhover/windhover.toml\n  \
         windhover check-config --airframe /etc/windhover/airframes/quad-ardupilot.toml\n\n",
        "Exit codes: 0 the config loads (warnings, if any, are printed); 2 it does not (every error found is printed)."
    ))]
    CheckConfig {
        /// Daemon config TOML (the same as --config).
        #[arg(value_name = "FILE", conflicts_with = "config")]
        file: Option<PathBuf>,
        /// Daemon config TOML.
        #[arg(long)]
        config: Option<PathBuf>,
        /// Check this airframe file alone (given without a value, the
        /// older form: FILE is the airframe).
        #[arg(long, num_args = 0..=1)]
        airframe: Option<Option<PathBuf>>,
    },
    /// Write the man pages (one per subcommand) and the bash, zsh and fish
    /// completions into DIR/man and DIR/completions, for packaging.
    #[command(hide = true)]
    GenerateAssets {
        /// The folder.
        dir: PathBuf,
    },
    /// Estimate the wind from one turn's step samples (CSV); prints JSON.
    #[command(after_help = concat!(
        "Examples:\n  windhover estimate --airframe quad.toml point-0.csv\n  \
         windhover estimate --airframe quad.toml --speed-model paper --direction table point-0.csv\n\n",
        "Exit codes: 0 estimated; 2 unreadable samples or airframe, or too few usable steps."
    ))]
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
    // clap takes the older value spellings as aliases without saying which
    // was given; the raw arguments tell.
    for (old, new) in [("power-vector", "power_vector")] {
        if std::env::args().any(|a| a == old || a.ends_with(&format!("={old}"))) {
            deprecated(old, new);
        }
    }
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
            let csv = windhover::report::to_csv(&records);
            match output {
                Some(output) => {
                    std::fs::write(&output, csv).with_context(|| format!("writing {}", output.display()))?;
                    println!("{}", output.display());
                }
                None => print!("{csv}"),
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Export {
            format: ExportFormat::Uasdc,
            config,
            operator_id,
            airframe_id,
            operator,
            airframe,
            output,
            results,
        } => {
            for (old, new, used) in [
                ("--operator", "--operator-id", operator.is_some()),
                ("--airframe", "--airframe-id", airframe.is_some()),
            ] {
                if used {
                    deprecated(old, new);
                }
            }
            let operator = operator_id.or(operator);
            let airframe = airframe_id.or(airframe);
            let Some(output) = output else {
                anyhow::bail!(
                    "export --format uasdc writes one file per flight: give the folder with -o DIR"
                );
            };
            let from_config = match &config {
                Some(c) => load_config(c, None)?.export,
                None => None,
            };
            let operator = operator.or_else(|| from_config.as_ref().map(|i| i.operator_id.clone()));
            let airframe = airframe.or_else(|| from_config.as_ref().map(|i| i.airframe_id.clone()));
            let (Some(operator), Some(airframe)) = (operator, airframe) else {
                anyhow::bail!(
                    "export needs the campaign's operator and airframe ids: [export] operator_id and \
                     airframe_id in --config, or --operator-id and --airframe-id"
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
                    for line in &c.selection {
                        eprintln!("{line}");
                    }
                    print_selfcal(cal);
                    for (what, p) in [
                        ("airframe", &c.airframe_file),
                        ("autopilot parameters", &c.params_file),
                    ] {
                        if let Some(p) = p {
                            eprintln!("{what}: {}", p.display());
                        }
                    }
                    match &c.airframe_file {
                        Some(p) => eprintln!(
                            "adopt it{}: windhover adopt --config {} {}",
                            if config.starts_with("/etc") {
                                " (as root)"
                            } else {
                                ""
                            },
                            config.display(),
                            p.display()
                        ),
                        // Not written: the text goes to stdout rather than nowhere.
                        None => print!("{}", c.airframe_toml.as_deref().unwrap_or_default()),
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
            log: tlog,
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
        Command::CheckConfig {
            file,
            config,
            airframe,
        } => {
            let (file, is_airframe) = match (file.or(config), airframe) {
                (_, Some(Some(a))) => (a, true),
                (Some(f), Some(None)) => {
                    deprecated("check-config FILE --airframe", "check-config --airframe FILE");
                    (f, true)
                }
                (Some(f), None) => (f, false),
                (None, _) => anyhow::bail!("check-config needs --config FILE (or --airframe FILE)"),
            };
            if is_airframe {
                let a = match Airframe::check_file(&file) {
                    Ok((a, _)) => a,
                    Err(errors) => return Ok(config_errors(&errors)),
                };
                println!(
                    "{}: ok ({} motors, speed model {}, direction {})",
                    file.display(),
                    a.motors.len(),
                    a.speed_model.as_str(),
                    a.direction_method.as_str()
                );
                for line in a.summary() {
                    println!("{line}");
                }
                if let Some(w) = a.calibration_warning() {
                    println!("warning: {w}");
                }
            } else {
                let c = match DaemonConfig::check_all(&file) {
                    Ok(c) => c,
                    Err(errors) => return Ok(config_errors(&errors)),
                };
                println!(
                    "{}: ok (link {}, {} motors, {} steps, results {})",
                    file.display(),
                    c.link.address,
                    c.airframe.motors.len(),
                    c.manoeuvre.steps,
                    c.output.results.display()
                );
                for line in c.summary() {
                    println!("{line}");
                }
                for w in c.warnings() {
                    println!("warning: {w}");
                }
            }
            Ok(ExitCode::SUCCESS)
        }
        Command::Adopt { config, airframe } => adopt(&config, &airframe),
        Command::GenerateAssets { dir } => {
            generate_assets(&dir)?;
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
    use windhover::selfcal::{autopilot_params, select, SelfCalSpec};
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
    let (cal, sel) = select(&af, &segments, &SelfCalSpec::default())?;
    for line in windhover::calibrate::selection_table(&sel.rows(), sel.chosen, &sel.reason, "leg") {
        eprintln!("{line}");
    }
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
            even_split: false,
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
    let by = match sel.criterion {
        Criterion::CrossValidation => "chosen by leave-one-turn-out cross-validation",
        Criterion::WhatTheTurnsDetermine => "chosen by what the turns determine",
        Criterion::Forced => "forced by the command line",
    };
    let reason = format!("{by}: {}", sel.reason);
    for line in windhover::calibrate::selection_table(&sel.rows(), sel.chosen, &reason, "turn") {
        eprintln!("{line}");
    }
}

/// `windhover adopt`: the airframe must load, the config's `[airframe]
/// file` is replaced by it (the old file kept as `<name>.before-<time>`),
/// and the config must still load; else the old file is put back.
fn adopt(config: &std::path::Path, airframe: &std::path::Path) -> anyhow::Result<ExitCode> {
    let text =
        std::fs::read_to_string(airframe).with_context(|| format!("reading {}", airframe.display()))?;
    let af = Airframe::from_str(airframe, &text)?;
    DaemonConfig::load(config)?;
    let cfg_text =
        std::fs::read_to_string(config).with_context(|| format!("reading {}", config.display()))?;
    let raw: toml::Table = toml::from_str(&cfg_text).with_context(|| config.display().to_string())?;
    let Some(file) = raw
        .get("airframe")
        .and_then(|a| a.get("file"))
        .and_then(|f| f.as_str())
    else {
        anyhow::bail!(
            "{}: its airframe is written inline under [airframe]; adopt needs `[airframe] file = \"...\"`",
            config.display()
        );
    };
    let target = config.parent().unwrap_or(std::path::Path::new(".")).join(file);
    if std::fs::canonicalize(&target).ok() == std::fs::canonicalize(airframe).ok() {
        println!("{}: already the config's airframe", target.display());
        return Ok(ExitCode::SUCCESS);
    }
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let backup = target.with_file_name(format!(
        "{}.before-{stamp}",
        target
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or("airframe.toml")
    ));
    let had_old = target.exists();
    if had_old {
        std::fs::copy(&target, &backup)
            .with_context(|| format!("keeping {} as {}", target.display(), backup.display()))?;
    }
    std::fs::write(&target, &text).with_context(|| format!("writing {}", target.display()))?;
    if let Err(e) = DaemonConfig::load(config) {
        if had_old {
            std::fs::copy(&backup, &target).with_context(|| format!("restoring {}", target.display()))?;
        }
        anyhow::bail!(
            "{}: does not load with the adopted airframe, left as it was: {e}",
            config.display()
        );
    }
    println!(
        "adopted {} as {} ({}{}); restart the daemon to fly with it (systemctl restart windhover)",
        airframe.display(),
        target.display(),
        af.name,
        if had_old {
            format!("; the old one kept as {}", backup.display())
        } else {
            String::new()
        }
    );
    Ok(ExitCode::SUCCESS)
}

/// `check-config`'s refusal: every error found, each `file:line:col: reason`, on stderr.
fn config_errors(errors: &[windhover::toml_error::ConfigError]) -> ExitCode {
    for e in errors {
        eprintln!("{e}");
    }
    eprintln!(
        "{} error{}",
        errors.len(),
        if errors.len() == 1 { "" } else { "s" }
    );
    ExitCode::from(2)
}

/// An older spelling was used: it works for this release, with a warning.
fn deprecated(old: &str, new: &str) {
    eprintln!("windhover: warning: `{old}` is deprecated and will be removed; use `{new}`");
}

/// The man pages and shell completions, for the package (`.ci/deb-check`
/// installs them from here).
fn generate_assets(dir: &std::path::Path) -> anyhow::Result<()> {
    use clap::CommandFactory;
    let man = dir.join("man");
    let completions = dir.join("completions");
    for d in [&man, &completions] {
        std::fs::create_dir_all(d).with_context(|| d.display().to_string())?;
    }
    let cmd = Cli::command();
    let write_man = |name: &str, c: clap::Command| -> anyhow::Result<()> {
        let mut out = Vec::new();
        clap_mangen::Man::new(c.name(name.to_string())).render(&mut out)?;
        let p = man.join(format!("{name}.1"));
        std::fs::write(&p, out).with_context(|| p.display().to_string())?;
        Ok(())
    };
    write_man("windhover", cmd.clone())?;
    for sub in cmd.get_subcommands().filter(|s| !s.is_hide_set()) {
        write_man(&format!("windhover-{}", sub.get_name()), sub.clone())?;
    }
    for (shell, file) in [
        (clap_complete::Shell::Bash, "windhover"),
        (clap_complete::Shell::Zsh, "_windhover"),
        (clap_complete::Shell::Fish, "windhover.fish"),
    ] {
        let mut out = Vec::new();
        clap_complete::generate(shell, &mut Cli::command(), "windhover", &mut out);
        let p = completions.join(file);
        std::fs::write(&p, out).with_context(|| p.display().to_string())?;
    }
    Ok(())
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
