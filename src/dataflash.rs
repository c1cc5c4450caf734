//! ArduPilot DataFlash logs (`.bin` on the SD card, `.BIN` from SITL): a
//! small reader for the self-describing format, as ArduPilot's
//! `AP_Logger` writes it and pymavlink's `DFReader` reads it.
//!
//! Every message is `0xA3 0x95 <type> <payload>`. Type 128 (`FMT`) defines
//! a type: its total length (header included), a four-letter name, one
//! character per field giving its binary type, and the comma-separated
//! field names. Everything is little-endian. No maintained Rust crate reads
//! this format, so this one is kept small, allocation-free per message,
//! and fuzzed (`fuzz/fuzz_targets/dataflash.rs`).
//!
//! Damage is skipped, never fatal: bytes that do not start a message, a
//! message of a type with no `FMT` yet, or a truncated last message end a
//! stretch that is counted once ([`Reader::bad_stretches`]); reading goes on
//! at the next header.
//!
//! The firmware's clock, as the replay reads it: since ArduCopter 3.3 a
//! message's time is `TimeUS`, microseconds since boot; before (3.2 and the
//! 3.3-dev of 2014-15) it was `TimeMS`, the same clock in milliseconds,
//! except in GPS, whose `TimeMS` is its GPS time of week and whose boot time
//! is `T`. Both are read onto the one microsecond clock. ArduCopter 3.1 and
//! older logged ATT with no time at all ([`untimed_columns`]).

/// The two bytes that start every message.
const HEAD: [u8; 2] = [0xA3, 0x95];
/// The type of FMT messages.
const FMT_TYPE: u8 = 128;
/// FMT's own length: header, type, length, name[4], format[16], labels[64].
const FMT_LEN: usize = 3 + 2 + 4 + 16 + 64;

/// One message type, as its FMT message defines it.
#[derive(Debug, Clone, PartialEq)]
pub struct Format {
    /// The type id.
    pub type_id: u8,
    /// Total length of its messages, header included.
    pub length: usize,
    /// Its name ("ATT", "XKF2", ...).
    pub name: String,
    /// Field names, in order.
    pub labels: Vec<String>,
    /// Per field: its format character and byte offset in the payload.
    fields: Vec<(u8, usize)>,
}

/// A field's value.
#[derive(Debug, Clone, PartialEq)]
pub enum Value<'a> {
    /// Any number (integers exactly up to 2^53), scaled as its format says
    /// (`c`, `C`, `e`, `E` by 1/100; `L` as degrees, by 1e-7).
    Num(f64),
    /// A text field, up to its first NUL.
    Text(&'a [u8]),
}

/// Size in bytes of a field of format character `c`, None if unknown.
fn size_of(c: u8) -> Option<usize> {
    Some(match c {
        b'b' | b'B' | b'M' => 1,
        b'h' | b'H' | b'c' | b'C' => 2,
        b'i' | b'I' | b'f' | b'e' | b'E' | b'L' | b'n' => 4,
        b'd' | b'q' | b'Q' => 8,
        b'N' => 16,
        b'Z' | b'a' => 64,
        _ => return None,
    })
}

fn text(b: &[u8]) -> &[u8] {
    let end = b.iter().position(|&c| c == 0).unwrap_or(b.len());
    &b[..end]
}

impl Format {
    /// From an FMT payload (after the 3-byte header); None when it cannot
    /// describe anything readable.
    fn parse(p: &[u8]) -> Option<Format> {
        if p.len() < FMT_LEN - 3 {
            return None;
        }
        let type_id = p[0];
        let length = usize::from(p[1]);
        let name = String::from_utf8_lossy(text(&p[2..6])).into_owned();
        let chars = text(&p[6..22]);
        let labels: Vec<String> = String::from_utf8_lossy(text(&p[22..86]))
            .split(',')
            .map(str::to_string)
            .collect();
        let mut fields = Vec::with_capacity(chars.len());
        let mut off = 0;
        for &c in chars {
            let Some(n) = size_of(c) else {
                // An unknown type: fields from here on cannot be placed.
                break;
            };
            fields.push((c, off));
            off += n;
        }
        // The declared length rules (it is what the writer used); fields
        // past it are not readable.
        fields.retain(|&(c, o)| o + size_of(c).unwrap_or(0) + 3 <= length);
        (length >= 3).then_some(Format {
            type_id,
            length,
            name,
            labels,
            fields,
        })
    }

    /// The index of the field named `label`.
    pub fn field(&self, label: &str) -> Option<usize> {
        self.labels
            .iter()
            .position(|l| l == label)
            .filter(|&i| i < self.fields.len())
    }

