//! What a person reads: where the log goes, and how figures and names are
//! written in it.
//!
//! Under systemd, with stderr connected to the journal (`JOURNAL_STREAM`
//! names that stream), each event goes to journald natively, with its
//! priority and without a timestamp of windhover's own: the journal stamps
//! every entry, and a second stamp in the text only doubles it. Should the
//! journal's socket not answer, the same stream gets plain lines that begin
//! with the syslog priority (`<4>`), which journald takes off and keeps as
//! the entry's priority. Anywhere else (a terminal, a pipe, a file) the log
//! is tracing's usual format on stderr, without each event's module path,
//! which tells an operator nothing.
//!
//! `RUST_LOG`, when set and valid, chooses what is logged; otherwise the
//! level the command line asked for (`-v`, `-vv`).
//!
//! The figures are rounded to what they can carry: a wind speed to 0.01 m/s,
//! a direction to a whole degree, heights to 0.1 m; an absent value reads
//! "-", never `None` or `NaN`.

use std::fmt::Write as _;

use tracing_subscriber::fmt::format::{self, FormatEvent, FormatFields};
use tracing_subscriber::fmt::FmtContext;
use tracing_subscriber::layer::SubscriberExt as _;
use tracing_subscriber::registry::LookupSpan;
use tracing_subscriber::util::SubscriberInitExt as _;
use tracing_subscriber::EnvFilter;

use crate::input::Flavour;

/// Install the process's logger: journald under systemd, stderr elsewhere
/// (see the module's documentation). `default_filter` applies when
/// `RUST_LOG` is unset or unreadable ("info", "debug", ...). Call once.
pub fn init(default_filter: &str) {
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new(default_filter));
    let registry = tracing_subscriber::registry().with(filter);
    if stderr_is_journal() {
        match tracing_journald::layer() {
            Ok(journald) => registry.with(journald).init(),
            Err(_) => registry
                .with(
                    tracing_subscriber::fmt::layer()
                        .with_writer(std::io::stderr)
                        .with_ansi(false)
                        .event_format(SyslogPrefix),
                )
                .init(),
        }
    } else {
        registry
            .with(
                tracing_subscriber::fmt::layer()
                    .with_writer(std::io::stderr)
                    .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
                    .with_target(false),
            )
            .init();
    }
}

/// Whether stderr is the journal's stream. `JOURNAL_STREAM` alone is not
/// enough: a child of a service inherits it even when its stderr goes to
/// a file or a pipe, so systemd's rule is to compare the device and inode
/// it names with stderr's own.
fn stderr_is_journal() -> bool {
    let Some(stream) = std::env::var_os("JOURNAL_STREAM") else {
        return false;
    };
    let Some(named) = stream.to_str().and_then(parse_journal_stream) else {
        return false;
    };
    stderr_identity() == Some(named)
}

/// `JOURNAL_STREAM`'s `device:inode`, both decimal, as systemd writes it.
fn parse_journal_stream(s: &str) -> Option<(u64, u64)> {
    let (dev, ino) = s.trim().split_once(':')?;
    Some((dev.parse().ok()?, ino.parse().ok()?))
}

/// The device and inode of what stderr is connected to.
#[cfg(unix)]
fn stderr_identity() -> Option<(u64, u64)> {
    use std::os::fd::AsFd as _;
    use std::os::unix::fs::MetadataExt as _;
    // A duplicate of the descriptor, so that the file closed at the end of
    // this function is the duplicate and stderr stays open.
    let fd = std::io::stderr().as_fd().try_clone_to_owned().ok()?;
    let meta = std::fs::File::from(fd).metadata().ok()?;
    Some((meta.dev(), meta.ino()))
}

#[cfg(not(unix))]
fn stderr_identity() -> Option<(u64, u64)> {
    None
}

/// The syslog priority of a tracing level, as tracing-journald maps them
/// (so that `journalctl -p` selects alike whichever way an entry came):
/// error 3, warning 4, info 5 (notice), debug 6, trace 7.
fn syslog_priority(level: tracing::Level) -> u8 {
    match level {
        tracing::Level::ERROR => 3,
        tracing::Level::WARN => 4,
        tracing::Level::INFO => 5,
        tracing::Level::DEBUG => 6,
        _ => 7,
    }
}

