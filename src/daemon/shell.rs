//! The tokio shell around a [`Core`]: opens and reopens the link, ticks it
//! once a second on the wall clock, sends what it says (signed when
//! configured, and recorded in the tlog) and writes the records it makes.

use std::future::Future;
use std::time::Duration;

use tokio::time::Instant;

use super::calibration::write_calibration;
use super::{CalibrationOutcome, Core, DaemonError, RunMode, MEASURE_DISCOVERY_TIMEOUT, REOPEN_AFTER};
use crate::config::DaemonConfig;
use crate::link::Link;
use crate::point::Record;
use crate::results::{ResultsStore, ResultsWriter};

/// Run the daemon until `shutdown` resolves (or, for `MeasureOnce`, until
/// the point is done). Returns the records written.
pub async fn run(
    cfg: &DaemonConfig,
    mode: RunMode,
    shutdown: impl Future<Output = ()>,
) -> Result<Vec<Record>, DaemonError> {
    let mut shell = Shell::open(cfg, mode).await?;
    let result = drive(cfg, mode, shutdown, &mut shell).await;
    if let Some(t) = shell.tlog.as_mut() {
        t.flush().await;
    }
    result
}

/// Fly the self-calibration pattern once (`windhover self-calibrate`) and
/// return what came of it; the samples, the airframe and the autopilots'
/// parameters are written as [`CalibrationOutcome`] says.
pub async fn self_calibrate(
    cfg: &DaemonConfig,
    shutdown: impl Future<Output = ()>,
) -> Result<CalibrationOutcome, DaemonError> {
    let mode = RunMode::SelfCalibrateOnce;
    let mut shell = Shell::open(cfg, mode).await?;
    let result = drive(cfg, mode, shutdown, &mut shell).await;
    if let Some(t) = shell.tlog.as_mut() {
        t.flush().await;
    }
    result?;
    shell.calibrations.pop().ok_or(DaemonError::Interrupted)
}

impl Shell {
    async fn open(cfg: &DaemonConfig, mode: RunMode) -> Result<Shell, DaemonError> {
        crate::signing::check(cfg.link.signing_key_file.as_deref(), cfg.link.require_signing)
            .map_err(DaemonError::Signing)?;
        let mut shell = Shell {
            core: Core::new(cfg, mode),
            results: ResultsStore::new(ResultsWriter::new(&cfg.output.results)),
            records: Vec::new(),
            epoch: Instant::now(),
            signer: match &cfg.link.signing_key_file {
                Some(p) => Some(crate::signing::Signer::new(
                    crate::signing::load_key(p).map_err(DaemonError::Signing)?,
                    0,
                    Some(cfg.link.signing_timestamp_file.clone().unwrap_or_else(|| {
                        cfg.output
                            .results
                            .parent()
                            .unwrap_or(std::path::Path::new("."))
                            .join("signing-timestamp")
                    })),
                )),
                None => None,
            },
            sequence: 0,
            tlog: None,
            calibrations: Vec::new(),
        };
        shell.tlog = match &cfg.output.tlog {
            Some(p) => match crate::tlog::TlogWriter::create(p).await {
                Ok(t) => Some(t),
                Err(e) => {
                    tracing::error!("tlog {}: {e}; not recording the link", p.display());
                    None
                }
            },
            None => None,
        };
        Ok(shell)
    }
}

