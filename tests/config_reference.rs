//! The configuration reference (`docs/src/config-reference.md`) and the
//! parsers agree: every table and key the parsers accept is documented and
//! every documented key is accepted, and a key set to its documented
//! default gives the same configuration as the key left out.
//!
//! The accepted keys come from the parsers themselves, not from a list
//! kept beside them: both refuse unknown keys (`deny_unknown_fields`), and
//! their error for an unknown key names every key the table accepts
//! ("unknown field `x`, expected one of `a`, `b`"). So the test follows
//! the parser through any change of its types.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use windhover::airframe::Airframe;
use windhover::config::DaemonConfig;

/// One documented key: its part ("daemon" or "airframe"), its table
/// (as the heading names it: "link", "speed.drag", "motors[]", "" for the
/// airframe's top level), its own name, its default (None: `-`) and its
/// "allowed" cell.
#[derive(Debug, Clone)]
struct Doc {
    part: &'static str,
    table: String,
    key: String,
    default: Option<String>,
    allowed: String,
}

/// The reference's rows, and its tables per part (from the headings:
/// a table may have no rows).
fn reference() -> (Vec<Doc>, BTreeSet<(&'static str, String)>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("docs/src/config-reference.md");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut part = "";
    let mut out = Vec::new();
    let mut headings = BTreeSet::new();
    for line in text.lines() {
        if line == "# The daemon config" {
            part = "daemon";
        } else if line == "# The airframe file" {
            part = "airframe";
        } else if let Some(h) = line.strip_prefix("## ") {
            let table = if h == "(top level)" {
                String::new()
            } else if let Some(a) = h.strip_prefix("[[").and_then(|h| h.strip_suffix("]]")) {
                format!("{a}[]")
            } else {
                h.trim_start_matches('[').trim_end_matches(']').to_string()
            };
            headings.insert((part, table));
        } else if let Some(row) = line.strip_prefix("| `") {
            // | key | type | unit | default | allowed | meaning |
            let cells: Vec<&str> = line.split('|').map(str::trim).collect();
            let path = row.split('`').next().unwrap().to_string();
            assert!(cells.len() >= 7, "{line}");
            let default = cells[4];
            let default = if default == "-" {
                None
            } else {
                Some(default.trim_matches('`').to_string())
            };
            let (table, key) = match path.rsplit_once('.') {
                Some((t, k)) => (t.to_string(), k.to_string()),
                None => (String::new(), path.clone()),
            };
            out.push(Doc {
                part,
                table,
                key,
                default,
                allowed: cells[5].to_string(),
            });
        }
    }
    assert!(
        out.len() > 60,
        "the reference's rows were not found: {}",
        out.len()
    );
    for d in &out {
        assert!(
            headings.contains(&(d.part, d.table.clone())),
            "{} {}.{} is not under its table's heading",
            d.part,
            d.table,
            d.key
        );
    }
    (out, headings)
}

/// The keys an "unknown field" error says the table accepts.
fn expected_keys(error: &str) -> Option<BTreeSet<String>> {
    let list = error.split("expected one of ").nth(1)?;
    Some(
        list.split(',')
            .map(|k| k.trim().trim_matches('`').to_string())
            .filter(|k| !k.is_empty())
            .collect(),
    )
}

/// A minimal airframe that loads: its top level, and its drag.
const AIRFRAME_TOP: &str = "mass_kg = 2.0\nmotors = \"quad-x-ardupilot\"";
const AIRFRAME_DRAG: &str = "cd_area_m2 = 0.05";
const AIRFRAME: &str = "mass_kg = 2.0\nmotors = \"quad-x-ardupilot\"\n[speed.drag]\ncd_area_m2 = 0.05\n";

/// A config built table by table.
#[derive(Clone, Default)]
struct Toml {
    root: Vec<String>,
    tables: BTreeMap<String, Vec<String>>,
}

impl Toml {
    fn daemon() -> Toml {
        let mut t = Toml::default();
        t.set("link", "address = \"udpin:127.0.0.1:14550\"");
        t.set("airframe", "file = \"airframe.toml\"");
        t
    }

    fn airframe() -> Toml {
        let mut t = Toml {
            root: AIRFRAME_TOP.lines().map(str::to_string).collect(),
            tables: BTreeMap::new(),
        };
        t.set("speed.drag", AIRFRAME_DRAG);
        t
    }

    fn set(&mut self, table: &str, line: &str) {
        if table.is_empty() {
            self.root.push(line.to_string());
        } else {
            self.tables
                .entry(table.to_string())
                .or_default()
                .push(line.to_string());
        }
    }

    fn text(&self) -> String {
        let mut s = self.root.join("\n") + "\n";
        for (t, lines) in &self.tables {
            match t.strip_suffix("[]") {
                Some(array) => s.push_str(&format!("[[{array}]]\n")),
                None => s.push_str(&format!("[{t}]\n")),
            }
            s.push_str(&lines.join("\n"));
            s.push('\n');
        }
        s
    }
}

fn load_daemon(t: &Toml) -> Result<DaemonConfig, String> {
    DaemonConfig::from_text(
        Path::new("windhover.toml"),
        &t.text(),
        Path::new("."),
        Some(AIRFRAME),
    )
    .map_err(|e| e.to_string())
}

fn load_airframe(t: &Toml) -> Result<Airframe, String> {
    Airframe::from_str(Path::new("airframe.toml"), &t.text()).map_err(|e| e.to_string())
}

fn load(part: &str, t: &Toml) -> Result<String, String> {
    match part {
        "daemon" => load_daemon(t).map(|c| format!("{c:?}")),
        _ => load_airframe(t).map(|a| format!("{a:?}")),
    }
}

fn base(part: &str) -> Toml {
    match part {
        "daemon" => Toml::daemon(),
        _ => Toml::airframe(),
    }
}

/// What a table must hold besides the probe for the parser to reach it.
fn context(part: &str, table: &str, t: &mut Toml) {
    match (part, table) {
        ("airframe", "motors[]") => {
            t.root.retain(|l| !l.starts_with("motors"));
            t.set("motors[]", "number = 1");
            t.set("motors[]", "azimuth_deg = 45.0");
        }
        ("airframe", "speed.drag.harmonics[]") => t.set("speed.drag.harmonics[]", "order = 2"),
        ("airframe", "speed.drag.side_harmonics[]") => t.set("speed.drag.side_harmonics[]", "order = 2"),
        _ => {}
    }
}

/// The keys the parser accepts in `table` (None: it names none).
fn accepted(part: &str, table: &str) -> Option<BTreeSet<String>> {
    let mut t = base(part);
    context(part, table, &mut t);
    if table.is_empty() {
        t.root.insert(0, "zz_probe = 1".into());
    } else {
        t.set(table, "zz_probe = 1");
    }
    let err = load(part, &t).expect_err("an unknown key is refused");
    // An untagged form (`motors`: a preset name or a list) refuses the
    // whole value without naming keys.
    if !err.contains("zz_probe") {
        assert!(err.contains("untagged"), "{part} {table}: {err}");
        return None;
    }
    expected_keys(&err)
}

#[test]
fn every_table_and_key_the_parsers_accept_is_documented_and_no_other() {
    let (docs, headings) = reference();
    let mut problems = Vec::new();
    for part in ["daemon", "airframe"] {
        let of: Vec<&Doc> = docs.iter().filter(|d| d.part == part).collect();
        let tables: BTreeSet<String> = headings
            .iter()
            .filter(|(p, _)| *p == part)
            .map(|(_, t)| t.clone())
            .collect();
        if part == "daemon" {
            // The daemon's tables, as the parser names them at the root.
            let mut t = Toml::daemon();
            t.set("zz_probe", "");
            let err = load_daemon(&t).unwrap_err();
            let roots = expected_keys(&err).unwrap_or_else(|| panic!("{err}"));
            let documented: BTreeSet<String> = tables.iter().map(|t| t.to_string()).collect();
            if roots != documented {
                problems.push(format!(
                    "daemon tables: parser {roots:?}, reference {documented:?}"
                ));
            }
        }
        for table in &tables {
            if part == "daemon" && table == "airframe" {
                // `[airframe]` holds `file` or the airframe's own keys inline.
                let documented: BTreeSet<String> = of
                    .iter()
                    .filter(|d| d.table == "airframe")
                    .map(|d| d.key.clone())
                    .collect();
                let mut t = Toml::daemon();
                t.set("airframe", "zz_probe = 1");
                let err = load_daemon(&t).unwrap_err();
                if documented != BTreeSet::from(["file".to_string()])
                    || !err.contains("has `file` and other keys")
                {
                    problems.push(format!("daemon [airframe]: {documented:?}; {err}"));
                }
                let mut inline = Toml::default();
                inline.set("link", "address = \"udpin:127.0.0.1:14550\"");
                for l in AIRFRAME_TOP.lines().chain(["zz_probe = 1"]) {
                    inline.set("airframe", l);
                }
                let err = load_daemon(&inline).unwrap_err();
                let top = accepted("airframe", "");
                if expected_keys(&err) != top {
                    problems.push(format!(
                        "daemon [airframe] inline: {err}, the airframe's top level {top:?}"
                    ));
                }
                continue;
            }
            // Documented: the keys of this table, and the tables directly inside it.
            let mut documented: BTreeSet<String> = of
                .iter()
                .filter(|d| &d.table == table)
                .map(|d| d.key.clone())
                .collect();
            for t in &tables {
                let inner = t.trim_end_matches("[]");
                let parent = inner.rsplit_once('.').map_or("", |(p, _)| p);
                if parent == table.as_str() && !inner.is_empty() && inner != table {
                    documented.insert(inner.rsplit('.').next().unwrap().to_string());
                }
            }
            match accepted(part, table) {
                Some(parser) if parser != documented => problems.push(format!(
                    "{part} [{table}]: only the parser: {:?}; only the reference: {:?}",
                    parser.difference(&documented).collect::<Vec<_>>(),
                    documented.difference(&parser).collect::<Vec<_>>()
                )),
                Some(_) => {}
                None => {
                    // A table the parser reads as a whole: its documented
                    // keys (the context holds them all) must load, and so
                    // must each at its default.
                    let mut t = base(part);
                    context(part, table, &mut t);
                    let keys: BTreeSet<String> = t
                        .tables
                        .get(table.as_str())
                        .into_iter()
                        .flatten()
                        .map(|l| l.split(" = ").next().unwrap_or_default().to_string())
                        .collect();
                    if keys != documented {
                        problems.push(format!(
                            "{part} [{table}]: reference {documented:?}, tested {keys:?}"
                        ));
                    }
                    // Read past its keys: a refusal, if any, is of the values
                    // (one motor is too few), not of a key.
                    match load(part, &t) {
                        Err(e) if e.contains("unknown field") || e.contains("untagged") => {
                            problems.push(format!("{part} [{table}]: {e}"))
                        }
                        _ => {}
                    }
                    for d in of.iter().filter(|d| &d.table == table) {
                        let mut t = base(part);
                        if let Some(v) = &d.default {
                            t.set(table, &format!("{} = {v}", d.key));
                            if let Err(e) = load(part, &t) {
                                problems.push(format!("{part} {table}.{}: {e}", d.key));
                            }
                        }
                    }
                }
            }
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

/// A key allowed "only with `other`" is set with that other key, in both
/// the config with the default and the one without.
fn companion(d: &Doc) -> Option<(&'static str, &'static str)> {
    let with = d.allowed.split("only with `").nth(1)?.split('`').next()?;
    match with {
        "rc_channel" => Some(("trigger", "rc_channel = 8")),
        "adapt_speeds = true" => Some(("calibration", "adapt_speeds = true")),
        "bcoef_kg_m2" => Some(("speed.drag", "bcoef_kg_m2 = 40.0")),
        _ => None,
    }
}

#[test]
fn a_key_at_its_documented_default_is_the_key_left_out() {
    let mut problems = Vec::new();
    let mut checked = 0;
    for d in reference().0 {
        let Some(default) = &d.default else { continue };
        if d.table.ends_with("[]") {
            // Elements of arrays of tables: checked with a whole element below.
            continue;
        }
        let mut without = base(d.part);
        context(d.part, &d.table, &mut without);
        if let Some((table, line)) = companion(&d) {
            without.set(table, line);
        }
        let mut with = without.clone();
        with.set(&d.table, &format!("{} = {default}", d.key));
        match (load(d.part, &without), load(d.part, &with)) {
            (Ok(a), Ok(b)) if a == b => checked += 1,
            (Ok(_), Ok(_)) => problems.push(format!(
                "{} {}.{} = {default}: not what the key left out gives",
                d.part, d.table, d.key
            )),
            (a, b) => problems.push(format!(
                "{} {}.{} = {default}: {:?} / {:?}",
                d.part,
                d.table,
                d.key,
                a.err(),
                b.err()
            )),
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    assert!(checked > 40, "only {checked} defaults checked");
    // A harmonic's cos and sin default to 0.
    let mut a = Toml::airframe();
    a.set("speed.drag.harmonics[]", "order = 2");
    let mut b = a.clone();
    b.set("speed.drag.harmonics[]", "cos = 0.0");
    b.set("speed.drag.harmonics[]", "sin = 0.0");
    assert_eq!(load("airframe", &a).unwrap(), load("airframe", &b).unwrap());
}