/// An event as one plain line for journald's stream: the `<N>` priority,
/// then the message; no time (the journal has it) and no level word (the
/// priority is the level).
struct SyslogPrefix;

impl<S, N> FormatEvent<S, N> for SyslogPrefix
where
    S: tracing::Subscriber + for<'a> LookupSpan<'a>,
    N: for<'a> FormatFields<'a> + 'static,
{
    fn format_event(
        &self,
        ctx: &FmtContext<'_, S, N>,
        mut writer: format::Writer<'_>,
        event: &tracing::Event<'_>,
    ) -> std::fmt::Result {
        write!(writer, "<{}>", syslog_priority(*event.metadata().level()))?;
        ctx.field_format().format_fields(writer.by_ref(), event)?;
        writeln!(writer)
    }
}

/// The autopilot's name as its project writes it: "ArduPilot", "PX4".
pub fn autopilot_name(f: Flavour) -> &'static str {
    match f {
        Flavour::ArduPilot => "ArduPilot",
        Flavour::Px4 => "PX4",
    }
}

/// `v` to `decimals` places, or "-" when there is none (absent, or not a
/// finite number). A value that rounds to zero is written without a sign.
pub fn figure(v: Option<f64>, decimals: usize) -> String {
    let Some(x) = v.filter(|x| x.is_finite()) else {
        return "-".to_string();
    };
    let s = format!("{x:.decimals$}");
    let negative_zero = s
        .strip_prefix('-')
        .is_some_and(|digits| digits.bytes().all(|b| b == b'0' || b == b'.'));
    if negative_zero {
        s[1..].to_string()
    } else {
        s
    }
}

/// `v` to `decimals` places with its unit ("3.08 m/s"), or "-".
pub fn quantity(v: Option<f64>, decimals: usize, unit: &str) -> String {
    match v.filter(|x| x.is_finite()) {
        Some(_) => format!("{} {unit}", figure(v, decimals)),
        None => "-".to_string(),
    }
}

/// A direction in whole degrees, 0 to 359 ("238 deg"), or "-": 359.6
/// reads 0, as a compass does.
pub fn bearing(v: Option<f64>) -> String {
    match v.filter(|x| x.is_finite()) {
        // abs: a direction just west of north rounds to -0.
        Some(d) => format!("{:.0} deg", d.round().rem_euclid(360.0).abs()),
        None => "-".to_string(),
    }
}

/// A wind as the log and the demo write it: "5.93 m/s from 238 deg
/// (+-0.08, +-3.2)", the standard errors of speed (m/s) and direction
/// (deg) in brackets, "-" for one that is absent, the brackets left out
/// when both are; "no wind estimate" without a speed or a direction.
pub fn wind(
    speed_mps: Option<f64>,
    from_deg: Option<f64>,
    speed_se_mps: Option<f64>,
    from_se_deg: Option<f64>,
) -> String {
    let known = |v: Option<f64>| v.is_some_and(f64::is_finite);
    if !known(speed_mps) || !known(from_deg) {
        return "no wind estimate".to_string();
    }
    let mut s = format!("{} from {}", quantity(speed_mps, 2, "m/s"), bearing(from_deg));
    if known(speed_se_mps) || known(from_se_deg) {
        let pm = |v: Option<f64>, decimals: usize| match v.filter(|x| x.is_finite()) {
            Some(_) => format!("+-{}", figure(v, decimals)),
            None => "-".to_string(),
        };
        let _ = write!(s, " ({}, {})", pm(speed_se_mps, 2), pm(from_se_deg, 1));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn journal_stream_is_device_and_inode() {
        assert_eq!(parse_journal_stream("8:123456"), Some((8, 123_456)));
        assert_eq!(parse_journal_stream(" 0:1\n"), Some((0, 1)));
        for bad in ["", "8", "8:", ":1", "a:b", "8:-1"] {
            assert_eq!(parse_journal_stream(bad), None, "{bad}");
        }
    }

    #[test]
    fn priorities_as_syslog_numbers_them() {
        assert_eq!(syslog_priority(tracing::Level::ERROR), 3);
        assert_eq!(syslog_priority(tracing::Level::WARN), 4);
        assert_eq!(syslog_priority(tracing::Level::INFO), 5);
        assert_eq!(syslog_priority(tracing::Level::DEBUG), 6);
        assert_eq!(syslog_priority(tracing::Level::TRACE), 7);
    }
}
