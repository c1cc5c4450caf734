//! Where a point's heading 1-sigma came from: the EKF, the configured
//! prior or the GNSS receiver, and whether the airframe's compass
//! correction and its gyro tracking entered. Written in the results as
//! "ekf", "prior+correction", "ekf+correction+gyro" or "gnss".

/// Where the autopilot's heading 1-sigma of a point came from, before
/// any correction: the EKF's own figure, the configured prior, or the GNSS
/// receiver's heading accuracy.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HeadingSd {
    /// The EKF's yaw standard deviation, mean over the turn.
    Ekf,
    /// `heading_prior_sd_deg`: the autopilot reports none.
    Prior,
    /// The GNSS receiver's heading accuracy.
    Gnss,
}

impl HeadingSd {
    /// The name in the results.
    pub fn as_str(self) -> &'static str {
        match self {
            HeadingSd::Ekf => "ekf",
            HeadingSd::Prior => "prior",
            HeadingSd::Gnss => "gnss",
        }
    }
}

impl std::fmt::Display for HeadingSd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

/// What a point's heading 1-sigma is made of: its source, and whether the
/// airframe's fitted compass correction (whose error it then carries) and
/// the gyro tracking of that correction entered. Written as the results
/// always have: "ekf", "prior+correction", "ekf+correction+gyro", "gnss".
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct HeadingSdSource {
    /// Where the 1-sigma came from.
    pub source: HeadingSd,
    /// The compass correction's error is folded in.
    pub correction: bool,
    /// The correction was carried to the point along the gyros.
    pub gyro: bool,
}

impl HeadingSdSource {
    /// `source` alone, no correction.
    pub fn plain(source: HeadingSd) -> HeadingSdSource {
        HeadingSdSource {
            source,
            correction: false,
            gyro: false,
        }
    }
}

impl std::fmt::Display for HeadingSdSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.source.as_str())?;
        if self.correction {
            f.write_str("+correction")?;
        }
        if self.gyro {
            f.write_str("+gyro")?;
        }
        Ok(())
    }
}

impl std::str::FromStr for HeadingSdSource {
    type Err = String;
    fn from_str(s: &str) -> Result<HeadingSdSource, String> {
        let mut parts = s.split('+');
        let source = match parts.next() {
            Some("ekf") => HeadingSd::Ekf,
            Some("prior") => HeadingSd::Prior,
            Some("gnss") => HeadingSd::Gnss,
            _ => return Err(format!("heading_sd_source {s:?}: not ekf, prior or gnss")),
        };
        let mut out = HeadingSdSource::plain(source);
        for p in parts {
            match p {
                "correction" => out.correction = true,
                "gyro" => out.gyro = true,
                _ => return Err(format!("heading_sd_source {s:?}: unknown part {p:?}")),
            }
        }
        Ok(out)
    }
}

crate::serde_as_text!(HeadingSdSource);
