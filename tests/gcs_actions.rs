//! The QGroundControl buttons: `config/qgc/windhover-actions.json`
//! is a QGC "MavlinkActions" file. Checked here by the rules QGC's
//! MavlinkActionManager loads it with (fileType, version 1, `actions` with
//! string `label` and `description`, number `mavCmd`, optional number
//! `compId` (default the autopilot, 1) and `param1`..`param7` (default 0)),
//! then each button's COMMAND_LONG, as QGC sends it to the active vehicle's
//! system id and the action's component, goes to the daemon, which must
//! accept it and start the job it names.

mod common;

use common::*;
use mavlink::dialects::ardupilotmega::{MavCmd, MavMessage, MavResult};
use windhover::daemon::RunMode;

const FILE: &str = include_str!("../config/qgc/windhover-actions.json");

/// One button, as QGC reads it.
struct Action {
    label: String,
    mav_cmd: u32,
    comp_id: u8,
    params: [f32; 7],
}

fn load() -> Vec<Action> {
    let v: serde_json::Value = serde_json::from_str(FILE).expect("valid JSON");
    assert_eq!(v["fileType"], "MavlinkActions", "QGC checks the file type");
    assert_eq!(v["version"], 1, "QGC reads version 1");
    let actions = v["actions"].as_array().expect("`actions` is an array");
    assert!(!actions.is_empty());
    let known = [
        "label",
        "description",
        "mavCmd",
        "compId",
        "param1",
        "param2",
        "param3",
        "param4",
        "param5",
        "param6",
        "param7",
    ];
    actions
        .iter()
        .map(|a| {
            let o = a.as_object().expect("each action an object");
            // QGC ignores other keys; here they are a typo to catch.
            for k in o.keys() {
                assert!(known.contains(&k.as_str()), "unknown key {k}");
            }
            let label = o["label"].as_str().expect("label a string").to_string();
            assert!(o["description"].is_string(), "{label}: description a string");
            let num = |k: &str, default: f64| match o.get(k) {
                None => default,
                Some(x) => x.as_f64().unwrap_or_else(|| panic!("{label}: {k} a number")),
            };
            let mut params = [0.0_f32; 7];
            for (i, p) in params.iter_mut().enumerate() {
                *p = num(&format!("param{}", i + 1), 0.0) as f32;
            }
            Action {
                mav_cmd: num("mavCmd", f64::NAN) as u32,
                comp_id: num("compId", 1.0) as u8,
                params,
                label,
            }
        })
        .collect()
}

/// The COMMAND_LONG QGC sends for an action: to the active vehicle's
/// system (1) and the action's component.
fn command_long(a: &Action) -> MavMessage {
    let command = match a.mav_cmd {
        31010 => MavCmd::MAV_CMD_USER_1,
        n => panic!("{}: MAV_CMD {n} is not one windhover answers", a.label),
    };
    let to = windhover::outbound::Target {
        system: 1,
        component: a.comp_id,
    };
    windhover::outbound::command_long(to, command, a.params)
}

#[test]
fn every_qgc_button_starts_its_job() {
    let actions = load();
    let want = [
        ("measure here", "windhover: turn of"),
        ("profile", "windhover: climbing to 25 m"),
        ("self-calibrate", "windhover: self-cal pattern"),
    ];
    assert_eq!(actions.len(), want.len());
    for (a, (name, text)) in actions.iter().zip(want) {
        assert!(a.label.contains(name), "{}", a.label);
        assert_eq!(a.comp_id, 191, "{}: to windhover's component", a.label);
        let cfg = base_config(4) + "[trigger]\nprofile_alts_m = [25.0]\n";
        let mut p = Pair::new(
            &daemon_config(&cfg, GUESS_AIRFRAME),
            RunMode::Daemon,
            light_wind(windhover_sitl::scenario::Flavour::Ardupilot, 3.0, 90.0, 7),
        );
        p.run_for(3.0);
        p.deliver_from_gcs(command_long(a));
        p.run_for(5.0);
        assert_eq!(
            p.acks(MavCmd::MAV_CMD_USER_1),
            vec![MavResult::MAV_RESULT_ACCEPTED],
            "{}",
            a.label
        );
        let texts = p.status_texts();
        assert!(
            texts.iter().any(|t| t.starts_with(text)),
            "{}: {texts:?}",
            a.label
        );
    }
}
