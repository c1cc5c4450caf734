//! PX4 ULog files (`.ulg`): a small reader of the format PX4's logger
//! writes (docs.px4.io, "ULog File Format"), as pyulog reads it.
//!
//! A 16-byte header ("ULog", 0x01 0x12 0x35, version, start time), then
//! messages of `u16 size, u8 type, payload`. The definitions come first:
//! `F` formats ("name:type field;type[n] field;..." with nested formats),
//! `I` information (boot time in UTC among them), parameters. Then the
//! data: `A` subscribes a message id to a format, `D` carries one sample
//! of it (`u16 id` then the packed fields, trailing padding left out), `L`
//! and `C` are logged strings (the daemon's STATUSTEXT lands there), `S`
//! is a sync marker to find the next message after damage.
//!
//! yule_log (a maintained streaming parser) was considered; replay needs a
//! handful of fields from a handful of topics, so this reader locates
//! those once per format and reads them in place, allocation-free per
//! sample, and is fuzzed (`fuzz/fuzz_targets/ulog.rs`). Damage is skipped
//! and counted, never fatal.

use std::collections::HashMap;

/// The file's first seven bytes.
pub const MAGIC: [u8; 7] = [b'U', b'L', b'o', b'g', 0x01, 0x12, 0x35];
const HEADER_LEN: usize = 16;
/// A sync message's payload.
const SYNC: [u8; 8] = [0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12];
/// Nested formats deeper than this are refused (a format naming itself).
const MAX_DEPTH: usize = 8;

/// A primitive field type.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Prim {
    /// int8_t
    I8,
    /// uint8_t, bool, char
    U8,
    /// int16_t
    I16,
    /// uint16_t
    U16,
    /// int32_t
    I32,
    /// uint32_t
    U32,
    /// int64_t
    I64,
    /// uint64_t
    U64,
    /// float
    F32,
    /// double
    F64,
}

impl Prim {
    fn of(name: &str) -> Option<Prim> {
        Some(match name {
            "int8_t" => Prim::I8,
            "uint8_t" | "bool" | "char" => Prim::U8,
            "int16_t" => Prim::I16,
            "uint16_t" => Prim::U16,
            "int32_t" => Prim::I32,
            "uint32_t" => Prim::U32,
            "int64_t" => Prim::I64,
            "uint64_t" => Prim::U64,
            "float" => Prim::F32,
            "double" => Prim::F64,
            _ => return None,
        })
    }

    fn size(self) -> usize {
        match self {
            Prim::I8 | Prim::U8 => 1,
            Prim::I16 | Prim::U16 => 2,
            Prim::I32 | Prim::U32 | Prim::F32 => 4,
            Prim::I64 | Prim::U64 | Prim::F64 => 8,
        }
    }

    /// The value at `b` (at least `size` bytes).
    fn read(self, b: &[u8]) -> f64 {
        let a = |n: usize| -> [u8; 8] {
            let mut x = [0u8; 8];
            x[..n].copy_from_slice(&b[..n]);
            x
        };
        match self {
            Prim::I8 => f64::from(b[0] as i8),
            Prim::U8 => f64::from(b[0]),
            Prim::I16 => f64::from(i16::from_le_bytes([b[0], b[1]])),
            Prim::U16 => f64::from(u16::from_le_bytes([b[0], b[1]])),
            Prim::I32 => f64::from(i32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Prim::U32 => f64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Prim::I64 => i64::from_le_bytes(a(8)) as f64,
            Prim::U64 => u64::from_le_bytes(a(8)) as f64,
            Prim::F32 => f64::from(f32::from_le_bytes([b[0], b[1], b[2], b[3]])),
            Prim::F64 => f64::from_le_bytes(a(8)),
        }
    }
}

/// One field of a format: its type name, array length (1 if none), name.
#[derive(Debug, Clone, PartialEq)]
struct Field {
    ty: String,
    count: usize,
    name: String,
}

/// The formats of a file, by name.
#[derive(Debug, Clone, Default)]
pub struct Formats {
    defs: HashMap<String, Vec<Field>>,
}

impl Formats {
    fn add(&mut self, text: &str) {
        let Some((name, body)) = text.split_once(':') else {
            return;
        };
        let fields = body
            .split(';')
            .filter(|f| !f.trim().is_empty())
            .filter_map(|f| {
                let (ty, name) = f.trim().split_once(' ')?;
                let (ty, count) = match ty.split_once('[') {
                    Some((t, n)) => (t, n.strip_suffix(']')?.parse().ok()?),
                    None => (ty, 1),
                };
                Some(Field {
                    ty: ty.to_string(),
                    count,
                    name: name.to_string(),
                })
            })
            .collect();
        self.defs.insert(name.to_string(), fields);
    }

