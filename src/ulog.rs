//! PX4 ULog files (`.ulg`): a small reader of the format PX4's logger
//! writes (docs.px4.io, "ULog File Format"), as pyulog reads it.
//!
//! A 16-byte header ("ULog", 0x01 0x12 0x35, version, start time), then
//! messages of `u16 size, u8 type, payload`. The definitions come first:
//! `F` formats (`"name:type field;type[n] field;..."` with nested formats),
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

mod timeline;

#[cfg(test)]
mod tests;

pub(crate) use timeline::to_log;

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

    /// Where field `path` (`"q[2]"`, `"esc[3].esc_rpm"`, `"lat"`) of format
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
