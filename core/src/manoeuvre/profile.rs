//! Points and profiles: starting a point (climbing to a profile height
//! first), finishing it, and handing the finished point to the driver,
//! then the next height or the hand-back.

use super::command::ms;
use super::{AbortReason, Activity, Command, Event, Manoeuvre, Phase, PointData, Severity, Status, Trigger};
use crate::heading_sd::HeadingSd;

impl Manoeuvre {
    pub(super) fn start_point(&mut self, now: u64) {
        let Some(job) = &mut self.job else { return };
        job.point_started = now;
        job.steps.clear();
        job.rejected = 0;
        job.yaw_sd = (0.0, 0);
        job.test_ratio = None;
        if job.is_pattern() {
            self.start_pattern(now);
            return;
        }
        let target = match &job.trigger {
            Trigger::Profile(alts) => alts.get(job.point_index).copied(),
            Trigger::Measure | Trigger::SelfCalibrate => None,
        };
        match target {
            Some(alt) => {
                let cmd = Command::GoTo {
                    lat_deg: job.anchor.0,
                    lon_deg: job.anchor.1,
                    alt_rel_m: alt,
                    alt_msl_m: alt + job.home_msl_offset,
                };
                let text = format!("windhover: climbing to {alt:.0} m");
                self.status(Severity::Info, text);
                self.send(now, cmd);
                self.phase = Phase::Climbing {
                    since: now,
                    target_rel: alt,
                };
            }
            None => self.start_turn(now),
        }
    }

    pub(super) fn tick_climb(&mut self, now: u64, since: u64, target_rel: f64) {
        let Some((_, p)) = self.vehicle.position else {
            return;
        };
        let reached = (p.alt_rel_m - target_rel).abs() < 0.5 && p.vel_ned_mps[2].abs() < 0.3;
        if reached {
            self.pending = None;
            self.start_turn(now);
        } else if now.saturating_sub(since) > ms(self.cfg.climb_timeout_s) {
            self.abort(now, AbortReason::HeightNotReached(target_rel), true);
        }
    }

    pub(super) fn emit_point(&mut self, now: u64, status: Status) {
        let planned = self.cfg.steps;
        let Some(job) = &mut self.job else { return };
        let steps = std::mem::take(&mut job.steps);
        let alts: Vec<(f64, f64)> = steps
            .iter()
            .filter_map(|s| s.sample.alt_m_msl.map(|a| (a, a - job.home_msl_offset)))
            .collect();
        let (alt_msl, alt_rel) = if alts.is_empty() {
            self.vehicle
                .position
                .map_or((f64::NAN, f64::NAN), |(_, p)| (p.alt_msl_m, p.alt_rel_m))
        } else {
            let k = alts.len() as f64;
            (
                alts.iter().map(|a| a.0).sum::<f64>() / k,
                alts.iter().map(|a| a.1).sum::<f64>() / k,
            )
        };
        let point = PointData {
            status,
            steps,
            steps_planned: planned,
            started_ms: job.point_started,
            ended_ms: now,
            lat_deg: job.anchor.0,
            lon_deg: job.anchor.1,
            alt_msl_m: alt_msl,
            alt_rel_m: alt_rel,
            index: job.point_index,
            rejected_messages: job.rejected,
            heading_sd_deg: if job.yaw_sd.1 > 0 {
                job.yaw_sd.0 / f64::from(job.yaw_sd.1)
            } else {
                self.cfg.heading_prior_sd_deg
            },
            heading_sd_source: if job.yaw_sd.1 > 0 {
                HeadingSd::Ekf
            } else {
                HeadingSd::Prior
            },
            heading_test_ratio: job.test_ratio,
            continuous: matches!(job.activity, Activity::Spin),
            heading_anchor: self.heading_anchor,
            series: std::mem::take(&mut job.series),
        };
        self.events.push_back(Event::Point(Box::new(point)));
    }

    pub(super) fn finish_point(&mut self, now: u64) {
        self.emit_point(now, Status::Ok);
        let more = match &mut self.job {
            Some(job) => {
                job.point_index += 1;
                matches!(&job.trigger, Trigger::Profile(a) if job.point_index < a.len())
            }
            None => false,
        };
        if more {
            self.start_point(now);
        } else {
            self.hand_back(now);
        }
    }
}
