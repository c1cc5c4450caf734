//! The streams the daemon asks for, fitted to what the link can carry.
//!
//! A serial link has a known capacity (the baud rate; ArduPilot's default
//! SERIAL2_BAUD of 57600 carries 5760 bytes a second, 8N1) that the
//! autopilot's own streams, the ground station's traffic and a radio's
//! framing share with ours. The streams are lowered, least needed first,
//! until the estimate fits the budget; below a stream's floor nothing is
//! taken from it. Pure: the daemon gives it the streams and a budget and
//! sends what comes out.

use mavlink::dialects::ardupilotmega as apm;
use mavlink::MessageData;

/// MAVLink 2 framing: 10 header bytes and a 2-byte checksum.
const FRAME_BYTES: usize = 12;

/// A signed frame carries 13 bytes more.
const SIGNATURE_BYTES: usize = 13;

/// Bits a serial byte takes on the wire (8N1: a start and a stop bit).
const BITS_PER_BYTE: f64 = 10.0;

/// The share of a serial link our streams may take: the rest is for the
/// autopilot's default streams on that port, HEARTBEATs, parameters,
/// commands and a telemetry radio's own framing.
pub const SERIAL_SHARE: f64 = 0.5;

/// How much a stream matters to the measurement, least first: the order
/// in which streams are lowered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum Need {
    /// Context only (battery, estimator health): a point goes on without it.
    Context,
    /// Helps a point (pressure for the record, the GNSS fix, the fallback
    /// power signal, the EKF's yaw variance).
    Support,
    /// The measurement itself: attitude, position, the power signal, the
    /// RC switch that starts it.
    Measure,
}

/// One stream's place in the fitting: how much it matters, where it
/// comes in the order of lowering, and the lowest rate it is useful at.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Role {
    pub need: Need,
    /// Lower ranks are lowered first.
    pub rank: u8,
    pub floor_hz: f32,
}

/// A stream's role, by message id. Within the measurement's streams the
/// position goes first (the drift check needs a few fixes a second), then
/// the power signal, and the attitude, which every step averages, last.
pub fn role(id: u32) -> Role {
    let r = |need, rank, floor_hz| Role { need, rank, floor_hz };
    match id {
        // The turbulence's series, not the mean wind: lowered with the
        // context, and under 5 Hz the series falls back to the velocity.
        apm::SCALED_IMU_DATA::ID => r(Need::Context, 1, 0.2),
        apm::SERVO_OUTPUT_RAW_DATA::ID => r(Need::Support, 10, 2.0),
        apm::SCALED_PRESSURE_DATA::ID => r(Need::Support, 11, 1.0),
        apm::GPS_RAW_INT_DATA::ID => r(Need::Support, 12, 1.0),
        apm::GPS2_RAW_DATA::ID => r(Need::Support, 12, 1.0),
        apm::ODOMETRY_DATA::ID => r(Need::Support, 13, 0.5),
        apm::GLOBAL_POSITION_INT_DATA::ID => r(Need::Measure, 20, 5.0),
        apm::RC_CHANNELS_DATA::ID => r(Need::Measure, 21, 5.0),
        apm::ESC_TELEMETRY_1_TO_4_DATA::ID | apm::ESC_STATUS_DATA::ID => r(Need::Measure, 22, 5.0),
        apm::ESC_TELEMETRY_5_TO_8_DATA::ID => r(Need::Measure, 22, 5.0),
        apm::ATTITUDE_DATA::ID => r(Need::Measure, 23, 10.0),
        _ => r(Need::Context, 0, 0.2),
    }
}