    /// Field `i` of `payload` (a message of this type, header excluded).
    pub fn value<'a>(&self, payload: &'a [u8], i: usize) -> Option<Value<'a>> {
        let &(c, o) = self.fields.get(i)?;
        let b = payload.get(o..o + size_of(c)?)?;
        let le2 = || [b[0], b[1]];
        let le4 = || [b[0], b[1], b[2], b[3]];
        let le8 = || [b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]];
        Some(Value::Num(match c {
            b'b' => f64::from(b[0] as i8),
            b'B' | b'M' => f64::from(b[0]),
            b'h' => f64::from(i16::from_le_bytes(le2())),
            b'H' => f64::from(u16::from_le_bytes(le2())),
            b'c' => f64::from(i16::from_le_bytes(le2())) / 100.0,
            b'C' => f64::from(u16::from_le_bytes(le2())) / 100.0,
            b'i' => f64::from(i32::from_le_bytes(le4())),
            b'I' => f64::from(u32::from_le_bytes(le4())),
            b'e' => f64::from(i32::from_le_bytes(le4())) / 100.0,
            b'E' => f64::from(u32::from_le_bytes(le4())) / 100.0,
            b'L' => f64::from(i32::from_le_bytes(le4())) * 1e-7,
            b'f' => f64::from(f32::from_le_bytes(le4())),
            b'd' => f64::from_le_bytes(le8()),
            b'q' => i64::from_le_bytes(le8()) as f64,
            b'Q' => u64::from_le_bytes(le8()) as f64,
            b'n' | b'N' | b'Z' => return Some(Value::Text(text(b))),
            // int16[32]: not a number.
            _ => return None,
        }))
    }

    /// Field `i` as a number.
    pub fn num(&self, payload: &[u8], i: usize) -> Option<f64> {
        match self.value(payload, i)? {
            Value::Num(x) => Some(x),
            Value::Text(_) => None,
        }
    }
}

/// One message: its type and payload (header excluded).
#[derive(Debug, Clone, Copy)]
pub struct Message<'a> {
    /// The type id (look it up with [`Reader::format`]).
    pub type_id: u8,
    /// The payload.
    pub payload: &'a [u8],
}

/// Reads the messages of a DataFlash log.
pub struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    formats: Vec<Option<Format>>,
    bad: usize,
    in_bad: bool,
    messages: usize,
}

