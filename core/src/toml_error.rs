//! Turning TOML and serde errors into "file:line:col: reason".
//!
//! Every config file the daemon reads (airframe, daemon config) goes through
//! here so that a bad file always names itself, the line and the reason, and
//! never falls back to defaults silently.

use std::collections::BTreeMap;
use std::fmt;
use std::marker::PhantomData;
use std::path::{Path, PathBuf};

use serde::de::{DeserializeSeed, IgnoredAny, MapAccess, SeqAccess, Visitor};
use toml::Spanned;

/// A configuration file that could not be used.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    /// The file could not be read at all.
    #[error("{path}: cannot read: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// What the OS said.
        source: std::io::Error,
    },
    /// The file was read but its content is wrong (syntax, unknown key, type, range).
    #[error("{location}: {reason}")]
    Invalid {
        /// Where, as precisely as known.
        location: Location,
        /// What is wrong, in words.
        reason: String,
    },
}

/// A place in a file: path and, when known, 1-based line and column.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Location {
    /// The file (or a name such as `"<inline>"`).
    pub path: PathBuf,
    /// 1-based line and column, when the error has a span.
    pub line_col: Option<(usize, usize)>,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line_col {
            Some((l, c)) => write!(f, "{}:{}:{}", self.path.display(), l, c),
            None => write!(f, "{}", self.path.display()),
        }
    }
}

impl ConfigError {
    /// An error at a byte offset of `text` (the file's content).
    pub fn at_offset(path: &Path, text: &str, offset: Option<usize>, reason: impl Into<String>) -> Self {
        ConfigError::Invalid {
            location: Location {
                path: path.to_path_buf(),
                line_col: offset.map(|o| line_col(text, o)),
            },
            reason: reason.into(),
        }
    }

    /// An error for the whole file (a cross-field check with no single span).
    pub fn whole_file(path: &Path, reason: impl Into<String>) -> Self {
        ConfigError::Invalid {
            location: Location {
                path: path.to_path_buf(),
                line_col: None,
            },
            reason: reason.into(),
        }
    }

    /// The 1-based line of the error, if it has one (for tests and tools).
    pub fn line(&self) -> Option<usize> {
        self.line_col().map(|(l, _)| l)
    }

    /// The 1-based line and column of the error, if it has them (to list a
    /// file's errors in the order they stand in it).
    pub fn line_col(&self) -> Option<(usize, usize)> {
        match self {
            ConfigError::Invalid { location, .. } => location.line_col,
            ConfigError::Read { .. } => None,
        }
    }
}

/// 1-based line and column of a byte offset.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text.as_bytes()[..offset];
    let line = before.iter().filter(|&&b| b == b'\n').count() + 1;
    let col = offset - before.iter().rposition(|&b| b == b'\n').map_or(0, |p| p + 1) + 1;
    (line, col)
}

/// Parse `text` (the content of `path`) as `T`, with errors that name the line.
pub fn parse_toml<T: serde::de::DeserializeOwned>(path: &Path, text: &str) -> Result<T, ConfigError> {
    toml::from_str::<T>(text).map_err(|e| located(path, text, e))
}

/// Parse only the top-level key (or table) `key` of `text` as `T`, passing
/// over the rest of the file. Each table checked on its own reports its own
/// mistakes, so one table's error does not hide another's; the positions
/// are toml's own, as with [`parse_toml`]. None: the key is not there.
pub fn parse_table<T: serde::de::DeserializeOwned>(
    path: &Path,
    text: &str,
    key: &str,
) -> Result<Option<T>, ConfigError> {
    OneKey {
        key,
        value: PhantomData::<T>,
    }
    .deserialize(toml::Deserializer::new(text))
    .map_err(|e| located(path, text, e))
}

/// The reason for a key that `expected` does not hold, worded as serde
/// words it for a struct's unknown field (so both read alike).
pub fn unknown_key(key: &str, expected: &'static [&'static str]) -> String {
    <toml::de::Error as serde::de::Error>::unknown_field(key, expected)
        .message()
        .to_string()
}

/// A toml error as a located `ConfigError`.
fn located(path: &Path, text: &str, e: toml::de::Error) -> ConfigError {
    let reason = e.message().trim().to_string();
    name_the_key(
        ConfigError::at_offset(path, text, e.span().map(|s| s.start), reason),
        text,
    )
}

/// Deserializes the value of one top-level key of a document as `T` and
/// skips every other key unread.
struct OneKey<'k, T> {
    key: &'k str,
    value: PhantomData<T>,
}