/// The largest payload of a message, bytes (the encoder cuts trailing
/// zeros, so a frame is often shorter: this is the budget's safe side).
fn payload_bytes(id: u32) -> usize {
    match id {
        apm::ATTITUDE_DATA::ID => apm::ATTITUDE_DATA::ENCODED_LEN,
        apm::GLOBAL_POSITION_INT_DATA::ID => apm::GLOBAL_POSITION_INT_DATA::ENCODED_LEN,
        apm::ESC_TELEMETRY_1_TO_4_DATA::ID => apm::ESC_TELEMETRY_1_TO_4_DATA::ENCODED_LEN,
        apm::ESC_TELEMETRY_5_TO_8_DATA::ID => apm::ESC_TELEMETRY_5_TO_8_DATA::ENCODED_LEN,
        apm::ESC_STATUS_DATA::ID => apm::ESC_STATUS_DATA::ENCODED_LEN,
        apm::RC_CHANNELS_DATA::ID => apm::RC_CHANNELS_DATA::ENCODED_LEN,
        apm::SERVO_OUTPUT_RAW_DATA::ID => apm::SERVO_OUTPUT_RAW_DATA::ENCODED_LEN,
        apm::SCALED_PRESSURE_DATA::ID => apm::SCALED_PRESSURE_DATA::ENCODED_LEN,
        apm::SCALED_IMU_DATA::ID => apm::SCALED_IMU_DATA::ENCODED_LEN,
        apm::GPS_RAW_INT_DATA::ID => apm::GPS_RAW_INT_DATA::ENCODED_LEN,
        apm::GPS2_RAW_DATA::ID => apm::GPS2_RAW_DATA::ENCODED_LEN,
        apm::ODOMETRY_DATA::ID => apm::ODOMETRY_DATA::ENCODED_LEN,
        apm::BATTERY_STATUS_DATA::ID => apm::BATTERY_STATUS_DATA::ENCODED_LEN,
        apm::EKF_STATUS_REPORT_DATA::ID => apm::EKF_STATUS_REPORT_DATA::ENCODED_LEN,
        apm::ESTIMATOR_STATUS_DATA::ID => apm::ESTIMATOR_STATUS_DATA::ENCODED_LEN,
        // MAVLink 2's largest payload: an unknown message is not under-counted.
        _ => 255,
    }
}

/// Bytes one frame of message `id` takes on the wire.
pub fn frame_bytes(id: u32, signed: bool) -> usize {
    payload_bytes(id) + FRAME_BYTES + if signed { SIGNATURE_BYTES } else { 0 }
}

/// Bytes per second the streams take at their rates.
pub fn bytes_per_s(streams: &[(u32, f32)], signed: bool) -> f64 {
    streams
        .iter()
        .map(|&(id, hz)| f64::from(hz) * frame_bytes(id, signed) as f64)
        .sum()
}

/// What our streams may take of a serial link at `baud`, bytes per second.
pub fn serial_budget(baud: u32) -> f64 {
    f64::from(baud) / BITS_PER_BYTE * SERIAL_SHARE
}

/// The streams fitted to a budget.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Every stream with the rate to ask for, in the order given.
    pub streams: Vec<(u32, f32)>,
    /// The streams lowered: (id, rate wanted, rate asked).
    pub lowered: Vec<(u32, f32, f32)>,
    /// Bytes per second the plan takes.
    pub bytes_per_s: f64,
    /// The plan still exceeds the budget with every stream at its floor.
    pub over_budget: bool,
}

