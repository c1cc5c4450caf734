//! `windhover export --format uasdc`: the results as netCDF files in the
//! WMO UAS Demonstration Campaign convention, one per flight, shaped as the
//! campaign's own converter to BUFR (synoptic/wmo-uasdc,
//! `uas_utils/uas2bufr.py`) reads them, not only as its README describes:
//! - the name `UASDC_<3 digits>_<1-5 letters or digits>_<YYYYMMDDHHMMSS>Z.nc`
//!   (14 digits; the README's own 12-digit example fails the converter's
//!   check), operator and airframe ids from `[export]`;
//! - `time` in "seconds since 1970-01-01T00:00:00" (the converter parses
//!   the units by position and takes the values as whole seconds), `lat`,
//!   `lon`, `altitude` (m above sea level), `wind_speed` (m/s),
//!   `wind_direction` (deg, from), all of one length;
//! - only points with a wind: the converter hands a NaN inside an array to
//!   ecCodes, which writes the array's minimum there instead of "missing",
//!   so a point without a value must not be written at all;
//! - `air_pressure` (Pa) from the barometer, mean over the point's steps,
//!   where every point of the flight has one (a column with a hole would
//!   need a NaN or a fill value, which the converter does not honour);
//!   otherwise the variable is left out (and `export` says so) and the
//!   converter writes pressure as missing;
//! - `turbulent_kinetic_energy` (m2 s-2) and `eddy_dissipation_rate`
//!   (m2/3 s-1) from the wind's time series (`turbulence`), on the same
//!   rule as the pressure;
//! - what we do not measure (temperature, humidity) is left out. The
//!   barometer's temperature is the board's, not the air's, so it is never
//!   written as air temperature.
//!
//! The standard errors go in as extra variables (`wind_speed_standard_error`,
//! `wind_direction_standard_error`), which the converter does not read and a
//! scientist reading the netCDF can. The file is written with the `netcdf3`
//! crate: pure Rust (nothing for the Pi to link against), maintained, and
//! checked by its authors against Python's netCDF4; here CI reads our
//! files back with netCDF4 too.

use std::path::{Path, PathBuf};

use netcdf3::{DataSet, FileWriter, InvalidDataSet, Version, WriteError};

use crate::point::Record;

/// The ids in the file name (`[export]` in the daemon config).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UasdcIds {
    /// Exactly three digits, as the campaign assigned them.
    pub operator_id: String,
    /// One to five letters or digits.
    pub airframe_id: String,
    /// The campaign's processing level (ARM's data levels): "c1", a
    /// derived product, unless `[export] processing_level` says otherwise.
    pub processing_level: String,
}

/// Why an export failed.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// An id does not fit the campaign's file-name rule.
    #[error("{0}")]
    Id(String),
    /// A record's time is not RFC 3339 UTC.
    #[error("point {index}: time \"{time}\" is not YYYY-MM-DDTHH:MM:SS[.fff]Z")]
    Time {
        /// Which record (0-based, in the file).
        index: usize,
        /// What it said.
        time: String,
    },
    /// Encoding or writing the netCDF file.
    #[error("{path}: netCDF: {why}")]
    Netcdf {
        /// The file.
        path: PathBuf,
        /// What the netcdf3 crate said.
        why: String,
    },
    /// Writing.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
}

impl UasdcIds {
    /// Checked ids.
    pub fn new(operator_id: &str, airframe_id: &str) -> Result<UasdcIds, ExportError> {
        if !(operator_id.len() == 3 && operator_id.bytes().all(|b| b.is_ascii_digit())) {
            return Err(ExportError::Id(format!(
                "operator_id \"{operator_id}\": the campaign's ids are exactly 3 digits (e.g. \"007\")"
            )));
        }
        if !((1..=5).contains(&airframe_id.len()) && airframe_id.bytes().all(|b| b.is_ascii_alphanumeric())) {
            return Err(ExportError::Id(format!(
                "airframe_id \"{airframe_id}\": need 1 to 5 letters or digits"
            )));
        }
        Ok(UasdcIds {
            operator_id: operator_id.to_string(),
            airframe_id: airframe_id.to_string(),
            processing_level: "c1".to_string(),
        })
    }

