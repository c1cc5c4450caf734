//! The daemon's markers: the STATUSTEXT lines that say where a turn starts,
//! how far it got, and how it ended. `replay` finds the daemon's turns in a
//! tlog by them, so their text is a fixed grammar, written and read here
//! and nowhere else (a reworded message would otherwise silently break
//! replay):
//!
//! ```text
//! windhover: turn of <steps> steps
//! windhover: continuous turn of <bins> bins, <turns> turns
//! windhover: step <done>/<of> done
//! WIND <speed, 1 decimal> m/s from <from, 0 decimals> deg (+-<speed se, 1>, +-<from se, 0>)
//! windhover: aborted: <reason>
//! ```
//!
//! Every line fits one STATUSTEXT (50 bytes) except an abort's, whose
//! reason may be cut off there; the reader takes what arrived.

use std::fmt;

/// One marker.
#[derive(Debug, Clone, PartialEq)]
pub enum Marker {
    /// A stepped turn starts.
    Turn {
        /// Steps planned.
        steps: usize,
    },
    /// A continuous turn starts.
    ContinuousTurn {
        /// Heading bins.
        bins: usize,
        /// Full turns.
        turns: usize,
    },
    /// Progress through a stepped turn.
    StepDone {
        /// Steps done.
        done: usize,
        /// Steps planned.
        of: usize,
    },
    /// The point ended with a wind (as published in WIND).
    Wind {
        /// m/s.
        speed_mps: f64,
        /// Where the wind comes from, deg.
        from_deg: f64,
        /// Standard error of the speed, m/s.
        speed_se_mps: f64,
        /// Standard error of the direction, deg.
        from_se_deg: f64,
    },
    /// The point or pattern was aborted.
    Aborted {
        /// Why.
        reason: String,
    },
}

const TURN: (&str, &str) = ("windhover: turn of ", " steps");
const CONTINUOUS: &str = "windhover: continuous turn of ";
const STEP: (&str, &str) = ("windhover: step ", " done");
const ABORTED: &str = "windhover: aborted: ";

impl fmt::Display for Marker {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Marker::Turn { steps } => write!(f, "{}{steps}{}", TURN.0, TURN.1),
            Marker::ContinuousTurn { bins, turns } => write!(f, "{CONTINUOUS}{bins} bins, {turns} turns"),
            Marker::StepDone { done, of } => write!(f, "{}{done}/{of}{}", STEP.0, STEP.1),
            Marker::Wind {
                speed_mps,
                from_deg,
                speed_se_mps,
                from_se_deg,
            } => write!(
                f,
                "WIND {speed_mps:.1} m/s from {from_deg:.0} deg (+-{speed_se_mps:.1}, +-{from_se_deg:.0})"
            ),
            Marker::Aborted { reason } => write!(f, "{ABORTED}{reason}"),
        }
    }
}