/// Fit `wanted` into `budget` bytes per second (None: no limit), and
/// with `cut_below` set, bring every stream that matters less than that
/// to its floor whatever the budget. Streams are halved in turn, in the
/// order of their [`Role::rank`] (the costliest first among equals), never
/// below their floor (nor raised above what was wanted).
pub fn fit(wanted: &[(u32, f32)], budget: Option<f64>, cut_below: Option<Need>, signed: bool) -> Plan {
    let mut rates: Vec<f32> = wanted
        .iter()
        .map(|&(id, hz)| {
            let r = role(id);
            if cut_below.is_some_and(|n| r.need < n) {
                hz.min(r.floor_hz)
            } else {
                hz
            }
        })
        .collect();
    let total = |rates: &[f32]| {
        wanted
            .iter()
            .zip(rates)
            .map(|(&(id, _), &hz)| f64::from(hz) * frame_bytes(id, signed) as f64)
            .sum::<f64>()
    };
    if let Some(budget) = budget {
        // The order of lowering: by rank, then the most bytes first.
        let mut order: Vec<usize> = (0..wanted.len()).collect();
        order.sort_by(|&a, &b| {
            let (ia, ib) = (wanted[a].0, wanted[b].0);
            role(ia).rank.cmp(&role(ib).rank).then_with(|| {
                let ba = f64::from(wanted[a].1) * frame_bytes(ia, signed) as f64;
                let bb = f64::from(wanted[b].1) * frame_bytes(ib, signed) as f64;
                bb.total_cmp(&ba)
            })
        });
        'fit: while total(&rates) > budget {
            for &i in &order {
                let floor = role(wanted[i].0).floor_hz.min(wanted[i].1);
                if rates[i] > floor {
                    rates[i] = (rates[i] / 2.0).max(floor);
                    continue 'fit;
                }
            }
            break;
        }
    }
    let bytes = total(&rates);
    Plan {
        streams: wanted
            .iter()
            .zip(&rates)
            .map(|(&(id, _), &hz)| (id, hz))
            .collect(),
        lowered: wanted
            .iter()
            .zip(&rates)
            .filter(|((_, want), got)| *got < want)
            .map(|(&(id, want), &got)| (id, want, got))
            .collect(),
        bytes_per_s: bytes,
        over_budget: budget.is_some_and(|b| bytes > b),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ardupilot() -> Vec<(u32, f32)> {
        crate::outbound::stream_requests(crate::telemetry::Flavour::ArduPilot)
    }

    #[test]
    fn without_a_budget_nothing_is_lowered() {
        let p = fit(&ardupilot(), None, None, false);
        assert_eq!(p.streams, ardupilot());
        assert!(p.lowered.is_empty());
        assert!(!p.over_budget);
    }

    #[test]
    fn at_57600_baud_the_context_goes_first_and_attitude_keeps_its_rate() {
        let wanted = ardupilot();
        let full = bytes_per_s(&wanted, false);
        let budget = serial_budget(57_600);
        assert!(
            full > budget,
            "the full request ({full} B/s) must exceed the budget ({budget})"
        );
        let p = fit(&wanted, Some(budget), None, false);
        assert!(p.bytes_per_s <= budget, "{} > {budget}", p.bytes_per_s);
        assert!(!p.over_budget);
        let rate = |id: u32| p.streams.iter().find(|s| s.0 == id).unwrap().1;
        // The context at its floor, then the costliest support stream
        // lowered; the measurement's streams keep their rates.
        assert_eq!(rate(apm::BATTERY_STATUS_DATA::ID), 0.2);
        assert_eq!(rate(apm::EKF_STATUS_REPORT_DATA::ID), 0.2);
        assert!(rate(apm::SERVO_OUTPUT_RAW_DATA::ID) < 10.0);
        for (&(id, want), &(_, got)) in wanted.iter().zip(&p.streams) {
            if role(id).need == Need::Measure {
                assert_eq!(got, want, "message {id}");
            }
        }
        assert!(p
            .lowered
            .iter()
            .all(|&(id, want, got)| got < want && got >= role(id).floor_hz));
    }

    #[test]
    fn at_57600_baud_a_quad_s_measurement_streams_keep_their_rates() {
        let quad: Vec<(u32, f32)> = ardupilot()
            .into_iter()
            .filter(|&(id, _)| id != apm::ESC_TELEMETRY_5_TO_8_DATA::ID)
            .collect();
        let p = fit(&quad, Some(serial_budget(57_600)), None, false);
        assert!(!p.over_budget);
        for &(id, want, got) in &p.lowered {
            assert!(role(id).need < Need::Measure, "message {id}: {want} -> {got} Hz");
        }
    }

    #[test]
    fn a_budget_below_every_floor_is_said_and_the_floors_hold() {
        let p = fit(&ardupilot(), Some(100.0), None, false);
        assert!(p.over_budget);
        for &(id, hz) in &p.streams {
            assert_eq!(hz, role(id).floor_hz.min(25.0), "message {id}");
        }
    }

    #[test]
    fn cutting_below_a_need_floors_those_streams_only() {
        let p = fit(&ardupilot(), None, Some(Need::Measure), false);
        for (&(id, want), &(_, got)) in ardupilot().iter().zip(&p.streams) {
            if role(id).need < Need::Measure {
                assert_eq!(got, role(id).floor_hz.min(want), "message {id}");
            } else {
                assert_eq!(got, want, "message {id}");
            }
        }
    }

    #[test]
    fn a_signed_frame_costs_its_signature() {
        assert_eq!(
            frame_bytes(apm::ATTITUDE_DATA::ID, true),
            frame_bytes(apm::ATTITUDE_DATA::ID, false) + 13
        );
        assert_eq!(frame_bytes(apm::ATTITUDE_DATA::ID, false), 28 + 12);
    }
}
