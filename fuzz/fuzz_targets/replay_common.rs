//! What the three log-reader targets share: arbitrary bytes, given the
//! format's magic first where they lack it, through
//! `windhover::replay::replay` (the reader, the segmentation into turns and
//! the evaluation of each), every record serialised.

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

/// One input as a log of `format`, which starts with `magic`.
pub fn replay_as(data: &[u8], magic: &[u8], format: LogFormat) {
    let af = airframe();
    let opts = windhover::estimator::Options::from_airframe(af);
    let mut bytes = Vec::with_capacity(magic.len() + data.len());
    if !data.starts_with(magic) {
        bytes.extend_from_slice(magic);
    }
    bytes.extend_from_slice(data);
    if LogFormat::of(&bytes) != format {
        return;
    }
    if let Ok(out) = replay(&bytes, af, opts) {
        for r in &out.records {
            let _ = serde_json::to_string(r);
        }
    }
}