impl<'de, T: serde::Deserialize<'de>> DeserializeSeed<'de> for OneKey<'_, T> {
    type Value = Option<T>;

    fn deserialize<D: serde::Deserializer<'de>>(self, d: D) -> Result<Option<T>, D::Error> {
        d.deserialize_map(self)
    }
}

impl<'de, T: serde::Deserialize<'de>> serde::de::Visitor<'de> for OneKey<'_, T> {
    type Value = Option<T>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a TOML document")
    }

    fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Option<T>, A::Error> {
        let mut out = None;
        while let Some(k) = map.next_key::<String>()? {
            if k == self.key {
                out = Some(map.next_value::<T>()?);
            } else {
                map.next_value::<serde::de::IgnoredAny>()?;
            }
        }
        Ok(out)
    }
}

/// serde's type errors say what was wrong but not where in words
/// (`invalid type: string "many", expected usize`): put the key of the
/// line in front.
fn name_the_key(e: ConfigError, text: &str) -> ConfigError {
    match e {
        ConfigError::Invalid { location, reason }
            if reason.starts_with("invalid type")
                || reason.starts_with("invalid value")
                || reason.starts_with("invalid length") =>
        {
            let key = location
                .line_col
                .and_then(|(l, _)| text.lines().nth(l - 1))
                .and_then(|line| line.split_once('='))
                .map(|(k, _)| k.trim())
                .filter(|k| {
                    !k.is_empty()
                        && k.chars()
                            .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
                });
            let reason = match key {
                Some(k) => format!("{k}: {reason}"),
                None => reason,
            };
            ConfigError::Invalid { location, reason }
        }
        e => e,
    }
}

/// Read and parse a TOML file.
pub fn load_toml<T: serde::de::DeserializeOwned>(path: &Path) -> Result<(T, String), ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let value = parse_toml(path, &text)?;
    Ok((value, text))
}

/// Byte offset of the first `key =` assignment inside the table `table` of
/// `text`: after the table's header (`[table]` or `[[table]]`) and before
/// the next one; `table` is "" for the top level, before any header, and
/// dotted for a table inside another (`speed.drag`). A key of the same name
/// in another table is not it, so an error lands on the line it is about.
pub fn find_key_in(text: &str, table: &str, key: &str) -> Option<usize> {
    let mut offset = 0;
    let mut current = String::new();
    for line in text.split_inclusive('\n') {
        if let Some(name) = header(line) {
            current = name;
        } else if current == table {
            let trimmed = line.trim_start();
            if let Some(rest) = trimmed.strip_prefix(key) {
                if rest.trim_start().starts_with('=') {
                    return Some(offset + (line.len() - trimmed.len()));
                }
            }
        }
        offset += line.len();
    }
    None
}

/// Byte offset of the header of the table `table` (dotted for a table
/// inside another), or of the first table inside it when it has no header
/// of its own (`[airframe.speed]` for `airframe`). None for the top level,
/// which has no header.
pub fn find_table(text: &str, table: &str) -> Option<usize> {
    if table.is_empty() {
        return None;
    }
    let inside = format!("{table}.");
    let mut offset = 0;
    let mut first_inside = None;
    for line in text.split_inclusive('\n') {
        if let Some(name) = header(line) {
            let at = offset + (line.len() - line.trim_start().len());
            if name == table {
                return Some(at);
            }
            if first_inside.is_none() && name.starts_with(&inside) {
                first_inside = Some(at);
            }
        }
        offset += line.len();
    }
    first_inside
}

/// Where the keys of a document, and of each table directly inside it,
/// start: the parser's own spans, so a key is found in the table it is
/// written in (under `[trigger]`, in `trigger = { .. }` or as
/// `trigger.key = ..`), never at a key of the same name in another table,
/// in a string or in a comment.
#[derive(Debug, Clone)]
pub struct KeySpans<'t> {
    text: &'t str,
    /// The top level's keys by name. None when the parser cannot give
    /// their spans (a date-time as a top-level value): then the text is
    /// searched instead, with [`find_key_in`] and [`find_table`].
    top: Option<BTreeMap<String, TopKey>>,
}

/// A top-level key: where it starts, and its own keys when it is a table.
#[derive(Debug, Clone)]
struct TopKey {
    at: usize,
    keys: BTreeMap<String, usize>,
}

