//! The point's unit tests. The record's enums must be written and read by
//! the names the results have always used.

use super::*;
use crate::airframe::{DirectionMethod, SpeedModel};
use crate::status::AbortReason;

#[test]
fn the_enums_are_written_as_the_results_always_were() {
    let cases: [(String, &str); 9] = [
        (serde_json::to_string(&Status::Ok).unwrap(), "\"ok\""),
        (
            serde_json::to_string(&Status::Aborted(AbortReason::Tilt(31.0))).unwrap(),
            "\"aborted: tilt 31 deg > max_tilt_deg\"",
        ),
        (
            serde_json::to_string(&PowerSignal::EscPower).unwrap(),
            "\"esc_power\"",
        ),
        (serde_json::to_string(&PowerSignal::None).unwrap(), "\"none\""),
        (serde_json::to_string(&SpeedModel::Drag).unwrap(), "\"drag\""),
        (
            serde_json::to_string(&DirectionMethod::PowerVector).unwrap(),
            "\"power_vector\"",
        ),
        (
            serde_json::to_string(&TurnMode::Continuous).unwrap(),
            "\"continuous\"",
        ),
        (
            Status::Aborted(AbortReason::Logged("x: y".into())).to_string(),
            "aborted: x: y",
        ),
        (
            PowerSignal::from(Some(PowerSource::ServoPwm)).to_string(),
            "servo_pwm",
        ),
    ];
    for (got, want) in cases {
        assert_eq!(got, want);
    }
    for text in [
        "ok",
        "aborted: mode changed to LOITER: pilot has control",
        "aborted: ",
    ] {
        let s: Status = serde_json::from_str(&format!("\"{text}\"")).unwrap();
        assert_eq!(s.to_string(), text);
    }
    assert!(serde_json::from_str::<Status>("\"fine\"").is_err());
    assert!(serde_json::from_str::<PowerSignal>("\"esc_amps\"").is_err());
    assert_eq!(
        Status::Aborted(AbortReason::Logged("why".into()))
            .reason()
            .map(|r| r.to_string()),
        Some("why".to_string())
    );
    assert!(Status::Ok.is_ok() && !Status::Aborted(AbortReason::Logged("ok".into())).is_ok());
}
