//! ArduPilot's text DataFlash log (`.log`), as Mission Planner writes it.
//! Owns packing its lines back into the binary form, each message at its
//! FMT's length, so that the one [`Reader`](super::Reader) reads both.

use super::{size_of, FMT_TYPE, HEAD};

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