impl<'t> KeySpans<'t> {
    /// The spans of `text`'s keys (a document that parses; a syntax
    /// error is [`parse_toml`]'s to report).
    pub fn of(text: &'t str) -> KeySpans<'t> {
        let top = toml::from_str::<TopKeys>(text).ok().map(|t| t.0);
        KeySpans { text, top }
    }

    /// Byte offset of the first character of `key` as written in the
    /// table `table` ("" for the top level).
    pub fn key(&self, table: &str, key: &str) -> Option<usize> {
        match &self.top {
            None => find_key_in(self.text, table, key),
            Some(top) if table.is_empty() => top.get(key).map(|k| k.at),
            Some(top) => top.get(table)?.keys.get(key).copied(),
        }
    }

    /// Byte offset of where the top-level table `table` is opened: the `[`
    /// of its header (the first header naming it, `[table]` or
    /// `[table.inner]`), else its key (`table = { .. }`, `table.key = ..`).
    /// None for the top level, which has no header.
    pub fn table(&self, table: &str) -> Option<usize> {
        if table.is_empty() {
            return None;
        }
        match &self.top {
            None => find_table(self.text, table).or_else(|| find_key_in(self.text, "", table)),
            Some(top) => top.get(table).map(|k| opening(self.text, k.at)),
        }
    }
}

/// The `[` (or `[[`) of the header whose first name starts at `at`, or
/// `at` itself when the key there is not in a header.
fn opening(text: &str, at: usize) -> usize {
    let before = text.get(..at).unwrap_or_default().trim_end_matches([' ', '\t']);
    match before.strip_suffix('[') {
        Some(b) => b.strip_suffix('[').unwrap_or(b).len(),
        None => at,
    }
}

/// A document's top-level keys with their spans (what [`KeySpans`] keeps).
struct TopKeys(BTreeMap<String, TopKey>);

impl<'de> serde::Deserialize<'de> for TopKeys {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<TopKeys, D::Error> {
        struct Top;
        impl<'de> Visitor<'de> for Top {
            type Value = TopKeys;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a TOML document")
            }

            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<TopKeys, A::Error> {
                let mut out = BTreeMap::new();
                while let Some(key) = map.next_key::<Spanned<String>>()? {
                    let at = key.span().start;
                    let OwnKeys(keys) = map.next_value()?;
                    out.insert(key.into_inner(), TopKey { at, keys });
                }
                Ok(TopKeys(out))
            }
        }
        d.deserialize_map(Top)
    }
}

/// A value's own keys and where each starts: a table's, none for any
/// other value (their values are passed over unread).
#[derive(Default)]
struct OwnKeys(BTreeMap<String, usize>);

impl<'de> serde::Deserialize<'de> for OwnKeys {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<OwnKeys, D::Error> {
        d.deserialize_any(OwnKeysVisitor)
    }
}

struct OwnKeysVisitor;

impl<'de> Visitor<'de> for OwnKeysVisitor {
    type Value = OwnKeys;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a TOML value")
    }

    fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<OwnKeys, A::Error> {
        let mut keys = BTreeMap::new();
        while let Some(key) = map.next_key::<Spanned<String>>()? {
            map.next_value::<IgnoredAny>()?;
            let at = key.span().start;
            keys.insert(key.into_inner(), at);
        }
        Ok(OwnKeys(keys))
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<OwnKeys, A::Error> {
        while seq.next_element::<IgnoredAny>()?.is_some() {}
        Ok(OwnKeys::default())
    }

    fn visit_bool<E: serde::de::Error>(self, _: bool) -> Result<OwnKeys, E> {
        Ok(OwnKeys::default())
    }

    fn visit_i64<E: serde::de::Error>(self, _: i64) -> Result<OwnKeys, E> {
        Ok(OwnKeys::default())
    }

    fn visit_u64<E: serde::de::Error>(self, _: u64) -> Result<OwnKeys, E> {
        Ok(OwnKeys::default())
    }

    fn visit_f64<E: serde::de::Error>(self, _: f64) -> Result<OwnKeys, E> {
        Ok(OwnKeys::default())
    }

    fn visit_str<E: serde::de::Error>(self, _: &str) -> Result<OwnKeys, E> {
        Ok(OwnKeys::default())
    }
}

