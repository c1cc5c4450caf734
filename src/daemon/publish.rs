//! What the core sends and records: the manoeuvre's commands encoded for the
//! autopilot, its events as STATUSTEXTs, and each finished point evaluated
//! into a record with the link's figures, its WIND and its marker.

use crate::estimator::Options;
use crate::manoeuvre::{Command, Event, Severity};
use crate::outbound;
use crate::point;
use crate::results::utc_now;

use super::streams::LOSS_WARN_PCT;
use super::Core;

impl Core {
    /// Log a line and send it to the ground station as a STATUSTEXT.
    pub(super) fn status(&mut self, sev: Severity, text: &str) {
        match sev {
            Severity::Info => tracing::info!("{text}"),
            Severity::Warning => tracing::warn!("{text}"),
        }
        self.outbox.push_back(outbound::statustext(sev, text));
    }

    /// Turn the manoeuvre's outputs into messages and records.
    pub(super) fn drain(&mut self) {
        if self.point_mark.is_none() && !self.manoeuvre.is_idle() {
            // A job began: the point's link figures count from here.
            self.point_mark = Some((
                self.link_quality.mark(self.vehicle_now()),
                (self.manoeuvre.inferred_acks(), self.manoeuvre.thinned_steps()),
            ));
        }
        while let Some(cmd) = self.manoeuvre.poll_command() {
            let Some((t, flavour)) = self.target else { continue };
            tracing::debug!("sending {}", outbound::describe(&cmd, flavour));
            let time_boot_ms = (self.clock.now_ms & 0xffff_ffff) as u32;
            self.outbox
                .push_back(outbound::encode(&cmd, flavour, t, time_boot_ms));
            if let Command::SetMode(m) = cmd {
                tracing::info!("asking for mode {}", m.name(flavour));
            }
        }
        while let Some(ev) = self.manoeuvre.poll_event() {
            match ev {
                Event::Status(sev, text) => self.status(sev, &text),
                Event::Point(p) => self.publish(&p),
                // Fitted at the next tick, once the commands that end the
                // pattern (the mode restored) have gone out: the fit takes
                // seconds, and an autopilot left in OFFBOARD without
                // setpoints meanwhile would fail safe.
                Event::Pattern(p) => self.fits.push_back(*p),
                Event::Finished if !self.fits.is_empty() => self.finish_after_fits = true,
                Event::Finished => {
                    self.finished = true;
                    self.point_mark = None;
                }
            }
        }
    }

    fn publish(&mut self, p: &crate::manoeuvre::PointData) {
        let af = &self.cfg.airframe;
        let (mut record, samples) = point::evaluate(af, p, Options::from_airframe(af), utc_now());
        if let Some((mark, acks)) = &self.point_mark {
            let acks = *acks;
            let mut link = self.link_quality.since(mark, self.vehicle_now());
            link.inferred_acks = self.manoeuvre.inferred_acks().saturating_sub(acks.0);
            link.thinned_steps = self.manoeuvre.thinned_steps().saturating_sub(acks.1);
            if link.loss_pct > LOSS_WARN_PCT || link.inferred_acks > 0 {
                tracing::info!(
                    "point {}: the link lost {:.0}% of the autopilot's messages; {} commands taken as accepted from what the vehicle did",
                    record.point_index,
                    link.loss_pct,
                    link.inferred_acks
                );
            }
            record.link = Some(link);
        }
        let wants_gnss = self.cfg.airframe.heading_source != crate::airframe::HeadingSource::Autopilot;
        if wants_gnss && record.gnss_heading_offsets_deg.is_empty() && !self.told_no_gnss {
            self.told_no_gnss = true;
            tracing::info!(
                "no GNSS heading (GPS_RAW_INT and GPS2_RAW carry no yaw): the direction rests on the autopilot's heading"
            );
        }
        if record.compass_off {
            if let Some(err) = record.compass_error_deg {
                self.status(
                    Severity::Warning,
                    &format!("windhover: compass {err:+.1} deg off the GNSS heading"),
                );
            }
        }
        // The next point of a profile counts from here.
        self.point_mark = Some((
            self.link_quality.mark(self.vehicle_now()),
            (self.manoeuvre.inferred_acks(), self.manoeuvre.thinned_steps()),
        ));
        if let (Some(speed), Some(from)) = (record.speed_mps, record.from_deg) {
            if record.status.is_ok() {
                if self.cfg.output.publish_wind {
                    self.outbox.push_back(outbound::wind(from, speed));
                }
                if self.cfg.output.publish_wind_cov {
                    self.outbox.push_back(outbound::wind_cov(
                        p.ended_ms * 1000,
                        record.wind_n_mps.unwrap_or(0.0),
                        record.wind_e_mps.unwrap_or(0.0),
                        // The wind's own variability: the point's
                        // turbulence, along and across together.
                        record
                            .turbulence
                            .as_ref()
                            .map_or(f64::NAN, |t| (t.var_along.value + t.var_cross.value).sqrt()),
                        record.var_horiz.map_or(0.0, f64::sqrt),
                        record.alt_m_msl,
                    ));
                }
                let text = crate::marker::Marker::Wind {
                    speed_mps: speed,
                    from_deg: from,
                    speed_se_mps: record.speed_se_mps.unwrap_or(f64::NAN),
                    from_se_deg: record.from_se_deg.unwrap_or(f64::NAN),
                };
                self.status(Severity::Info, &text.to_string());
            }
        }
        tracing::info!(
            "point {} at {}: {}; {}; paper {}",
            record.point_index,
            crate::logging::quantity(Some(record.alt_m_rel), 1, "m"),
            record.status,
            crate::logging::wind(
                record.speed_mps,
                record.from_deg,
                record.speed_se_mps,
                record.from_se_deg
            ),
            crate::logging::quantity(record.paper.speed_mps, 2, "m/s")
        );
        self.records.push_back((record, samples));
    }
}
