//! Arbitrary bytes as a PX4 ULog file through `windhover::replay::replay`
//! (see `replay_common.rs`).

#![no_main]

use libfuzzer_sys::fuzz_target;
use windhover::replay::LogFormat;

#[path = "replay_common.rs"]
mod replay_common;

fuzz_target!(|data: &[u8]| {
    replay_common::replay_as(data, &windhover::ulog::MAGIC, LogFormat::Ulog);
});