    /// Size in bytes of a type (primitive or format).
    fn size_of(&self, ty: &str, depth: usize) -> Option<usize> {
        if let Some(p) = Prim::of(ty) {
            return Some(p.size());
        }
        if depth > MAX_DEPTH {
            return None;
        }
        self.defs.get(ty)?.iter().try_fold(0usize, |acc, f| {
            acc.checked_add(self.size_of(&f.ty, depth + 1)?.checked_mul(f.count)?)
        })
    }

    /// Where field `path` ("q[2]", "esc[3].esc_rpm", "lat") of format
    /// `format` lies: its type and byte offset.
    pub fn locate(&self, format: &str, path: &str) -> Option<(Prim, usize)> {
        let mut ty = format.to_string();
        let mut offset = 0usize;
        for (depth, seg) in path.split('.').enumerate() {
            let (name, index) = match seg.split_once('[') {
                Some((n, i)) => (n, i.strip_suffix(']')?.parse::<usize>().ok()?),
                None => (seg, 0),
            };
            let mut off = 0usize;
            let mut found = None;
            for f in self.defs.get(&ty)? {
                let size = self.size_of(&f.ty, depth)?;
                if f.name == name {
                    if index >= f.count {
                        return None;
                    }
                    found = Some((f.ty.clone(), off + index * size));
                    break;
                }
                off = off.checked_add(size.checked_mul(f.count)?)?;
            }
            let (t, o) = found?;
            offset = offset.checked_add(o)?;
            ty = t;
        }
        Prim::of(&ty).map(|p| (p, offset))
    }
}

/// The message types of the format.
fn known(kind: u8) -> bool {
    matches!(
        kind,
        b'B' | b'F' | b'I' | b'M' | b'P' | b'Q' | b'A' | b'R' | b'D' | b'L' | b'C' | b'S' | b'O'
    )
}

/// Trailing padding a sample may leave out, bytes (fields are aligned to
/// at most 8).
const MAX_TRAILING_PADDING: usize = 8;

/// One message of the data section that replay uses.
#[derive(Debug, Clone, Copy)]
pub enum Item<'a> {
    /// A sample of subscription `msg_id` (`payload` after the id).
    Data {
        /// The subscription.
        msg_id: u16,
        /// The packed fields.
        payload: &'a [u8],
    },
    /// A logged string at `timestamp_us`.
    Text {
        /// Microseconds since boot.
        timestamp_us: u64,
        /// The text.
        text: &'a [u8],
    },
}

/// A read field: its location, to read from samples.
#[derive(Debug, Clone, Copy)]
pub struct Loc(Prim, usize);

impl Loc {
    /// The value in `payload`, None where the sample is too short.
    pub fn get(&self, payload: &[u8]) -> Option<f64> {
        payload
            .get(self.1..self.1 + self.0.size())
            .map(|b| self.0.read(b))
    }
}

/// Reads a ULog file's messages.
pub struct Reader<'a> {
    bytes: &'a [u8],
    pos: usize,
    /// The formats, once defined.
    pub formats: Formats,
    /// Subscriptions: msg_id -> (format name, multi id).
    pub subscriptions: HashMap<u16, (String, u8)>,
    /// `I` information: key (without its type) -> raw value.
    pub info: HashMap<String, Vec<u8>>,
    /// Per subscription, its format's size (None: cannot be known).
    sizes: HashMap<u16, Option<usize>>,
    bad: usize,
    in_bad: bool,
    messages: usize,
}

