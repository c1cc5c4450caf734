//! `windhover calibrate`'s model selection judged on turns our simulator
//! did not fly: ArduCopter SITL's own physics, recorded into
//! `tests/data/ardupilot-turns.jsonl.gz` (both quad frames, steady and
//! turbulent wind, 1-12 m/s, 16 and 5 steps). Calibrated on some of the
//! turns, with the wind the firmware was told to blow as the reference,
//! the airframe must estimate the others about as well as the plain
//! quadratic-plus-linear drag does, and its reported uncertainty must
//! cover its errors. The accuracy bench prints the same comparison for
//! every model (`cargo bench --bench accuracy -- --recorded-only`).

#[path = "../benches/common/recorded.rs"]
mod recorded;

use std::path::Path;

use recorded::{Fared, Model};
use windhover::calibrate::RefTurn;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// The selected and the plain model over the bench's calibration sets of
/// `recorded::SIZES[k]` turns of `frame`.
fn compare(frame: &str, k: usize) -> (Fared, Fared) {
    let n = recorded::SIZES[k];
    let rec = recorded::load(root()).unwrap();
    let (af, _) = recorded::airframe(root()).unwrap();
    let turns: Vec<&RefTurn> = rec.iter().map(|r| &r.turn).collect();
    let (pool, heldout) = recorded::pools(&rec, frame);
    let sets = recorded::bench_sets(&pool, k);
    assert_eq!(sets.len(), recorded::SETS);
    let sel = recorded::fare(&af, Model::Selected, &turns, &sets, &heldout);
    let plain = recorded::fare(&af, Model::PLAIN, &turns, &sets, &heldout);
    eprintln!(
        "{frame} frame, {n} turns: selected {:.3} m/s (chosen: {:?}), plain {:.3}, own scatter {:.3}; \
         coverage {:.0} % within 1 se, {:.0} % within 2",
        sel.mean_rmse(),
        sel.chosen,
        plain.mean_rmse(),
        sel.mean_scatter(),
        100.0 * sel.coverage(1.0),
        100.0 * sel.coverage(2.0)
    );
    (sel, plain)
}

#[test]
fn the_recorded_turns_are_both_frames_steady_and_turbulent() {
    let rec = recorded::load(root()).unwrap();
    assert_eq!(rec.len(), 64);
    for frame in ["+", "x"] {
        let of: Vec<_> = rec.iter().filter(|r| r.frame == frame).collect();
        assert_eq!(of.len(), 32, "{frame}");
        assert_eq!(of.iter().filter(|r| r.turbulence_mps > 0.0).count(), 16);
        assert_eq!(of.iter().filter(|r| r.turn.steps.len() == 5).count(), 16);
        assert!(of
            .iter()
            .all(|r| r.turn.steps.len() == 5 || r.turn.steps.len() == 16));
    }
}

#[test]
fn the_selected_model_is_never_worse_than_quadratic_plus_linear_by_more_than_the_scatter() {
    for frame in ["+", "x"] {
        for (k, n) in recorded::SIZES.into_iter().enumerate() {
            let (sel, plain) = compare(frame, k);
            assert_eq!(sel.failed + plain.failed, 0, "{frame} {n}: calibrations failed");
            for (i, ((s, p), scatter)) in sel.rmse.iter().zip(&plain.rmse).zip(&sel.scatter).enumerate() {
                assert!(
                    s - p <= *scatter,
                    "{frame} frame, {n} turns, set {i}: selected {s:.3} m/s, plain {p:.3}, scatter {scatter:.3}"
                );
            }
        }
    }
}

#[test]
fn a_calibration_from_few_turns_reports_an_uncertainty_that_covers_its_errors() {
    for frame in ["+", "x"] {
        for (k, n) in recorded::SIZES.into_iter().enumerate().filter(|&(_, n)| n <= 3) {
            let (sel, _) = compare(frame, k);
            let (one, two) = (sel.coverage(1.0), sel.coverage(2.0));
            // Not overconfident (a 1-sigma interval must hold about 68 %,
            // a 2-sigma about 95 %), nor so wide that it holds everything.
            // Few turns' errors are heavy-tailed (a fit from two nearby
            // winds extrapolates badly): a Gaussian sd that covers the
            // tail at 2 sigma holds more than 68 % at 1 (86-94 % here).
            assert!(
                (0.55..=0.97).contains(&one),
                "{frame} frame, {n} turns: {:.0} % within 1 se",
                100.0 * one
            );
            assert!(
                two >= 0.85,
                "{frame} frame, {n} turns: {:.0} % within 2 se",
                100.0 * two
            );
        }
    }
}