impl<'a> Reader<'a> {
    /// A reader over a whole log.
    pub fn new(bytes: &'a [u8]) -> Reader<'a> {
        let mut formats = vec![None; 256];
        // FMT describes itself, but a log may start mid-way: know it anyway.
        formats[usize::from(FMT_TYPE)] = Some(Format {
            type_id: FMT_TYPE,
            length: FMT_LEN,
            name: "FMT".into(),
            labels: ["Type", "Length", "Name", "Format", "Columns"]
                .map(String::from)
                .to_vec(),
            fields: vec![(b'B', 0), (b'B', 1), (b'n', 2), (b'N', 6), (b'Z', 22)],
        });
        Reader {
            bytes,
            pos: 0,
            formats,
            bad: 0,
            in_bad: false,
            messages: 0,
        }
    }

    /// The format of type `id`, once its FMT has been read.
    pub fn format(&self, id: u8) -> Option<&Format> {
        self.formats[usize::from(id)].as_ref()
    }

    /// The type id of the format named `name`, once its FMT has been read.
    pub fn type_named(&self, name: &str) -> Option<u8> {
        self.formats
            .iter()
            .flatten()
            .find(|f| f.name == name)
            .map(|f| f.type_id)
    }

    /// Damaged stretches skipped so far.
    pub fn bad_stretches(&self) -> usize {
        self.bad
    }

    /// Intact messages read so far (FMT included).
    pub fn messages(&self) -> usize {
        self.messages
    }

    fn damaged(&mut self) {
        if !self.in_bad {
            self.in_bad = true;
            self.bad += 1;
        }
    }

    /// The next intact message (FMT messages are read and returned too).
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Option<Message<'a>> {
        let bytes = self.bytes;
        loop {
            let rest = bytes.get(self.pos..)?;
            if rest.len() < 3 {
                if !rest.is_empty() {
                    self.damaged();
                    self.pos = bytes.len();
                }
                return None;
            }
            if rest[..2] != HEAD {
                self.damaged();
                // On to the next possible header.
                self.pos += 1 + rest[1..]
                    .windows(2)
                    .position(|w| w == HEAD)
                    .unwrap_or(rest.len() - 1);
                continue;
            }
            let id = rest[2];
            let Some(len) = self.format(id).map(|f| f.length) else {
                self.damaged();
                self.pos += 2;
                continue;
            };
            let Some(msg) = rest.get(..len) else {
                // Truncated: the log ends inside this message.
                self.damaged();
                self.pos = bytes.len();
                return None;
            };
            // A message must be followed by the next header (or the end);
            // otherwise its length is wrong or its bytes are not a message.
            if let Some(after) = rest.get(len..len + 2) {
                if after != HEAD && rest.len() > len + 2 {
                    self.damaged();
                    self.pos += 2;
                    continue;
                }
            }
            self.pos += len;
            self.in_bad = false;
            self.messages += 1;
            let payload = &msg[3..];
            if id == FMT_TYPE {
                if let Some(f) = Format::parse(payload) {
                    // FMT cannot be redefined.
                    if f.type_id != FMT_TYPE {
                        let slot = usize::from(f.type_id);
                        self.formats[slot] = Some(f);
                    }
                }
            }
            return Some(Message { type_id: id, payload });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn fmt(id: u8, name: &str, format: &str, labels: &str) -> Vec<u8> {
        let len: usize = 3 + format.bytes().map(|c| size_of(c).unwrap()).sum::<usize>();
        let mut m = vec![0xA3, 0x95, FMT_TYPE, id, len as u8];
        let mut put = |s: &str, n: usize| {
            let mut b = s.as_bytes().to_vec();
            b.resize(n, 0);
            m.extend(b);
        };
        put(name, 4);
        put(format, 16);
        put(labels, 64);
        m
    }

    fn att(t_us: u64, roll: f32) -> Vec<u8> {
        let mut m = vec![0xA3, 0x95, 200];
        m.extend(t_us.to_le_bytes());
        m.extend(roll.to_le_bytes());
        m.extend((-1234i16).to_le_bytes());
        m
    }

    fn log() -> Vec<u8> {
        let mut b = fmt(200, "ATT", "Qfc", "TimeUS,Roll,Yaw");
        b.extend(att(1_000, 1.5));
        b.extend(att(2_000, -2.5));
        b
    }

    #[test]
    fn reads_what_it_is_told() {
        let bytes = log();
        let mut r = Reader::new(&bytes);
        let m = r.next().unwrap();
        assert_eq!(m.type_id, FMT_TYPE);
        let f = r.format(200).unwrap().clone();
        assert_eq!((f.name.as_str(), f.length), ("ATT", 17));
        let m = r.next().unwrap();
        assert_eq!(f.num(m.payload, f.field("TimeUS").unwrap()), Some(1000.0));
        assert_eq!(f.num(m.payload, f.field("Roll").unwrap()), Some(1.5));
        assert_eq!(f.num(m.payload, f.field("Yaw").unwrap()), Some(-12.34));
        let m = r.next().unwrap();
        assert_eq!(f.num(m.payload, 1), Some(-2.5));
        assert!(r.next().is_none());
        assert_eq!((r.messages(), r.bad_stretches()), (3, 0));
        assert_eq!(r.type_named("ATT"), Some(200));
    }

    #[test]
    fn damage_is_skipped_and_counted() {
        let good = log();
        let mut bytes = good[..good.len() - 17].to_vec();
        bytes.extend([1, 2, 3, 0xA3, 7]);
        bytes.extend(&good[good.len() - 17..]);
        bytes.extend(&good[good.len() - 17..good.len() - 4]);
        let mut r = Reader::new(&bytes);
        let mut n = 0;
        while r.next().is_some() {
            n += 1;
        }
        // FMT and the second ATT. The first ATT is followed by garbage, so
        // its length cannot be trusted and it goes with the garbage; that
        // and the truncated copy are two stretches.
        assert_eq!((n, r.bad_stretches()), (2, 2));
    }

    #[test]
    fn a_type_without_fmt_is_skipped() {
        let mut bytes = att(5, 1.0);
        bytes.extend(log());
        let mut r = Reader::new(&bytes);
        let mut names = Vec::new();
        while let Some(m) = r.next() {
            names.push(m.type_id);
        }
        assert_eq!(names, vec![FMT_TYPE, 200, 200]);
        assert_eq!(r.bad_stretches(), 1);
    }

    /// GPS as ArduPilot 4.1 and later define it, with Yaw; GPA as the
    /// ArduCopter SITL of `tests/data` defines it; GPS as before Yaw.
    const GPS_FMT: &str = "FMT, 130, 51, GPS, QBBIHBcLLeffffB, \
        TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U";
    const GPA_FMT: &str = "FMT, 131, 39, GPA, QBCCCCfBIHeHH, \
        TimeUS,I,VDop,HAcc,VAcc,SAcc,YAcc,VV,SMS,Delta,AEl,RTCMFU,RTCMFD";
    const GPS_FMT_WITHOUT_YAW: &str = "FMT, 130, 47, GPS, QBBIHBcLLefffB, \
        TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,U";
    const ATT_FMT: &str = "FMT, 140, 17, ATT, QccC, TimeUS,Roll,Pitch,Yaw";
    /// UTC of the ATT below, from the first receiver's fix at 1 s (week
    /// 2300, 345600 s into it): 1707350382 s, 1.5 s after that fix.
    const ATT_UTC_US: u64 = 1_707_350_383_500_000;

    /// A GPS row of receiver `i`; `yaw` None for the format without Yaw.
    fn gps_row(t_us: u64, i: u8, status: u8, yaw: Option<&str>) -> String {
        let yaw = yaw.map(|y| format!("{y}, ")).unwrap_or_default();
        format!("GPS, {t_us}, {i}, {status}, 345600000, 2300, 14, 0.9, 47.1, 8.5, 430.5, 1.5, 90, 0, {yaw}1")
    }

    fn gpa_row(t_us: u64, i: u8, yaw_acc: &str) -> String {
        format!("GPA, {t_us}, {i}, 1.2, 0.5, 0.8, 0.2, {yaw_acc}, 1, 1000, 200, 0, 0, 0")
    }

    fn text_log(rows: &[String]) -> crate::timeline::Log {
        let (bytes, bad) = from_text(&rows.join("\n"));
        assert_eq!(bad, 0);
        let log = to_log(&bytes);
        assert_eq!(log.bad_frames, 0);
        log
    }

    #[test]
    fn gnss_headings_from_every_receiver_with_a_fix_and_its_gpa_accuracy() {
        let log = text_log(&[
            GPS_FMT.into(),
            GPA_FMT.into(),
            ATT_FMT.into(),
            // Before any GPA of its receiver: no accuracy.
            gps_row(300_000, 1, 6, Some("10.25")),
            gpa_row(500_000, 1, "5"),
            // The first receiver (a moving-baseline base) logs no heading
            // as 0.
            gps_row(1_000_000, 0, 3, Some("0")),
            gpa_row(1_000_000, 0, "0"),
            // The GPA that follows, at the same TimeUS, is this heading's.
            gps_row(1_000_050, 1, 6, Some("271.5")),
            gpa_row(1_000_050, 1, "0.25"),
            // The first receiver's GPA is not the second's.
            gpa_row(1_200_000, 0, "9"),
            gps_row(1_200_000, 1, 6, Some("359.75")),
            // No 3D fix; no heading.
            gps_row(1_400_000, 1, 2, Some("100")),
            gps_row(1_600_000, 1, 6, Some("NaN")),
            gps_row(1_800_000, 0, 4, Some("45.5")),
            // YAcc 0: no accuracy.
            gps_row(2_000_000, 1, 6, Some("90")),
            gpa_row(2_000_000, 1, "0"),
            "ATT, 2500000, 1.5, -2, 123.45".into(),
        ]);
        let got: Vec<(f64, f64, Option<f64>)> = log.gnss.iter().map(|g| (g.t, g.heading, g.acc)).collect();
        let want = [
            (300.0, 10.25, None),
            (1000.05, 271.5, Some(0.25)),
            (1200.0, 359.75, Some(0.25)),
            (1800.0, 45.5, Some(9.0)),
            (2000.0, 90.0, None),
        ];
        assert_eq!(got.len(), want.len(), "{got:?}");
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (g.0 - w.0).abs() < 1e-9 && (g.1 - w.1).abs() < 1e-9 && g.2 == w.2,
                "{g:?} against {w:?}"
            );
        }
        // UTC still from the first receiver's first fix alone.
        assert_eq!(log.att.len(), 1);
        assert_eq!(log.att[0].us, ATT_UTC_US);
    }