    /// With another processing level: "a1", "b1" or "c1".
    pub fn with_level(mut self, level: &str) -> Result<UasdcIds, ExportError> {
        if !matches!(level, "a1" | "b1" | "c1") {
            return Err(ExportError::Id(format!(
                "processing_level \"{level}\": the campaign's levels are \"a1\", \"b1\" or \"c1\""
            )));
        }
        self.processing_level = level.to_string();
        Ok(self)
    }
}

/// Seconds since 1970 of an RFC 3339 UTC time ("2026-12-13T05:10:00.000Z").
pub fn parse_utc(s: &str) -> Option<f64> {
    let b = s.as_bytes();
    if b.len() < 20 || b[4] != b'-' || b[7] != b'-' || b[10] != b'T' || b[13] != b':' || b[16] != b':' {
        return None;
    }
    if !s.ends_with('Z') {
        return None;
    }
    // Digits only: `parse` would take a sign.
    let num = |r: std::ops::Range<usize>| {
        let f = s.get(r)?;
        f.bytes()
            .all(|c| c.is_ascii_digit())
            .then(|| f.parse::<i64>().ok())?
    };
    let (y, mo, d) = (num(0..4)?, num(5..7)?, num(8..10)?);
    let (h, mi, sec) = (num(11..13)?, num(14..16)?, num(17..19)?);
    let leap = y % 4 == 0 && (y % 100 != 0 || y % 400 == 0);
    let month_days = match mo {
        2 if leap => 29,
        2 => 28,
        4 | 6 | 9 | 11 => 30,
        _ => 31,
    };
    if !(1..=12).contains(&mo) || !(1..=month_days).contains(&d) || h > 23 || mi > 59 || sec > 60 {
        return None;
    }
    let frac = match &s[19..s.len() - 1] {
        "" => 0.0,
        f if f.starts_with('.') && f.len() > 1 && f[1..].bytes().all(|c| c.is_ascii_digit()) => {
            format!("0{f}").parse::<f64>().ok()?
        }
        _ => return None,
    };
    // Days from the civil date (H. Hinnant's algorithm).
    let y = if mo <= 2 { y - 1 } else { y };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (mo + 9) % 12;
    let doy = (153 * mp + 2) / 5 + d - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    let days = era * 146_097 + doe - 719_468;
    Some((days * 86_400 + h * 3600 + mi * 60 + sec) as f64 + frac)
}

/// A new flight starts when the vehicle's clock went back (a reboot) or
/// after this long without a point, s.
const FLIGHT_GAP_S: f64 = 1800.0;

/// The records of a results file grouped into flights, each with the UTC
/// seconds of its points; only points with a wind and a position.
pub fn flights(records: &[Record]) -> Result<Vec<Vec<(f64, &Record)>>, ExportError> {
    let mut out: Vec<Vec<(f64, &Record)>> = Vec::new();
    let mut last: Option<(f64, f64)> = None;
    for (index, r) in records.iter().enumerate() {
        let t = parse_utc(&r.time_utc).ok_or_else(|| ExportError::Time {
            index,
            time: r.time_utc.clone(),
        })?;
        let new_flight = last.is_none_or(|(lt, lv)| r.vehicle_time_s < lv || t - lt > FLIGHT_GAP_S || t < lt);
        last = Some((t, r.vehicle_time_s));
        if new_flight {
            out.push(Vec::new());
        }
        let usable = r.status.is_ok()
            && r.speed_mps.is_some_and(f64::is_finite)
            && r.from_deg.is_some_and(f64::is_finite)
            && [r.lat_deg, r.lon_deg, r.alt_m_msl].iter().all(|x| x.is_finite());
        if usable {
            if let Some(f) = out.last_mut() {
                f.push((t, r));
            }
        }
    }
    out.retain(|f| !f.is_empty());
    Ok(out)
}