impl Marker {
    /// Read a STATUSTEXT (NUL padding and surrounding blanks ignored); None
    /// for any other text, or a marker whose numbers do not parse.
    pub fn parse(text: &str) -> Option<Marker> {
        let text = text.trim_end_matches('\0').trim();
        let count = |s: &str| s.parse::<usize>().ok();
        if let Some(n) = text.strip_prefix(TURN.0).and_then(|r| r.strip_suffix(TURN.1)) {
            // A turn has two steps or more.
            return count(n).filter(|n| *n >= 2).map(|steps| Marker::Turn { steps });
        }
        if let Some(rest) = text.strip_prefix(CONTINUOUS) {
            let (bins, turns) = rest.strip_suffix(" turns")?.split_once(" bins, ")?;
            let (bins, turns) = (count(bins)?, count(turns)?);
            return (bins >= 2 && turns >= 1).then_some(Marker::ContinuousTurn { bins, turns });
        }
        if let Some(rest) = text.strip_prefix(STEP.0).and_then(|r| r.strip_suffix(STEP.1)) {
            let (done, of) = rest.split_once('/')?;
            return Some(Marker::StepDone {
                done: count(done)?,
                of: count(of)?,
            });
        }
        // The text was trimmed, so an empty reason lost its blank.
        if let Some(reason) = text.strip_prefix(ABORTED.trim_end()) {
            return Some(Marker::Aborted {
                reason: reason.trim_start().to_string(),
            });
        }
        let rest = text.strip_prefix("WIND ")?;
        let (speed, rest) = rest.split_once(" m/s from ")?;
        let (from, rest) = rest.split_once(" deg (+-")?;
        let (sse, rest) = rest.split_once(", +-")?;
        let fse = rest.strip_suffix(')')?;
        let num = |s: &str| s.parse::<f64>().ok();
        Some(Marker::Wind {
            speed_mps: num(speed)?,
            from_deg: num(from)?,
            speed_se_mps: num(sse)?,
            from_se_deg: num(fse)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn today_s_texts() {
        assert_eq!(
            Marker::parse("windhover: turn of 16 steps"),
            Some(Marker::Turn { steps: 16 })
        );
        assert_eq!(
            Marker::parse("windhover: continuous turn of 16 bins, 2 turns\0\0"),
            Some(Marker::ContinuousTurn { bins: 16, turns: 2 })
        );
        assert_eq!(
            Marker::parse("windhover: step 4/16 done"),
            Some(Marker::StepDone { done: 4, of: 16 })
        );
        assert_eq!(
            Marker::parse("WIND 6.1 m/s from 240 deg (+-0.2, +-3)"),
            Some(Marker::Wind {
                speed_mps: 6.1,
                from_deg: 240.0,
                speed_se_mps: 0.2,
                from_se_deg: 3.0
            })
        );
        assert_eq!(
            Marker::parse("windhover: aborted: mode changed to LOITER"),
            Some(Marker::Aborted {
                reason: "mode changed to LOITER".into()
            })
        );
        for other in [
            "windhover: turn of 1 steps",
            "windhover: turn of x steps",
            "windhover: taking control (GUIDED)",
            "WIND speed unknown",
            "",
        ] {
            assert_eq!(Marker::parse(other), None, "{other:?}");
        }
    }

    #[test]
    fn every_marker_but_an_abort_fits_one_statustext() {
        let longest = [
            Marker::Turn { steps: 360 },
            Marker::ContinuousTurn { bins: 360, turns: 10 },
            Marker::StepDone { done: 359, of: 360 },
            Marker::Wind {
                speed_mps: 99.9,
                from_deg: 359.0,
                speed_se_mps: 10.0,
                from_se_deg: 180.0,
            },
        ];
        for m in longest {
            assert!(m.to_string().len() <= 50, "{m}: {} bytes", m.to_string().len());
        }
    }

    proptest! {
        /// What the daemon writes parses back to what it meant (the wind
        /// to the precision written).
        #[test]
        fn written_markers_parse_back(
            steps in 2usize..400,
            turns in 1usize..10,
            done in 0usize..400,
            speed in 0.0f64..60.0,
            from in 0.0f64..360.0,
            sse in 0.0f64..10.0,
            fse in 0.0f64..180.0,
            reason in "[ -~]{0,60}",
        ) {
            for m in [
                Marker::Turn { steps },
                Marker::ContinuousTurn { bins: steps, turns },
                Marker::StepDone { done, of: steps },
                Marker::Aborted { reason: reason.trim().to_string() },
            ] {
                prop_assert_eq!(Marker::parse(&m.to_string()), Some(m));
            }
            let w = Marker::Wind { speed_mps: speed, from_deg: from, speed_se_mps: sse, from_se_deg: fse };
            match Marker::parse(&w.to_string()) {
                Some(Marker::Wind { speed_mps, from_deg, speed_se_mps, from_se_deg }) => {
                    prop_assert!((speed_mps - speed).abs() <= 0.05 + 1e-9);
                    prop_assert!((from_deg - from).abs() <= 0.5 + 1e-9);
                    prop_assert!((speed_se_mps - sse).abs() <= 0.05 + 1e-9);
                    prop_assert!((from_se_deg - fse).abs() <= 0.5 + 1e-9);
                }
                other => prop_assert!(false, "{} read as {:?}", w, other),
            }
        }
    }
}