    #[test]
    fn a_gps_without_yaw_gives_no_gnss_headings_and_the_rest_as_before() {
        let log = text_log(&[
            GPS_FMT_WITHOUT_YAW.into(),
            ATT_FMT.into(),
            gps_row(300_000, 1, 6, None),
            gps_row(1_000_000, 0, 3, None),
            gps_row(1_000_050, 1, 6, None),
            "ATT, 2500000, 1.5, -2, 123.45".into(),
        ]);
        assert!(log.gnss.is_empty(), "{:?}", log.gnss);
        assert_eq!(log.att.len(), 1);
        let a = log.att[0];
        assert_eq!(a.us, ATT_UTC_US);
        assert!((a.roll - 1.5).abs() < 1e-9 && (a.pitch + 2.0).abs() < 1e-9 && (a.yaw - 123.45).abs() < 1e-9);
    }

    #[test]
    fn the_sitl_log_s_gps_without_a_heading_gives_none() {
        // ArduCopter SITL's single GPS: Status 6 and Yaw 0 in all its 272
        // GPS messages (pymavlink reads them so).
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/ardupilot-sitl-16step.bin"
        );
        let bytes = std::fs::read(path).unwrap();
        let log = to_log(&bytes);
        assert!(!log.att.is_empty());
        assert!(log.gnss.is_empty(), "{} headings", log.gnss.len());
    }
}

/// What the replay reads from a DataFlash log.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Att,
    Rate,
    Pos,
    Xkf1,
    Xkf2,
    Baro,
    Esc,
    Rcou,
    Gps,
    Gpa,
    Msg,
    Other,
}

/// Fields a role reads: the time, then up to eleven more.
const ROLE_FIELDS: usize = 12;

/// A type's role, the indices of the fields it is read by (`f[0]` its
/// time), and the unit of that time.
#[derive(Debug, Clone, Copy)]
struct Role {
    kind: Kind,
    f: [Option<usize>; ROLE_FIELDS],
    /// Microseconds per unit of `f[0]`: 1 for `TimeUS`, 1000 for the
    /// milliseconds ArduCopter logged before 3.3.
    us_per_tick: f64,
}