/// The table a header line opens (`[a.b]` and `[[a.b]]` give "a.b"), or
/// None when the line is no header. A line of a multi-line array that
/// starts with `[` is told apart by what follows its closing bracket.
fn header(line: &str) -> Option<String> {
    let t = line.trim();
    let (inner, close) = match t.strip_prefix("[[") {
        Some(r) => (r, "]]"),
        None => (t.strip_prefix('[')?, "]"),
    };
    let end = inner.find(close)?;
    let after = inner[end + close.len()..].trim_start();
    if !(after.is_empty() || after.starts_with('#')) {
        return None;
    }
    let parts: Vec<&str> = inner[..end]
        .split('.')
        .map(|p| p.trim().trim_matches('"'))
        .collect();
    Some(parts.join("."))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_col_counts_from_one() {
        let t = "a = 1\nbb = 2\n";
        assert_eq!(line_col(t, 0), (1, 1));
        assert_eq!(line_col(t, 6), (2, 1));
        assert_eq!(line_col(t, 9), (2, 4));
    }

    #[test]
    fn find_key_in_finds_assignment_not_prefix() {
        let t = "mass_kg_x = 3\n  mass_kg = 2\n";
        assert_eq!(find_key_in(t, "", "mass_kg").map(|o| line_col(t, o).0), Some(2));
    }

    #[test]
    fn find_key_in_looks_only_inside_its_table() {
        let t = "output = 1\n[a]\noutput = 2\n[[a.b]] # list\noutput = 3\nx = [\n  [1, 2],\n]\n[c]\n";
        let line = |table: &str, key: &str| find_key_in(t, table, key).map(|o| line_col(t, o).0);
        assert_eq!(line("", "output"), Some(1));
        assert_eq!(line("a", "output"), Some(3));
        assert_eq!(line("a.b", "output"), Some(5));
        assert_eq!(line("c", "output"), None);
        let table = |name: &str| find_table(t, name).map(|o| line_col(t, o));
        assert_eq!(table("a.b"), Some((4, 1)));
        assert_eq!(table("c"), Some((9, 1)));
        assert_eq!(table(""), None);
        let t = "[x.y]\nk = 1\n";
        assert_eq!(find_table(t, "x"), Some(0));
    }

    #[test]
    fn key_spans_find_a_key_only_where_it_is_written() {
        let t = concat!(
            "top = 1\nd = { k = 5 }\n[a]\nk = 1\n[a.b]\nk = 2\n",
            "[ c ]\n  k = 3\n[e]\ns = \"\"\"\nk = 4\n\"\"\"\n",
        );
        let s = KeySpans::of(t);
        let at = |o: Option<usize>| o.map(|o| line_col(t, o));
        assert_eq!(at(s.key("", "top")), Some((1, 1)));
        assert_eq!(at(s.key("d", "k")), Some((2, 7)));
        assert_eq!(at(s.key("a", "k")), Some((4, 1)));
        assert_eq!(at(s.key("c", "k")), Some((8, 3)));
        // Inside a string it is no key; the text search is fooled.
        assert_eq!(s.key("e", "k"), None);
        assert_eq!(at(find_key_in(t, "e", "k")), Some((11, 1)));
        assert_eq!(at(s.table("a")), Some((3, 1)));
        assert_eq!(at(s.table("c")), Some((7, 1)));
        assert_eq!(at(s.table("d")), Some((2, 1)));
        assert_eq!(s.table(""), None);
        assert_eq!(s.table("z"), None);
        // A table opened only by a table inside it: that header.
        let t = "[x.y]\nk = 1\n";
        assert_eq!(KeySpans::of(t).table("x"), Some(0));
    }

    #[derive(Debug, serde::Deserialize)]
    #[serde(deny_unknown_fields)]
    #[allow(dead_code)]
    struct Inner {
        n: u8,
    }

    #[test]
    fn each_table_reports_its_own_error_at_its_line() {
        let t = "[a]\nn = 300\n[b]\nm = 1\n[c]\nn = 2\n";
        let p = Path::new("t.toml");
        let a = parse_table::<Inner>(p, t, "a").unwrap_err();
        assert!(a.to_string().starts_with("t.toml:2:"), "{a}");
        assert!(a.to_string().contains("n: invalid value"), "{a}");
        let b = parse_table::<Inner>(p, t, "b").unwrap_err();
        assert!(b.to_string().starts_with("t.toml:4:"), "{b}");
        assert!(b.to_string().contains("unknown field `m`"), "{b}");
        assert_eq!(parse_table::<Inner>(p, t, "c").unwrap().map(|i| i.n), Some(2));
        assert!(parse_table::<Inner>(p, t, "d").unwrap().is_none());
        assert_eq!(
            unknown_key("z", &["a", "b", "c"]),
            "unknown field `z`, expected one of `a`, `b`, `c`"
        );
    }
}