impl<'a> Reader<'a> {
    /// A reader, or None when `bytes` is not a ULog file.
    pub fn new(bytes: &'a [u8]) -> Option<Reader<'a>> {
        (bytes.len() >= HEADER_LEN && bytes.starts_with(&MAGIC)).then(|| Reader {
            bytes,
            pos: HEADER_LEN,
            formats: Formats::default(),
            subscriptions: HashMap::new(),
            info: HashMap::new(),
            sizes: HashMap::new(),
            bad: 0,
            in_bad: false,
            messages: 0,
        })
    }

    /// Damaged stretches skipped.
    pub fn bad_stretches(&self) -> usize {
        self.bad
    }

    /// Intact messages read.
    pub fn messages(&self) -> usize {
        self.messages
    }

    /// Where field `path` of subscription `msg_id`'s format lies.
    pub fn locate(&self, msg_id: u16, path: &str) -> Option<Loc> {
        let (fmt, _) = self.subscriptions.get(&msg_id)?;
        self.formats.locate(fmt, path).map(|(p, o)| Loc(p, o))
    }

    /// Whether a sample of `len` bytes fits subscription `msg_id`'s format
    /// (an unknown subscription fits nothing).
    fn fits(&mut self, msg_id: u16, len: usize) -> bool {
        let size = match self.sizes.get(&msg_id) {
            Some(s) => *s,
            None => {
                let s = self
                    .subscriptions
                    .get(&msg_id)
                    .and_then(|(name, _)| self.formats.size_of(name, 0));
                self.sizes.insert(msg_id, s);
                s
            }
        };
        size.is_some_and(|s| len <= s && len + MAX_TRAILING_PADDING >= s)
    }

    fn damaged(&mut self) {
        if !self.in_bad {
            self.in_bad = true;
            self.bad += 1;
        }
        // Resynchronise after the next sync message, or give up.
        let rest = &self.bytes[self.pos.min(self.bytes.len())..];
        self.pos = match rest.windows(SYNC.len()).skip(1).position(|w| w == SYNC) {
            Some(i) => self.pos + 1 + i + SYNC.len(),
            None => self.bytes.len(),
        };
    }

    /// The next data sample or logged string (definitions and the rest
    /// are taken in on the way).
    #[allow(clippy::should_implement_trait)]
    pub fn next(&mut self) -> Option<Item<'a>> {
        let bytes = self.bytes;
        loop {
            let rest = bytes.get(self.pos..)?;
            if rest.len() < 3 {
                if !rest.is_empty() {
                    self.in_bad = false;
                    self.damaged();
                }
                return None;
            }
            let size = usize::from(u16::from_le_bytes([rest[0], rest[1]]));
            let kind = rest[2];
            let Some(p) = rest.get(3..3 + size) else {
                // Truncated (or a wrong size): look for a sync.
                self.damaged();
                continue;
            };
            // A known type, followed by another message's header (or the
            // end): a size that is wrong would otherwise swallow what follows.
            let next_ok = rest.get(3 + size + 2).is_none_or(|&k| known(k));
            if !known(kind) || !next_ok {
                self.damaged();
                continue;
            }
            if kind == b'D' && p.len() >= 2 && !self.fits(u16::from_le_bytes([p[0], p[1]]), p.len() - 2) {
                self.damaged();
                continue;
            }
            self.pos += 3 + size;
            self.in_bad = false;
            self.messages += 1;
            match kind {
                b'F' => {
                    if let Ok(t) = std::str::from_utf8(p) {
                        self.formats.add(t);
                    }
                }
                b'I' if !p.is_empty() => {
                    let k = usize::from(p[0]);
                    if let Some(key) = p.get(1..1 + k).and_then(|k| std::str::from_utf8(k).ok()) {
                        let name = key.rsplit(' ').next().unwrap_or(key).to_string();
                        self.info.insert(name, p[1 + k..].to_vec());
                    }
                }
                b'A' if p.len() >= 3 => {
                    let id = u16::from_le_bytes([p[1], p[2]]);
                    self.sizes.remove(&id);
                    let name = String::from_utf8_lossy(&p[3..]).into_owned();
                    self.subscriptions.insert(id, (name, p[0]));
                }
                b'D' if p.len() >= 2 => {
                    return Some(Item::Data {
                        msg_id: u16::from_le_bytes([p[0], p[1]]),
                        payload: &p[2..],
                    });
                }
                b'L' if p.len() >= 9 => {
                    let ts = u64::from_le_bytes(p[1..9].try_into().unwrap_or([0; 8]));
                    return Some(Item::Text {
                        timestamp_us: ts,
                        text: &p[9..],
                    });
                }
                b'C' if p.len() >= 11 => {
                    let ts = u64::from_le_bytes(p[3..11].try_into().unwrap_or([0; 8]));
                    return Some(Item::Text {
                        timestamp_us: ts,
                        text: &p[11..],
                    });
                }
                _ => {}
            }
        }
    }
}

/// Roll, pitch, yaw (deg, yaw in [0, 360)) of a unit quaternion (w, x, y, z),
/// body to NED, in the ZYX order MAVLink's ATTITUDE uses.
fn euler_deg(w: f64, x: f64, y: f64, z: f64) -> (f64, f64, f64) {
    let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
    let pitch = (2.0 * (w * y - z * x)).clamp(-1.0, 1.0).asin();
    let yaw = (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z));
    (
        roll.to_degrees(),
        pitch.to_degrees(),
        yaw.to_degrees().rem_euclid(360.0),
    )
}

/// Where esc_status keeps what replay reads: the time, the count, and per
/// ESC its rpm, voltage and current.
#[derive(Debug, Clone)]
struct EscLocs {
    ts: Loc,
    count: Loc,
    each: Vec<[Loc; 3]>,
}

/// The topics replay reads and how.
#[derive(Debug, Clone)]
enum Topic {
    Attitude([Loc; 5]),
    Global([Loc; 4]),
    Local([Loc; 3]),
    Air([Loc; 3]),
    Esc(Box<EscLocs>),
    Outputs(Loc, Loc, Vec<Loc>),
    Wind([Loc; 3]),
    Gps(GpsLocs),
    Ignored,
}