impl Role {
    fn of(fmt: &Format) -> Role {
        // The fields after the time; "A|B": named A, or B in older firmware.
        let (kind, names): (Kind, &[&str]) = match fmt.name.as_str() {
            "ATT" => (Kind::Att, &["Roll", "Pitch", "Yaw"]),
            "RATE" => (Kind::Rate, &["Y"]),
            // RelAlt in ArduCopter 3.4, RelHomeAlt since.
            "POS" => (Kind::Pos, &["Lat", "Lng", "Alt", "RelHomeAlt|RelAlt"]),
            "XKF1" => (Kind::Xkf1, &["C", "VN", "VE"]),
            "XKF2" => (Kind::Xkf2, &["C", "VWN", "VWE"]),
            "BARO" => (Kind::Baro, &["I", "Press", "Temp"]),
            "ESC" => (Kind::Esc, &["Instance", "RPM", "Volt", "Curr"]),
            "RCOU" => (Kind::Rcou, &[]),
            // Before 3.3, GPS's time of week was TimeMS and its week Week.
            "GPS" => (
                Kind::Gps,
                &[
                    "I",
                    "GMS|TimeMS",
                    "GWk|Week",
                    "Status",
                    "Lat",
                    "Lng",
                    "Alt",
                    "RelAlt|RAlt",
                    "Spd",
                    "GCrs",
                    // The receiver's heading, as ArduPilot 4.1 and later log it.
                    "Yaw",
                ],
            ),
            // The GPS's accuracies, the heading's (YAcc, deg) among them.
            "GPA" => (Kind::Gpa, &["I", "YAcc"]),
            "MSG" => (Kind::Msg, &["Message"]),
            _ => (Kind::Other, &[]),
        };
        // The boot clock: TimeUS since ArduCopter 3.3, TimeMS before; but
        // the old GPS's TimeMS is its time of week, its boot time T.
        let clocks: [(&str, f64); 2] = if kind == Kind::Gps && fmt.field("GMS").is_none() {
            [("TimeUS", 1.0), ("T", 1000.0)]
        } else {
            [("TimeUS", 1.0), ("TimeMS", 1000.0)]
        };
        let clock = clocks.iter().find_map(|&(n, us)| fmt.field(n).map(|i| (i, us)));
        let mut f = [None; ROLE_FIELDS];
        f[0] = clock.map(|(i, _)| i);
        for (slot, n) in f[1..].iter_mut().zip(names) {
            *slot = n.split('|').find_map(|n| fmt.field(n));
        }
        // A type without its time cannot be placed on the time line; only
        // texts (MSG has no time before 3.3) are placed where the log is.
        let kind = if kind != Kind::Other && kind != Kind::Msg && f[0].is_none() {
            Kind::Other
        } else {
            kind
        };
        Role {
            kind,
            f,
            us_per_tick: clock.map_or(1.0, |(_, us)| us),
        }
    }
}

/// Seconds between the Unix and GPS epochs, and GPS minus UTC (leap
/// seconds since 1980; 18 since 2017).
const GPS_EPOCH_UNIX_S: f64 = 315_964_800.0;
const GPS_LEAP_S: f64 = 18.0;

