//! Arbitrary bytes as a ulog log through `windhover::replay::replay`: the
//! reader, the segmentation into turns, and the evaluation of each. The
//! input is given the format's magic bytes first (when it lacks them), so
//! the fuzzer spends its time inside this reader.

#![no_main]

use libfuzzer_sys::fuzz_target;
use windhover::replay::{replay, LogFormat};

const AIRFRAME: &str = include_str!("../../config/airframes/sitl-quad.toml");

/// The airframe, parsed once (not per input).
fn airframe() -> &'static windhover::airframe::Airframe {
    static AF: std::sync::OnceLock<windhover::airframe::Airframe> = std::sync::OnceLock::new();
    AF.get_or_init(|| {
        windhover::airframe::Airframe::from_str(std::path::Path::new("sitl-quad.toml"), AIRFRAME)
            .expect("the bundled airframe")
    })
}

fuzz_target!(|data: &[u8]| {
    let af = airframe();
    let opts = windhover::estimator::Options::from_airframe(af);
    let magic: &[u8] = &windhover::ulog::MAGIC;
    let mut bytes = Vec::with_capacity(magic.len() + data.len());
    if !data.starts_with(magic) {
        bytes.extend_from_slice(magic);
    }
    bytes.extend_from_slice(data);
    if LogFormat::of(&bytes) != LogFormat::Ulog {
        return;
    }
    if let Ok(out) = replay(&bytes, af, opts) {
        for r in &out.records {
            let _ = serde_json::to_string(r);
        }
    }
});