/// Where a GNSS topic keeps what replay reads. The heading fields are
/// optional: PX4 added them to the topic later than the rest.
#[derive(Debug, Clone, Copy)]
struct GpsLocs {
    ts: Loc,
    utc: Loc,
    heading: Option<Loc>,
    heading_accuracy: Option<Loc>,
    /// vehicle_gps_position (the receiver PX4 selected, or the blend),
    /// rather than one receiver's sensor_gps.
    selected: bool,
}

fn topic(r: &Reader<'_>, msg_id: u16) -> Topic {
    let Some((name, multi)) = r.subscriptions.get(&msg_id) else {
        return Topic::Ignored;
    };
    // Only the first instance of each (the primary EKF, baro, GPS); but
    // every GNSS receiver, whose headings are each their own.
    if *multi != 0 && name != "sensor_gps" {
        return Topic::Ignored;
    }
    let l = |p: &str| r.locate(msg_id, p);
    let all = |ps: &[&str]| ps.iter().map(|p| l(p)).collect::<Option<Vec<Loc>>>();
    let t = match name.as_str() {
        "vehicle_attitude" => all(&["timestamp", "q[0]", "q[1]", "q[2]", "q[3]"])
            .map(|v| Topic::Attitude([v[0], v[1], v[2], v[3], v[4]])),
        "vehicle_global_position" => {
            all(&["timestamp", "lat", "lon", "alt"]).map(|v| Topic::Global([v[0], v[1], v[2], v[3]]))
        }
        "vehicle_local_position" => all(&["vx", "vy", "z"]).map(|v| Topic::Local([v[0], v[1], v[2]])),
        "vehicle_air_data" => all(&["timestamp", "baro_pressure_pa", "baro_temp_celcius"])
            .map(|v| Topic::Air([v[0], v[1], v[2]])),
        "esc_status" => {
            let each = (0..8)
                .map_while(|i| {
                    let f = |n: &str| l(&format!("esc[{i}].{n}"));
                    Some([f("esc_rpm")?, f("esc_voltage")?, f("esc_current")?])
                })
                .collect();
            match (l("timestamp"), l("esc_count")) {
                (Some(ts), Some(count)) => Some(Topic::Esc(Box::new(EscLocs { ts, count, each }))),
                _ => None,
            }
        }
        "actuator_outputs" => match (l("timestamp"), l("noutputs")) {
            (Some(ts), Some(n)) => {
                let outs = (0..16).map_while(|i| l(&format!("output[{i}]"))).collect();
                Some(Topic::Outputs(ts, n, outs))
            }
            _ => None,
        },
        "wind" => {
            all(&["timestamp", "windspeed_north", "windspeed_east"]).map(|v| Topic::Wind([v[0], v[1], v[2]]))
        }
        "vehicle_gps_position" | "sensor_gps" => match (l("timestamp"), l("time_utc_usec")) {
            (Some(ts), Some(utc)) => Some(Topic::Gps(GpsLocs {
                ts,
                utc,
                heading: l("heading"),
                heading_accuracy: l("heading_accuracy"),
                selected: name == "vehicle_gps_position",
            })),
            _ => None,
        },
        _ => None,
    };
    t.unwrap_or(Topic::Ignored)
}