/// A DataFlash log as the replay's time line (ms): the vehicle's boot
/// clock, `TimeUS` since ArduCopter 3.3 and `TimeMS` before (see the
/// module docs); UTC from the first GPS fix's week and time of week.
/// Positions come from POS, or where the log has none (ArduCopter before
/// 3.3) from GPS, with the GPS's ground velocity. GNSS headings come from
/// every receiver's GPS (its `Yaw`), with the accuracy of its GPA.
pub fn to_log(bytes: &[u8]) -> crate::timeline::Log {
    use crate::timeline::{Att, Esc, GnssHdg, Log, Mark, Pos, Press, Servo, Wind};
    let mut log = Log::default();
    let mut r = Reader::new(bytes);
    let mut roles: Vec<Option<Role>> = vec![None; 256];
    let mut vel: Option<(f64, f64)> = None;
    let mut last_yaw: Option<(f64, f64)> = None;
    let mut utc_offset_us: Option<f64> = None;
    let mut last_us: Option<f64> = None;
    let mut gps_pos: Vec<Pos> = Vec::new();
    // (t, receiver, heading deg) of every GPS with a heading, and (t,
    // receiver, YAcc) of every GPA: paired once the whole log is read.
    let mut headings: Vec<(f64, u8, f64)> = Vec::new();
    let mut yaw_acc: Vec<(f64, u8, Option<f64>)> = Vec::new();
    while let Some(m) = r.next() {
        if m.type_id == FMT_TYPE {
            // A type (re)defined: read its role afresh.
            if let Some(&t) = m.payload.first() {
                roles[usize::from(t)] = None;
            }
            continue;
        }
        let id = usize::from(m.type_id);
        if roles[id].is_none() {
            roles[id] = r.format(m.type_id).map(Role::of);
        }
        let (Some(role), Some(fmt)) = (roles[id], r.format(m.type_id)) else {
            continue;
        };
        if role.kind == Kind::Other {
            continue;
        }
        let num = |k: usize| role.f[k].and_then(|i| fmt.num(m.payload, i));
        let time_us = match num(0).filter(|t| t.is_finite()) {
            Some(x) => x * role.us_per_tick,
            // An untimed text: when the last timed message was.
            None if role.f[0].is_none() => match last_us {
                Some(t) => t,
                None => continue,
            },
            None => continue,
        };
        last_us = Some(time_us);
        let t = time_us / 1000.0;
        let ok = |v: &[Option<f64>]| v.iter().all(|x| x.is_some_and(f64::is_finite));
        match role.kind {
            Kind::Att => {
                let (roll, pitch, yaw) = (num(1), num(2), num(3));
                if !ok(&[roll, pitch, yaw]) {
                    log.rejected.push(t);
                    continue;
                }
                let yaw = yaw.unwrap_or(0.0).rem_euclid(360.0);
                // ATT has no rates: the yaw rate from successive samples.
                let yaw_rate = Att::yaw_rate_since(last_yaw, t, yaw);
                last_yaw = Some((t, yaw));
                log.att.push(Att {
                    t,
                    us: time_us as u64,
                    roll: roll.unwrap_or(0.0),
                    pitch: pitch.unwrap_or(0.0),
                    yaw,
                    yaw_rate,
                });
            }
            // The gyro's yaw rate, logged beside each ATT: better than
            // the difference of two headings 0.1 s apart.
            Kind::Rate => {
                if let (Some(a), Some(y)) = (log.att.last_mut(), num(1)) {
                    if (a.t - t).abs() < 5.0 && y.is_finite() {
                        a.yaw_rate = y;
                    }
                }
            }
            Kind::Xkf1 if num(1) == Some(0.0) => {
                if let (Some(n), Some(e)) = (num(2), num(3)) {
                    vel = Some((n, e)).filter(|(n, e)| n.is_finite() && e.is_finite());
                }
            }
            Kind::Xkf2 if num(1) == Some(0.0) => {
                if let (Some(n), Some(e)) = (num(2), num(3)) {
                    if n.is_finite() && e.is_finite() {
                        log.wind.push(Wind { t, n, e });
                    }
                }
            }
            Kind::Pos => {
                let (lat, lon, alt, rel) = (num(1), num(2), num(3), num(4));
                if !ok(&[lat, lon, alt, rel]) {
                    log.rejected.push(t);
                    continue;
                }
                let (vn, ve) = vel.unwrap_or((f64::NAN, f64::NAN));
                log.pos.push(Pos {
                    t,
                    lat: lat.unwrap_or(0.0),
                    lon: lon.unwrap_or(0.0),
                    alt_msl: alt.unwrap_or(0.0),
                    alt_rel: rel.unwrap_or(0.0),
                    vn,
                    ve,
                });
            }
            Kind::Baro if num(1).unwrap_or(0.0) == 0.0 => {
                if let (Some(p), Some(temp)) = (num(2), num(3)) {
                    log.press.push(Press { t, p, temp });
                }
            }
            Kind::Esc => {
                if let (Some(i), Some(rpm), Some(v), Some(c)) = (num(1), num(2), num(3), num(4)) {
                    log.esc.push(Esc {
                        t,
                        index: i as usize,
                        volt: v,
                        curr: c,
                        rpm,
                    });
                }
            }
            Kind::Rcou => {
                // C1.. since ArduCopter 3.4; Ch1.. and Chan1.. before.
                let channel = |k: usize| {
                    ["C", "Ch", "Chan"]
                        .iter()
                        .find_map(|p| fmt.field(&format!("{p}{k}")))
                        .and_then(|i| fmt.num(m.payload, i))
                };
                let pwm: Vec<f64> = (1..=14).map_while(channel).collect();
                log.servo.push(Servo { t, pwm });
            }
            // Status 3 and up: a 3D fix, whose time is GPS time.
            Kind::Gps if num(4).is_some_and(|st| st >= 3.0) => {
                let receiver = num(1).unwrap_or(0.0);
                // Any receiver's heading (a moving-baseline rover is often
                // the second). AP_GPS::Write_GPS logs Yaw as 0 when the
                // receiver has no heading (gps_yaw_deg() leaves it so), so 0
                // is none: a heading of exactly north is lost with it.
                if let Some(yaw) = num(11).filter(|y| y.is_finite() && *y != 0.0) {
                    headings.push((t, receiver as u8, yaw.rem_euclid(360.0)));
                }
                // Time and position from the first receiver (I) only.
                if receiver == 0.0 {
                    if let (None, Some(ms), Some(wk)) = (utc_offset_us, num(2), num(3)) {
                        if wk > 0.0 {
                            let utc_s = GPS_EPOCH_UNIX_S + wk * 604_800.0 + ms / 1000.0 - GPS_LEAP_S;
                            utc_offset_us = Some(utc_s * 1e6 - time_us);
                        }
                    }
                    let (lat, lon, alt, rel, spd, crs) = (num(5), num(6), num(7), num(8), num(9), num(10));
                    if ok(&[lat, lon, alt, rel, spd, crs]) {
                        // Ground speed (m/s) along the ground course (deg).
                        let (spd, crs) = (spd.unwrap_or(0.0), crs.unwrap_or(0.0).to_radians());
                        gps_pos.push(Pos {
                            t,
                            lat: lat.unwrap_or(0.0),
                            lon: lon.unwrap_or(0.0),
                            alt_msl: alt.unwrap_or(0.0),
                            alt_rel: rel.unwrap_or(0.0),
                            vn: spd * crs.cos(),
                            ve: spd * crs.sin(),
                        });
                    }
                }
            }
            // ArduPilot logs YAcc as 0 when the receiver gives no heading.
            Kind::Gpa => {
                let acc = num(2).filter(|a| a.is_finite() && *a > 0.0);
                yaw_acc.push((t, num(1).unwrap_or(0.0) as u8, acc));
            }
            Kind::Msg => {
                if let Some(Value::Text(b)) = role.f[1].and_then(|i| fmt.value(m.payload, i)) {
                    // ArduPilot logs a companion's STATUSTEXT as
                    // "SRC=<system>/<component>:<text>" (GCS_Common.cpp).
                    let text = std::str::from_utf8(b).ok().map(|t| match t.strip_prefix("SRC=") {
                        Some(r) => r.split_once(':').map_or(r, |(_, text)| text),
                        None => t,
                    });
                    if let Some(kind) = text.and_then(crate::timeline::marker) {
                        log.markers.push(Mark { t, kind });
                    }
                }
            }
            _ => {}
        }
    }
    // No POS (ArduCopter before 3.3): where the GPS put the vehicle.
    if log.pos.is_empty() {
        log.pos = gps_pos;
    }
    // Each heading with the accuracy of its receiver's latest GPA at or
    // before it: Write_GPS writes the GPA just after the GPS, at the same
    // TimeUS, so the pairing waits for the whole log.
    yaw_acc.sort_by(|a, b| a.1.cmp(&b.1).then(a.0.total_cmp(&b.0)));
    for (t, receiver, heading) in headings {
        let from = yaw_acc.partition_point(|g| g.1 < receiver);
        let to = yaw_acc.partition_point(|g| g.1 <= receiver);
        let of_receiver = &yaw_acc[from..to];
        let acc = of_receiver
            .partition_point(|g| g.0 <= t)
            .checked_sub(1)
            .and_then(|k| of_receiver[k].2);
        log.gnss.push(GnssHdg { t, heading, acc });
    }
    let offset = utc_offset_us.unwrap_or(0.0);
    for a in &mut log.att {
        a.us = (a.us as f64 + offset).max(0.0) as u64;
    }
    log.frames = r.messages();
    log.bad_frames = r.bad_stretches();
    log.finish();
    log
}