/// The file name for a flight starting at `t0` (UTC seconds).
pub fn file_name(ids: &UasdcIds, t0: f64) -> String {
    let stamp = crate::results::rfc3339(t0.floor() as i64, 0);
    // "2026-12-13T05:10:00.000Z" -> "20261213051000"
    let digits: String = stamp[..19].chars().filter(char::is_ascii_digit).collect();
    format!("UASDC_{}_{}_{digits}Z.nc", ids.operator_id, ids.airframe_id)
}

/// One column of a flight: name, values, and its text attributes.
type Column = (&'static str, Vec<f64>, Vec<(&'static str, String)>);

/// A flight's columns, all of one length, and a note for each column
/// that some of its points have and others do not, left out.
fn columns(flight: &[(f64, &Record)]) -> (Vec<Column>, Vec<String>) {
    let n = flight.len();
    let col = |f: &dyn Fn(&Record) -> f64| flight.iter().map(|(_, r)| f(r)).collect::<Vec<f64>>();
    let attrs =
        |a: &[(&'static str, &str)]| a.iter().map(|(k, v)| (*k, (*v).to_string())).collect::<Vec<_>>();
    let mut out: Vec<Column> = vec![
        (
            "time",
            flight.iter().map(|(t, _)| t.floor()).collect(),
            attrs(&[
                ("units", "seconds since 1970-01-01T00:00:00"),
                ("standard_name", "time"),
                ("long_name", "end of the point's turn, UTC"),
            ]),
        ),
        (
            "lat",
            col(&|r| r.lat_deg),
            attrs(&[("units", "degrees_north"), ("standard_name", "latitude")]),
        ),
        (
            "lon",
            col(&|r| r.lon_deg),
            attrs(&[("units", "degrees_east"), ("standard_name", "longitude")]),
        ),
        (
            "altitude",
            col(&|r| r.alt_m_msl),
            attrs(&[
                ("units", "m"),
                ("standard_name", "altitude"),
                ("long_name", "altitude above mean sea level"),
            ]),
        ),
        (
            "wind_speed",
            col(&|r| r.speed_mps.unwrap_or(f64::NAN)),
            attrs(&[("units", "m s-1"), ("standard_name", "wind_speed")]),
        ),
        (
            "wind_direction",
            col(&|r| r.from_deg.unwrap_or(f64::NAN).rem_euclid(360.0)),
            attrs(&[("units", "degree"), ("standard_name", "wind_from_direction")]),
        ),
    ];
    // The uncertainties, the pressure and the turbulence, where every point
    // has one: the converter cannot carry a hole. A column some points
    // have and some do not is left out, and the note says so. TKE with
    // the vertical taken as the horizontal components' mean (a hovering
    // multicopter does not measure it).
    type Get = fn(&Record) -> Option<f64>;
    type Optional = (&'static str, Get, &'static [(&'static str, &'static str)]);
    let optional: [Optional; 5] = [
        (
            "wind_speed_standard_error",
            |r| r.speed_se_mps,
            &[
                ("units", "m s-1"),
                ("long_name", "standard error of the point's wind speed"),
            ],
        ),
        (
            "air_pressure",
            |r| r.pressure_pa,
            &[
                ("units", "Pa"),
                ("standard_name", "air_pressure"),
                (
                    "long_name",
                    "static pressure, the barometer's mean over the point's steps",
                ),
            ],
        ),
        (
            "turbulent_kinetic_energy",
            |r| r.turbulence.as_ref().map(|t| t.tke.value),
            &[
                ("units", "m2 s-2"),
                (
                    "long_name",
                    "turbulent kinetic energy over the point, the vertical variance taken as the mean \
                     of the horizontal two",
                ),
            ],
        ),
        (
            "eddy_dissipation_rate",
            |r| r.turbulence.as_ref().and_then(|t| t.edr),
            &[
                ("units", "m2/3 s-1"),
                (
                    "long_name",
                    "cube root of the dissipation rate, from the wind's structure function over the point",
                ),
            ],
        ),
        (
            "wind_direction_standard_error",
            |r| r.from_se_deg,
            &[
                ("units", "degree"),
                (
                    "long_name",
                    "standard error of the point's wind direction (includes the heading's)",
                ),
            ],
        ),
    ];
    let mut notes = Vec::new();
    for (name, get, a) in optional {
        let v: Vec<f64> = flight
            .iter()
            .filter_map(|(_, r)| get(r))
            .filter(|x| x.is_finite())
            .collect();
        if v.len() == n {
            out.push((name, v, attrs(a)));
        } else if !v.is_empty() {
            notes.push(format!(
                "{name} left out: {} of the flight's {n} points without one, and the WMO converter cannot \
                 carry a hole",
                n - v.len()
            ));
        }
    }
    (out, notes)
}

/// Write one flight as a netCDF classic file at `path`; what was left out
/// of it, in words (a column some points have and others do not).
pub fn write_flight(
    path: &Path,
    ids: &UasdcIds,
    flight: &[(f64, &Record)],
) -> Result<Vec<String>, ExportError> {
    let err = |why: String| ExportError::Netcdf {
        path: path.to_path_buf(),
        why,
    };
    let (cols, notes) = columns(flight);
    let t0 = flight.first().map_or(0.0, |(t, _)| *t);
    let ground = flight.first().map_or(0.0, |(_, r)| r.alt_m_msl - r.alt_m_rel);
    let flight_id = file_name(ids, t0).trim_end_matches(".nc").to_string();
    let mut ds = DataSet::new();
    ds.add_fixed_dim("time", flight.len())
        .map_err(|e| err(dataset_error(&e)))?;
    for (name, _, attrs) in &cols {
        ds.add_var_f64(name, &["time"])
            .map_err(|e| err(dataset_error(&e)))?;
        for (k, v) in attrs {
            ds.add_var_attr_string(name, k, v)
                .map_err(|e| err(dataset_error(&e)))?;
        }
    }
    let globals = [
        ("Conventions", "CF-1.8, WMO-CF-1.0".to_string()),
        ("wmo__cf_profile", "FM 303-2024".to_string()),
        ("featureType", "trajectory".to_string()),
        ("platform_name", ids.airframe_id.clone()),
        ("flight_id", flight_id),
        // The ground under the take-off point, as the campaign writes it ("3200m").
        ("site_terrain_elevation_height", format!("{ground:.0}m")),
        ("processing_level", ids.processing_level.clone()),
        (
            "source",
            format!(
                "windhover {}: multicopter wind from tilt and rotor power in a hover-and-turn",
                env!("CARGO_PKG_VERSION")
            ),
        ),
    ];
    for (k, v) in &globals {
        ds.add_global_attr_string(k, v)
            .map_err(|e| err(dataset_error(&e)))?;
    }
    let mut w = FileWriter::open(path).map_err(|e| err(write_error(&e)))?;
    w.set_def(&ds, Version::Classic, 0)
        .map_err(|e| err(write_error(&e)))?;
    for (name, data, _) in &cols {
        w.write_var_f64(name, data).map_err(|e| err(write_error(&e)))?;
    }
    w.close().map_err(|e| err(write_error(&e)))?;
    Ok(notes)
}

/// What the netcdf3 crate's definition error means, in words: its own
/// Display is its Debug. Only a name windhover chose could be refused, so
/// the cases named are those its calls can meet.
fn dataset_error(e: &InvalidDataSet) -> String {
    match e {
        InvalidDataSet::DimensionAlreadyExists(name) => format!("dimension {name} defined twice"),
        InvalidDataSet::DimensionNameNotValid(name) => format!("dimension name {name} is not valid"),
        InvalidDataSet::FixedDimensionWithZeroSize(name) => format!("dimension {name} has no values"),
        InvalidDataSet::MaximumFixedDimensionSizeExceeded { dim_name, get } => {
            format!("dimension {dim_name}: {get} values are more than a netCDF-3 file holds")
        }
        InvalidDataSet::DimensionsNotDefined {
            var_name,
            undef_dim_names,
        } => format!(
            "variable {var_name}: dimension {} not defined",
            undef_dim_names.join(", ")
        ),
        InvalidDataSet::VariableAlreadyExists(name) => format!("variable {name} defined twice"),
        InvalidDataSet::VariableNameNotValid(name) => format!("variable name {name} is not valid"),
        InvalidDataSet::VariableNotDefined(name) => format!("variable {name} not defined"),
        InvalidDataSet::VariableAttributeAlreadyExists { var_name, attr_name } => {
            format!("attribute {var_name}:{attr_name} defined twice")
        }
        InvalidDataSet::VariableAttributeNameNotValid { var_name, attr_name } => {
            format!("attribute name {var_name}:{attr_name} is not valid")
        }
        InvalidDataSet::GlobalAttributeAlreadyExists(name) => {
            format!("global attribute {name} defined twice")
        }
        InvalidDataSet::GlobalAttributeNameNotValid(name) => {
            format!("global attribute name {name} is not valid")
        }
        _ => "the file's definition is not valid netCDF-3".to_string(),
    }
}

/// What the netcdf3 crate's write error means, in words (it has no
/// Display): mostly what the OS said, a full disk or a folder not allowed.
fn write_error(e: &WriteError) -> String {
    match e {
        WriteError::IOErrorKind(kind) => std::io::Error::from(*kind).to_string(),
        WriteError::VariableNotDefined(name) => format!("variable {name} not defined"),
        WriteError::VariableMismatchDataType { var_name, req, get } => format!(
            "variable {var_name}: {} values given for a {} variable",
            get.c_api_name(),
            req.c_api_name()
        ),
        WriteError::VariableMismatchDataLength { var_name, req, get }
        | WriteError::RecordMismatchDataLength { var_name, req, get } => {
            format!("variable {var_name}: {get} values given where {req} belong")
        }
        WriteError::ClassicVersionNotPossible => {
            "the data are too large for a classic netCDF file".to_string()
        }
        WriteError::HeaderAlreadyDefined => "the header was written twice".to_string(),
        WriteError::HeaderNotDefined => "data written before the header".to_string(),
        WriteError::RecordIndexExceeded { index, num_records } => {
            format!("record {index} is past the {num_records} records")
        }
        WriteError::Unexpected => "the netcdf3 crate failed unexpectedly".to_string(),
    }
}

/// One flight's file and what was left out of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// Where the file is.
    pub path: PathBuf,
    /// The columns left out because some of the flight's points have them
    /// and others do not, in words.
    pub left_out: Vec<String>,
}

/// Write one file per flight into `dir`; their paths and what each left out.
pub fn export_uasdc(records: &[Record], ids: &UasdcIds, dir: &Path) -> Result<Vec<Written>, ExportError> {
    std::fs::create_dir_all(dir).map_err(|source| ExportError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut written = Vec::new();
    for f in flights(records)? {
        let path = dir.join(file_name(ids, f[0].0));
        let left_out = write_flight(&path, ids, &f)?;
        written.push(Written { path, left_out });
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_times() {
        assert_eq!(parse_utc("1970-01-01T00:00:00Z"), Some(0.0));
        assert_eq!(parse_utc("2026-12-13T05:10:00.250Z"), Some(1_797_138_600.25));
        assert_eq!(parse_utc("2000-02-29T23:59:59Z"), Some(951_868_799.0));
        for bad in [
            "2026-12-13 05:10:00Z",
            "2026-13-13T05:10:00Z",
            "2026-12-13T05:10:00",
            "x",
        ] {
            assert_eq!(parse_utc(bad), None, "{bad}");
        }
    }

    #[test]
    fn ids_and_names() {
        let ids = UasdcIds::new("007", "wh1").unwrap();
        assert_eq!(
            file_name(&ids, 1_797_138_600.9),
            "UASDC_007_wh1_20261213051000Z.nc"
        );
        assert!(UasdcIds::new("7", "wh1").is_err());
        assert!(UasdcIds::new("007", "wh-01").is_err());
        assert!(UasdcIds::new("007", "abcdef").is_err());
    }
}