/// A ULog file as the replay's time line: PX4's boot clock (ms), UTC from
/// GPS time, else the file's `boot_time_utc_us`.
pub(crate) fn to_log(bytes: &[u8]) -> crate::timeline::Log {
    use crate::timeline::{Att, Esc, GnssHdg, Log, Mark, Pos, Press, Servo, Wind};
    let mut log = Log::default();
    let Some(mut r) = Reader::new(bytes) else {
        return log;
    };
    let mut topics: HashMap<u16, Topic> = HashMap::new();
    let mut local: Option<[f64; 3]> = None;
    let mut last_yaw: Option<(f64, f64)> = None;
    let mut utc_offset_us: Option<f64> = None;
    // GNSS headings from vehicle_gps_position and from the receivers' own
    // sensor_gps, kept apart: where a log has both, vehicle_gps_position
    // repeats one receiver's (or their blend), and only one is kept.
    let mut gnss_selected: Vec<GnssHdg> = Vec::new();
    let mut gnss_receivers: Vec<GnssHdg> = Vec::new();
    while let Some(item) = r.next() {
        let (msg_id, p) = match item {
            Item::Text { timestamp_us, text } => {
                let text = String::from_utf8_lossy(text);
                if let Some(kind) = crate::timeline::marker(&text) {
                    log.markers.push(Mark {
                        t: timestamp_us as f64 / 1000.0,
                        kind,
                    });
                }
                continue;
            }
            Item::Data { msg_id, payload } => (msg_id, payload),
        };
        let topic = &*topics.entry(msg_id).or_insert_with(|| topic(&r, msg_id));
        let t_of = |loc: &Loc| loc.get(p).map(|us| us / 1000.0);
        match topic {
            Topic::Attitude([ts, w, x, y, z]) => {
                let (Some(t), Some(w), Some(x), Some(y), Some(z)) =
                    (t_of(ts), w.get(p), x.get(p), y.get(p), z.get(p))
                else {
                    continue;
                };
                let norm = (w * w + x * x + y * y + z * z).sqrt();
                if !(norm.is_finite() && (0.9..1.1).contains(&norm)) {
                    log.rejected.push(t);
                    continue;
                }
                let (roll, pitch, yaw) = euler_deg(w / norm, x / norm, y / norm, z / norm);
                let yaw_rate = Att::yaw_rate_since(last_yaw, t, yaw);
                last_yaw = Some((t, yaw));
                log.att.push(Att {
                    t,
                    us: (t * 1000.0) as u64,
                    roll,
                    pitch,
                    yaw,
                    yaw_rate,
                });
            }
            Topic::Local([vx, vy, z]) => {
                if let (Some(a), Some(b), Some(c)) = (vx.get(p), vy.get(p), z.get(p)) {
                    local = Some([a, b, c]).filter(|v| v.iter().all(|x| x.is_finite()));
                }
            }
            Topic::Global([ts, lat, lon, alt]) => {
                let (Some(t), Some(lat), Some(lon), Some(alt)) =
                    (t_of(ts), lat.get(p), lon.get(p), alt.get(p))
                else {
                    continue;
                };
                if !(lat.is_finite() && lon.is_finite() && alt.is_finite()) {
                    log.rejected.push(t);
                    continue;
                }
                let [vn, ve, z] = local.unwrap_or([f64::NAN; 3]);
                log.pos.push(Pos {
                    t,
                    lat,
                    lon,
                    alt_msl: alt,
                    // Height above the EKF's origin, where PX4 took off.
                    alt_rel: -z,
                    vn,
                    ve,
                });
            }
            Topic::Air([ts, pr, temp]) => {
                if let (Some(t), Some(pr), Some(temp)) = (t_of(ts), pr.get(p), temp.get(p)) {
                    log.press.push(Press { t, p: pr, temp });
                }
            }
            Topic::Esc(e) => {
                let Some(t) = t_of(&e.ts) else { continue };
                let n = e.count.get(p).unwrap_or(0.0) as usize;
                for (index, [rpm, v, c]) in e.each.iter().enumerate().take(n) {
                    if let (Some(rpm), Some(v), Some(c)) = (rpm.get(p), v.get(p), c.get(p)) {
                        log.esc.push(Esc {
                            t,
                            index,
                            volt: v,
                            curr: c,
                            rpm,
                        });
                    }
                }
            }
            Topic::Outputs(ts, n, outs) => {
                let Some(t) = t_of(ts) else { continue };
                let n = n.get(p).unwrap_or(0.0) as usize;
                let pwm: Vec<f64> = outs.iter().take(n).map_while(|l| l.get(p)).collect();
                log.servo.push(Servo { t, pwm });
            }
            Topic::Wind([ts, n, e]) => {
                if let (Some(t), Some(n), Some(e)) = (t_of(ts), n.get(p), e.get(p)) {
                    if n.is_finite() && e.is_finite() {
                        log.wind.push(Wind { t, n, e });
                    }
                }
            }
            Topic::Gps(g) => {
                if let (None, Some(t), Some(utc)) = (utc_offset_us, g.ts.get(p), g.utc.get(p)) {
                    if utc > 1e15 {
                        utc_offset_us = Some(utc - t);
                    }
                }
                // The heading is NaN unless the receiver has one
                // (dual-antenna or moving baseline), in radians -pi..pi,
                // its antennas' offset already taken off; its accuracy is
                // 0 (or NaN) where the receiver gives none.
                let heading = g.heading.and_then(|l| l.get(p)).filter(|h| h.is_finite());
                if let (Some(t), Some(h)) = (t_of(&g.ts), heading) {
                    let acc = g
                        .heading_accuracy
                        .and_then(|l| l.get(p))
                        .filter(|a| a.is_finite() && *a > 0.0)
                        .map(f64::to_degrees);
                    let s = GnssHdg {
                        t,
                        heading: h.to_degrees().rem_euclid(360.0),
                        acc,
                    };
                    if g.selected {
                        gnss_selected.push(s);
                    } else {
                        gnss_receivers.push(s);
                    }
                }
            }
            Topic::Ignored => {}
        }
    }
    let boot_utc = r
        .info
        .get("boot_time_utc_us")
        .and_then(|v| v.get(..8))
        .map(|b| u64::from_le_bytes(b.try_into().unwrap_or([0; 8])) as f64)
        .filter(|&u| u > 1e15);
    let offset = utc_offset_us.or(boot_utc).unwrap_or(0.0);
    for a in &mut log.att {
        a.us = (a.us as f64 + offset).max(0.0) as u64;
    }
    // The headings PX4's estimator used (vehicle_gps_position), where the
    // log has them; else every receiver's.
    log.gnss = if gnss_selected.is_empty() {
        gnss_receivers
    } else {
        gnss_selected
    };
    log.frames = r.messages();
    log.bad_frames = r.bad_stretches();
    log.finish();
    log
}

