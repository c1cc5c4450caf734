//! Decode-and-handle: arbitrary link bytes through the daemon's receive
//! path (`windhover::daemon::feed_bytes`, the same MAVLink 1/2 parser the
//! connection uses), then a tick, then everything the daemon would send is
//! encoded and every record serialised as the results writer does.
//!
//! The input is fed twice: once at t = 0.5 s, then again after a 4 s
//! silence (link-loss detection and recovery), so a single input can walk
//! discovery, a trigger, an abort and a reconnect.

#![no_main]

use std::path::Path;
use std::time::Duration;

use libfuzzer_sys::fuzz_target;
use mavlink::MavlinkVersion;
use windhover::config::DaemonConfig;
use windhover::daemon::{feed_bytes, Core, RunMode};

const AIRFRAME: &str = include_str!("../../config/airframes/sitl-quad.toml");

const CONFIG: &str = r#"
[link]
address = "udpout:127.0.0.1:14550"
[airframe]
file = "sitl-quad.toml"
[manoeuvre]
steps = 4
settle_s = 0.0
dwell_s = 0.2
step_timeout_s = 1.0
[control]
take_control = true
allow_unsigned_take_control = true
[trigger]
on_start = true
profile_alts_m = [10.0, 20.0]
[output]
results = "/nonexistent/fuzz-results.jsonl"
"#;

fn config() -> DaemonConfig {
    DaemonConfig::from_text(Path::new("fuzz.toml"), CONFIG, Path::new("."), Some(AIRFRAME))
        .expect("the fuzz config is valid")
}

fn drain(core: &mut Core) {
    let header = core.header();
    let mut buf = Vec::with_capacity(300);
    while let Some(m) = core.poll_transmit() {
        buf.clear();
        mavlink::write_versioned_msg(&mut buf, MavlinkVersion::V2, header, &m)
            .expect("every outgoing message encodes");
    }
    while let Some((record, samples)) = core.poll_record() {
        serde_json::to_string(&record).expect("every record serialises");
        let _ = windhover::samples::to_csv(&samples);
    }
}

fuzz_target!(|data: &[u8]| {
    thread_local! {
        static CFG: DaemonConfig = config();
    }
    let mut core = CFG.with(|c| Core::new(c, RunMode::Daemon));
    let ms = Duration::from_millis;
    feed_bytes(&mut core, ms(500), data);
    core.handle_tick(ms(1000));
    drain(&mut core);
    // Silence past LINK_TIMEOUT, then the same bytes again.
    core.handle_tick(ms(5000));
    drain(&mut core);
    feed_bytes(&mut core, ms(5500), data);
    core.handle_tick(ms(6000));
    drain(&mut core);
    core.handle_shutdown();
    drain(&mut core);
});