/// The connect / read / tick loop of [`run`].
async fn drive(
    cfg: &DaemonConfig,
    mode: RunMode,
    shutdown: impl Future<Output = ()>,
    shell: &mut Shell,
) -> Result<Vec<Record>, DaemonError> {
    tokio::pin!(shutdown);
    let mut notifier = crate::notify::Notifier::from_env();
    'reconnect: loop {
        // Waiting for a link is not a hang: the watchdog hears from here too.
        notifier.alive(std::time::Instant::now());
        let open = crate::link::open(&cfg.link);
        tokio::pin!(open);
        // A TCP connect can hang for minutes: keep pinging meanwhile.
        let mut waiting = tokio::time::interval(Duration::from_secs(1));
        let opened = loop {
            tokio::select! {
                _ = &mut shutdown => {
                    notifier.stopping();
                    return shell.finish(true);
                }
                l = &mut open => break l,
                _ = waiting.tick() => notifier.alive(std::time::Instant::now()),
            }
        };
        let mut link = match opened {
            Ok(l) => l,
            Err(e) => {
                tracing::warn!("connecting {}: {e}; retrying", cfg.link.address);
                notifier.status(&format!("connecting {}: {e}", cfg.link.address));
                tokio::select! {
                    _ = &mut shutdown => {
                        notifier.stopping();
                        return shell.finish(true);
                    }
                    _ = tokio::time::sleep(Duration::from_secs(2)) => continue 'reconnect,
                }
            }
        };
        tracing::info!("link {} open", cfg.link.address);
        notifier.ready(&format!("link {} open", cfg.link.address));
        let mut beat = tokio::time::interval(Duration::from_secs(1));
        beat.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        loop {
            tokio::select! {
                _ = &mut shutdown => {
                    notifier.stopping();
                    shell.core.handle_shutdown();
                    shell.flush(&link).await;
                    // Give the restore command a moment to be answered.
                    shell.linger(&mut link, Duration::from_secs(2)).await;
                    shell.report_drops(&link);
                    return shell.finish(true);
                }
                m = link.rx.recv() => match m {
                    Some(frame) => {
                        if let Some(t) = shell.tlog.as_mut() {
                            t.record(&frame.header, &frame.msg).await;
                        }
                        let now = shell.epoch.elapsed();
                        shell.core.handle_frame(now, frame);
                    }
                    None => {
                        tracing::warn!("link closed; reconnecting");
                        shell.core.handle_disconnect();
                        shell.store();
                        tokio::time::sleep(Duration::from_secs(1)).await;
                        continue 'reconnect;
                    }
                },
                _ = beat.tick() => {
                    let now = shell.epoch.elapsed();
                    crate::notify::stall_for_test(now);
                    // Pinged from this loop, so a loop stuck anywhere stops it.
                    notifier.alive(std::time::Instant::now());
                    shell.results.retry();
                    let multi_thread = tokio::runtime::Handle::current().runtime_flavor()
                        == tokio::runtime::RuntimeFlavor::MultiThread;
                    if shell.core.fits_pending() && multi_thread {
                        // A self-calibration's fit takes seconds: the link's
                        // reader goes on meanwhile, so no frame is lost and
                        // the vehicle's clock runs on unbroken (a
                        // current-thread runtime cannot hand its tasks over,
                        // and waits as before).
                        tokio::task::block_in_place(|| shell.core.handle_tick(now));
                    } else {
                        shell.core.handle_tick(now);
                    }
                    if mode != RunMode::Daemon
                        && shell.core.autopilot().is_none()
                        && now > MEASURE_DISCOVERY_TIMEOUT
                    {
                        return Err(DaemonError::Refused(format!("no autopilot heard on {}", cfg.link.address)));
                    }
                    if let Some((since, why)) = shell.core.refused() {
                        let wait = Duration::from_secs_f64(cfg.trigger.start_timeout_s);
                        if mode != RunMode::Daemon && now.saturating_sub(since) > wait {
                            let missing = shell.core.link_quality().missing(now);
                            let why = if missing.is_empty() {
                                why.to_string()
                            } else {
                                format!("{why} (not arriving, asked again: {})", missing.join(", "))
                            };
                            return Err(DaemonError::Refused(why));
                        }
                    }
                    // A transport that stays open but silent (a TCP peer that
                    // hung, a serial adapter re-enumerated): open it afresh.
                    if shell.core.silent_for(now).is_some_and(|d| d > REOPEN_AFTER) {
                        tracing::warn!("link silent for {} s: reopening {}", REOPEN_AFTER.as_secs(), cfg.link.address);
                        shell.core.handle_disconnect();
                        shell.store();
                        shell.report_drops(&link);
                        continue 'reconnect;
                    }
                }
            }
            shell.flush(&link).await;
            if shell.core.is_finished() && mode != RunMode::Daemon {
                // Let the restore command go out and be answered.
                shell.linger(&mut link, Duration::from_millis(500)).await;
                shell.report_drops(&link);
                return shell.finish(false);
            }
        }
    }
}

/// The I/O around a [`Core`]: sends what it says, writes what it records.
struct Shell {
    core: Core,
    results: ResultsStore,
    records: Vec<Record>,
    epoch: Instant,
    signer: Option<crate::signing::Signer>,
    sequence: u8,
    /// The link recorded both ways, as a GCS would log it.
    tlog: Option<crate::tlog::TlogWriter>,
    /// Self-calibration flights finished, their files written.
    calibrations: Vec<CalibrationOutcome>,
}

impl Shell {
    fn store(&mut self) {
        while let Some((record, samples)) = self.core.poll_record() {
            // Never lose a point: what the disk does not take waits (and
            // the journal gets it whole).
            let record = self.results.push(record, samples);
            self.records.push(record);
        }
        while let Some(mut c) = self.core.poll_calibration() {
            write_calibration(&self.core.cfg, self.results.writer().path(), &mut c);
            self.calibrations.push(c);
        }
    }

    /// Say what the link refused before it goes.
    fn report_drops(&self, link: &Link) {
        let n = link.stats().dropped();
        if n > 0 {
            tracing::warn!(
                "link {}: {n} datagrams dropped from other sources",
                self.core.cfg.link.address
            );
        }
    }

    async fn flush(&mut self, link: &Link) {
        self.store();
        let mut header = self.core.header();
        while let Some(m) = self.core.poll_transmit() {
            let sent = match &mut self.signer {
                Some(signer) => {
                    header.sequence = self.sequence;
                    self.sequence = self.sequence.wrapping_add(1);
                    let raw = signer.sign(header, &m);
                    link.send_raw(&raw).await
                }
                None => link.send(&header, &m).await,
            };
            if let Err(e) = sent {
                tracing::warn!("send failed: {e}");
            }
            if let Some(t) = self.tlog.as_mut() {
                t.record(&header, &m).await;
            }
        }
    }

    async fn linger(&mut self, link: &mut Link, d: Duration) {
        let until = Instant::now() + d;
        while let Ok(Some(frame)) = tokio::time::timeout_at(until, link.rx.recv()).await {
            let now = self.epoch.elapsed();
            self.core.handle_frame(now, frame);
            self.flush(link).await;
        }
    }

    fn finish(&mut self, interrupted: bool) -> Result<Vec<Record>, DaemonError> {
        self.store();
        self.results.retry();
        if self.results.pending() > 0 {
            tracing::error!(
                "{} points could not be written to {}: they are in the journal above",
                self.results.pending(),
                self.results.writer().path().display()
            );
        }
        if self.core.mode == RunMode::SelfCalibrateOnce && self.calibrations.is_empty() {
            return Err(DaemonError::Interrupted);
        }
        if self.core.mode == RunMode::MeasureOnce {
            match self.records.last() {
                None if interrupted => return Err(DaemonError::Interrupted),
                None => return Err(DaemonError::Interrupted),
                Some(r) if !r.status.is_ok() => {
                    return Err(DaemonError::Aborted {
                        reason: r.status.reason().map(|r| r.to_string()).unwrap_or_default(),
                        record: Box::new(r.clone()),
                    })
                }
                Some(_) => {}
            }
        }
        Ok(std::mem::take(&mut self.records))
    }
}