/// The columns of the type named `name` when the log defines it with no
/// time at all (neither `TimeUS` nor `TimeMS`), as ArduCopter 3.1 and
/// older define ATT; None when it is timed, or not defined.
pub fn untimed_columns(bytes: &[u8], name: &str) -> Option<String> {
    let mut r = Reader::new(bytes);
    while r.next().is_some() {}
    let f = r.format(r.type_named(name)?)?;
    (f.field("TimeUS").is_none() && f.field("TimeMS").is_none()).then(|| f.labels.join(","))
}

/// A smaller copy of a log, byte for byte as the firmware wrote each
/// message kept: every FMT (and the units, multipliers, parameters, modes
/// and texts), and the messages of the types `keep` names whose `TimeUS` is
/// within `from_us..=to_us`. For fixtures cut from real flights.
pub fn excerpt(bytes: &[u8], keep: &[&str], from_us: f64, to_us: f64) -> Vec<u8> {
    const ALWAYS: [&str; 6] = ["FMTU", "UNIT", "MULT", "PARM", "MODE", "MSG"];
    let mut out = Vec::new();
    let mut r = Reader::new(bytes);
    while let Some(m) = r.next() {
        let Some(f) = r.format(m.type_id) else { continue };
        let wanted = m.type_id == FMT_TYPE
            || ALWAYS.contains(&f.name.as_str())
            || (keep.contains(&f.name.as_str())
                && f.field("TimeUS")
                    .and_then(|i| f.num(m.payload, i))
                    .is_some_and(|t| (from_us..=to_us).contains(&t)));
        if wanted {
            out.extend_from_slice(&HEAD);
            out.push(m.type_id);
            out.extend_from_slice(m.payload);
        }
    }
    out
}

