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

mod text_log;
mod timeline;

#[cfg(test)]
mod tests;

pub use text_log::from_text;
pub use timeline::to_log;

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