/// A smaller copy of a ULog file: the header and every definition as
/// written, the subscriptions and samples of the topics `keep` names (each
/// at most one sample per `interval_us`, as PX4's logger thins a topic
/// given an interval) whose timestamp is within `from_us..=to_us`, and the
/// logged strings. Each message kept is byte for byte the firmware's.
pub fn excerpt(bytes: &[u8], keep: &[&str], from_us: f64, to_us: f64, interval_us: f64) -> Vec<u8> {
    let mut out = Vec::new();
    let Some(mut r) = Reader::new(bytes) else {
        return out;
    };
    out.extend_from_slice(&bytes[..HEADER_LEN]);
    let mut last: HashMap<u16, f64> = HashMap::new();
    let mut pos = HEADER_LEN;
    while r.next_raw_into(&mut pos, |kind, raw, r| {
        let keep_it = match kind {
            b'D' => raw.get(3..5).is_some_and(|id| {
                let id = u16::from_le_bytes([id[0], id[1]]);
                let named = r
                    .subscriptions
                    .get(&id)
                    .is_some_and(|(n, _)| keep.contains(&n.as_str()));
                let t = r.locate(id, "timestamp").and_then(|l| l.get(&raw[5..]));
                match (named, t) {
                    (true, Some(t)) if (from_us..=to_us).contains(&t) => {
                        let due = last.get(&id).is_none_or(|&l| t - l >= interval_us);
                        if due {
                            last.insert(id, t);
                        }
                        due
                    }
                    _ => false,
                }
            }),
            b'A' => raw
                .get(6..)
                .is_some_and(|n| keep.contains(&String::from_utf8_lossy(n).as_ref())),
            // Sync messages stay: a reader finds its way back by them.
            b'R' | b'O' => false,
            _ => true,
        };
        if keep_it {
            out.extend_from_slice(raw);
        }
    }) {}
    out
}