/// ArduPilot's text DataFlash log (`.log`, as Mission Planner writes a
/// `.bin` out): one message a line, `NAME, v1, v2, ...`, the formats as
/// `FMT, type, length, name, format, columns` lines, values already
/// scaled (`L` in degrees, `c`/`C`/`e`/`E` in units, not hundredths).
/// Packed back into the binary form, every message at its FMT's length, so
/// the one reader reads both. Lines that do not fit their format are
/// counted and left out.
pub fn from_text(text: &str) -> (Vec<u8>, usize) {
    let mut out = Vec::new();
    let mut formats: std::collections::HashMap<String, (u8, usize, Vec<u8>)> =
        std::collections::HashMap::new();
    let mut bad = 0;
    for line in text.lines() {
        let delim = if line.contains(", ") { ", " } else { "," };
        // Only the line end: an empty last text field leaves the line
        // ending in the delimiter.
        let f: Vec<&str> = line.trim_end_matches(['\r', '\n']).split(delim).collect();
        let Some((&name, values)) = f.split_first() else {
            continue;
        };
        if name == "FMT" {
            // FMT, Type, Length, Name, Format, Columns (the columns joined by commas).
            let (Some(ty), Some(len), Some(n), Some(fmt)) = (
                values.first().and_then(|v| v.trim().parse::<u8>().ok()),
                values.get(1).and_then(|v| v.trim().parse::<usize>().ok()),
                values.get(2),
                values.get(3),
            ) else {
                bad += 1;
                continue;
            };
            let columns = values.get(4..).map(|c| c.join(",")).unwrap_or_default();
            let mut p = vec![ty, len.min(255) as u8];
            let mut put = |s: &str, k: usize| {
                let mut b = s.trim().as_bytes().to_vec();
                b.resize(k, 0);
                p.extend(b);
            };
            put(n, 4);
            put(fmt, 16);
            put(&columns, 64);
            out.extend_from_slice(&HEAD);
            out.push(FMT_TYPE);
            out.extend(p);
            formats.insert(n.trim().to_string(), (ty, len, fmt.trim().as_bytes().to_vec()));
            continue;
        }
        let Some((ty, len, fmt)) = formats.get(name.trim()) else {
            bad += 1;
            continue;
        };
        match pack(fmt, values, delim) {
            Some(mut p) if p.len() + 3 <= *len => {
                p.resize(len - 3, 0);
                out.extend_from_slice(&HEAD);
                out.push(*ty);
                out.extend(p);
            }
            _ => bad += 1,
        }
    }
    (out, bad)
}

/// One text message's values as its format's binary payload.
fn pack(fmt: &[u8], values: &[&str], delim: &str) -> Option<Vec<u8>> {
    if fmt.is_empty() {
        return Some(Vec::new());
    }
    if values.len() < fmt.len() {
        return None;
    }
    // A text last field may hold the delimiter itself (MSG's message).
    let last_text = values[fmt.len() - 1..].join(delim);
    let mut p = Vec::new();
    for (k, &c) in fmt.iter().enumerate() {
        let v = if k + 1 == fmt.len() && matches!(c, b'n' | b'N' | b'Z') {
            last_text.as_str()
        } else {
            values[k]
        };
        let v = v.trim();
        let num = || {
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite() || c == b'f' || c == b'd')
        };
        let int = |scale: f64| num().map(|x| (x * scale).round());
        match c {
            b'b' => p.push(int(1.0)? as i8 as u8),
            b'B' | b'M' => p.push(int(1.0)? as u8),
            b'h' => p.extend((int(1.0)? as i16).to_le_bytes()),
            b'H' => p.extend((int(1.0)? as u16).to_le_bytes()),
            b'c' => p.extend((int(100.0)? as i16).to_le_bytes()),
            b'C' => p.extend((int(100.0)? as u16).to_le_bytes()),
            b'i' => p.extend((int(1.0)? as i32).to_le_bytes()),
            b'I' => p.extend((int(1.0)? as u32).to_le_bytes()),
            b'e' => p.extend((int(100.0)? as i32).to_le_bytes()),
            b'E' => p.extend((int(100.0)? as u32).to_le_bytes()),
            b'L' => p.extend((int(1e7)? as i32).to_le_bytes()),
            b'f' => p.extend((num()? as f32).to_le_bytes()),
            b'd' => p.extend(num()?.to_le_bytes()),
            b'q' => p.extend((int(1.0)? as i64).to_le_bytes()),
            b'Q' => p.extend((v.parse::<u64>().ok().or_else(|| int(1.0).map(|x| x as u64))?).to_le_bytes()),
            b'n' | b'N' | b'Z' => {
                let mut b = v.as_bytes().to_vec();
                b.resize(size_of(c)?, 0);
                p.extend(b);
            }
            // int16[32]: not read by replay; zeros keep the length.
            b'a' => p.extend([0u8; 64]),
            _ => return None,
        }
    }
    Some(p)
}