impl Reader<'_> {
    /// Read one whole message at `*pos` (taking in definitions), hand its
    /// raw bytes to `f`; false at the end or at damage.
    fn next_raw_into(&mut self, pos: &mut usize, mut f: impl FnMut(u8, &[u8], &Self)) -> bool {
        self.pos = *pos;
        let start = self.pos;
        let before = self.messages;
        let _ = self.next();
        if self.messages == before || self.bad > 0 {
            return false;
        }
        // `next` reads on past messages it does not return; hand over each.
        let end = self.pos;
        let mut p = start;
        while p + 3 <= end {
            let size = usize::from(u16::from_le_bytes([self.bytes[p], self.bytes[p + 1]]));
            let kind = self.bytes[p + 2];
            let raw = &self.bytes[p..(p + 3 + size).min(end)];
            f(kind, raw, self);
            p += 3 + size;
        }
        *pos = end;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn msg(kind: u8, payload: &[u8]) -> Vec<u8> {
        let mut m = (payload.len() as u16).to_le_bytes().to_vec();
        m.push(kind);
        m.extend_from_slice(payload);
        m
    }

    fn file() -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        b.push(1);
        b.extend(0u64.to_le_bytes());
        b.extend(msg(b'F', b"inner:int32_t rpm;float volt;"));
        b.extend(msg(
            b'F',
            b"outer:uint64_t timestamp;float[4] q;uint8_t n;inner[2] e;uint8_t[3] _padding0;",
        ));
        let mut a = vec![0u8];
        a.extend(7u16.to_le_bytes());
        a.extend(b"outer");
        b.extend(msg(b'A', &a));
        let mut d = 7u16.to_le_bytes().to_vec();
        d.extend(1_000_000u64.to_le_bytes());
        for q in [1.0f32, 0.0, 0.0, 0.0] {
            d.extend(q.to_le_bytes());
        }
        d.push(2);
        for (rpm, v) in [(1000i32, 12.0f32), (-5, 11.5)] {
            d.extend(rpm.to_le_bytes());
            d.extend(v.to_le_bytes());
        }
        // Trailing padding is not logged.
        b.extend(msg(b'D', &d));
        let mut l = vec![6u8];
        l.extend(2_000_000u64.to_le_bytes());
        l.extend(b"windhover: turn of 16 steps");
        b.extend(msg(b'L', &l));
        b
    }

    #[test]
    fn nested_fields_are_found_and_read() {
        let b = file();
        let mut r = Reader::new(&b).unwrap();
        let Some(Item::Data { msg_id, payload }) = r.next() else {
            panic!("no data")
        };
        assert_eq!(msg_id, 7);
        let get = |p: &str| r.locate(msg_id, p).and_then(|l| l.get(payload));
        assert_eq!(get("timestamp"), Some(1e6));
        assert_eq!(get("q[0]"), Some(1.0));
        assert_eq!(get("n"), Some(2.0));
        assert_eq!(get("e[1].rpm"), Some(-5.0));
        assert_eq!(get("e[1].volt"), Some(11.5));
        assert_eq!(get("e[2].rpm"), None);
        assert_eq!(get("nothing"), None);
        match r.next() {
            Some(Item::Text { timestamp_us, text }) => {
                assert_eq!(timestamp_us, 2_000_000);
                assert_eq!(text, b"windhover: turn of 16 steps");
            }
            other => panic!("{other:?}"),
        }
        assert!(r.next().is_none());
        assert_eq!(r.bad_stretches(), 0);
    }

    #[test]
    fn a_self_nesting_format_is_refused_not_a_stack_overflow() {
        let mut f = Formats::default();
        f.add("loop:uint64_t timestamp;loop[2] again;");
        assert_eq!(f.locate("loop", "again[0].timestamp"), None);
        assert_eq!(f.locate("loop", "timestamp").map(|l| l.1), Some(0));
    }

    #[test]
    fn damage_skips_to_the_next_sync() {
        let mut b = file();
        let good_len = b.len();
        b.extend([0xFF; 10]);
        b.extend(msg(b'S', &SYNC));
        b.extend_from_slice(&file()[HEADER_LEN..]);
        b.truncate(b.len() - 5);
        let mut r = Reader::new(&b).unwrap();
        let mut n = 0;
        while r.next().is_some() {
            n += 1;
        }
        assert!(good_len < b.len());
        // The first file's data; its text is followed by garbage, so its
        // size cannot be trusted and it goes with the damage; the second
        // file's data; its text cut short.
        assert_eq!(n, 2);
        assert_eq!(r.bad_stretches(), 2);
        assert_eq!(euler_deg(1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0));
    }

    /// The GNSS topics' fields that replay reads, in PX4's order, the
    /// others left out.
    const GPS_FIELDS: &str = "uint64_t timestamp;uint64_t time_utc_usec;float heading;\
        float heading_accuracy;uint8_t fix_type;uint8_t[7] _padding0;";
    /// The same before PX4 logged a heading.
    const GPS_FIELDS_WITHOUT_HEADING: &str =
        "uint64_t timestamp;uint64_t time_utc_usec;uint8_t fix_type;uint8_t[7] _padding0;";
    const ATTITUDE: &str = "vehicle_attitude:uint64_t timestamp;float[4] q;";
    /// UTC at boot.
    const BOOT_UTC_US: u64 = 1_700_000_000_000_000;

    /// A file of `formats`, `subscriptions` (multi id, msg id, format)
    /// and `data` (msg id, packed fields).
    fn ulog(formats: &[String], subscriptions: &[(u8, u16, &str)], data: &[(u16, Vec<u8>)]) -> Vec<u8> {
        let mut b = MAGIC.to_vec();
        b.push(1);
        b.extend(0u64.to_le_bytes());
        for f in formats {
            b.extend(msg(b'F', f.as_bytes()));
        }
        for &(multi, id, name) in subscriptions {
            let mut a = vec![multi];
            a.extend(id.to_le_bytes());
            a.extend(name.as_bytes());
            b.extend(msg(b'A', &a));
        }
        for (id, fields) in data {
            let mut d = id.to_le_bytes().to_vec();
            d.extend(fields);
            b.extend(msg(b'D', &d));
        }
        b
    }

    /// A sample of GPS_FIELDS (a 3D fix), its trailing padding left out.
    fn gps(t_us: u64, heading: f32, heading_accuracy: f32) -> Vec<u8> {
        let mut d = t_us.to_le_bytes().to_vec();
        d.extend((BOOT_UTC_US + t_us).to_le_bytes());
        d.extend(heading.to_le_bytes());
        d.extend(heading_accuracy.to_le_bytes());
        d.push(3);
        d
    }

    fn gnss(log: &crate::timeline::Log) -> Vec<(f64, f64, Option<f64>)> {
        log.gnss.iter().map(|g| (g.t, g.heading, g.acc)).collect()
    }

    #[test]
    fn gnss_headings_are_read_in_degrees_0_to_360_with_their_accuracy() {
        use std::f32::consts::FRAC_PI_2;
        let b = ulog(
            &[
                format!("vehicle_gps_position:{GPS_FIELDS}"),
                format!("sensor_gps:{GPS_FIELDS}"),
            ],
            &[(0, 1, "vehicle_gps_position"), (0, 2, "sensor_gps")],
            &[
                // North; an accuracy of 0 is none.
                (1, gps(1_000_000, 0.0, 0.0)),
                // The receiver's own, which vehicle_gps_position repeats.
                (2, gps(1_050_000, 1.0, 0.1)),
                (1, gps(1_200_000, -FRAC_PI_2, 0.5)),
                // No heading.
                (1, gps(1_400_000, f32::NAN, 0.1)),
                (1, gps(1_600_000, 3.0, f32::NAN)),
            ],
        );
        let log = to_log(&b);
        assert_eq!(log.bad_frames, 0);
        let got = gnss(&log);
        assert_eq!(got.len(), 3, "{got:?}");
        assert_eq!(got[0], (1000.0, 0.0, None));
        let (t, h, acc) = got[1];
        assert_eq!(t, 1200.0);
        assert!((h - 270.0).abs() < 1e-4, "{h}");
        assert!(
            acc.is_some_and(|a| (a - 0.5f64.to_degrees()).abs() < 1e-9),
            "{acc:?}"
        );
        let (t, h, acc) = got[2];
        assert_eq!(t, 1600.0);
        assert!((h - 3.0f64.to_degrees()).abs() < 1e-9, "{h}");
        assert_eq!(acc, None);
    }

    #[test]
    fn every_receiver_s_heading_where_vehicle_gps_position_has_none() {
        let b = ulog(
            &[
                format!("vehicle_gps_position:{GPS_FIELDS}"),
                format!("sensor_gps:{GPS_FIELDS}"),
            ],
            &[
                (0, 1, "vehicle_gps_position"),
                (0, 2, "sensor_gps"),
                (1, 3, "sensor_gps"),
            ],
            &[
                (1, gps(1_000_000, f32::NAN, 0.0)),
                (2, gps(1_010_000, f32::NAN, 0.0)),
                // The second receiver (a moving-baseline rover).
                (3, gps(1_020_000, 0.5, 0.125)),
                (1, gps(1_200_000, f32::NAN, 0.0)),
                (3, gps(1_220_000, -0.5, 0.125)),
            ],
        );
        let got = gnss(&to_log(&b));
        assert_eq!(got.len(), 2, "{got:?}");
        let deg = 0.5f64.to_degrees();
        let acc = Some(0.125f64.to_degrees());
        assert_eq!((got[0].0, got[0].2), (1020.0, acc));
        assert!((got[0].1 - deg).abs() < 1e-9, "{got:?}");
        assert_eq!((got[1].0, got[1].2), (1220.0, acc));
        assert!((got[1].1 - (360.0 - deg)).abs() < 1e-9, "{got:?}");
    }

    #[test]
    fn a_gps_topic_without_heading_still_gives_utc_and_no_headings() {
        let mut attitude = 2_000_000u64.to_le_bytes().to_vec();
        for q in [1.0f32, 0.0, 0.0, 0.0] {
            attitude.extend(q.to_le_bytes());
        }
        let mut fix = 900_000u64.to_le_bytes().to_vec();
        fix.extend((BOOT_UTC_US + 900_000).to_le_bytes());
        fix.push(3);
        let b = ulog(
            &[
                format!("vehicle_gps_position:{GPS_FIELDS_WITHOUT_HEADING}"),
                ATTITUDE.to_string(),
            ],
            &[(0, 1, "vehicle_gps_position"), (0, 2, "vehicle_attitude")],
            &[(1, fix), (2, attitude)],
        );
        let log = to_log(&b);
        assert_eq!(log.bad_frames, 0);
        assert!(log.gnss.is_empty(), "{:?}", log.gnss);
        assert_eq!(log.att.len(), 1);
        // UTC from the GPS topic's time_utc_usec.
        assert_eq!(log.att[0].us, BOOT_UTC_US + 2_000_000);
    }

    #[test]
    fn the_sih_log_s_gps_without_a_heading_gives_none() {
        // PX4 SIH's simulated receiver: heading NaN in all 524 of its
        // vehicle_gps_position samples (pyulog reads them so).
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/px4-sih-16step.ulg");
        let log = to_log(&std::fs::read(path).unwrap());
        assert!(!log.att.is_empty());
        assert!(log.gnss.is_empty(), "{} headings", log.gnss.len());
    }
}
