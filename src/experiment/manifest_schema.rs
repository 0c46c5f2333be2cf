//! The manifest's shape, checked before its typed reading: every unknown key, missing
//! required key and value of the wrong kind, each with its line, all at once. The typed
//! reading (serde) stops at the first of them, and a user fixing a manifest one error a run
//! at a time is the slowest way to learn its format.
//!
//! The document is read (by `toml_edit`) into [`Node`]s that keep each key's and value's
//! place in the text;
//! [`problems`] walks them against the schema in [`TABLES`].

use std::ops::Range;
use toml_edit::{ImDocument, Item, Value};

/// A TOML value with the places of its keys and values.
enum Node {
    Table(Vec<Entry>),
    Array(Vec<Spanned>),
    Text,
    Number,
    Other,
}

/// A key, where it is, and its value.
struct Entry {
    key: String,
    key_span: Range<usize>,
    value: Spanned,
}

/// A node and where it is in the text: its own place, or where it has none (a table only
/// implied by a dotted header such as `[camera.hints]`) the place of what holds it.
struct Spanned {
    node: Node,
    span: Range<usize>,
}

/// The document read with the place of every key: `toml_edit` keeps them where serde's
/// spans cannot follow a dotted table header (asking for one failed the whole reading,
/// which left every shape check of such a manifest undone).
fn read(text: &str) -> Option<Spanned> {
    let doc = ImDocument::parse(text).ok()?;
    Some(table(doc.as_table(), 0..0))
}

fn table(t: &toml_edit::Table, outer: Range<usize>) -> Spanned {
    let span = t.span().unwrap_or(outer);
    let entries = t
        .iter()
        .map(|(k, item)| {
            let key_span = t.key(k).and_then(|k| k.span()).unwrap_or(span.clone());
            Entry {
                key: k.to_string(),
                value: from_item(item, key_span.clone()),
                key_span,
            }
        })
        .collect();
    Spanned {
        node: Node::Table(entries),
        span,
    }
}

fn from_item(item: &Item, outer: Range<usize>) -> Spanned {
    match item {
        Item::Table(t) => table(t, outer),
        Item::ArrayOfTables(a) => {
            let span = a.span().unwrap_or(outer);
            Spanned {
                node: Node::Array(a.iter().map(|t| table(t, span.clone())).collect()),
                span,
            }
        }
        Item::Value(v) => from_value(v, outer),
        Item::None => Spanned {
            node: Node::Other,
            span: outer,
        },
    }
}

fn from_value(v: &Value, outer: Range<usize>) -> Spanned {
    let span = v.span().unwrap_or(outer);
    let node = match v {
        Value::String(_) => Node::Text,
        Value::Integer(_) | Value::Float(_) => Node::Number,
        Value::Array(a) => Node::Array(a.iter().map(|x| from_value(x, span.clone())).collect()),
        Value::InlineTable(t) => Node::Table(
            t.iter()
                .map(|(k, x)| {
                    let key_span = t.key(k).and_then(|k| k.span()).unwrap_or(span.clone());
                    Entry {
                        key: k.to_string(),
                        value: from_value(x, key_span.clone()),
                        key_span,
                    }
                })
                .collect(),
        ),
        _ => Node::Other,
    };
    Spanned { node, span }
}

/// What a key must hold.
#[derive(Clone, Copy, PartialEq)]
enum Kind {
    Number,
    Text,
    /// A table of this schema.
    Table(&'static Schema),
    /// An array of tables of this schema.
    Tables(&'static Schema),
    /// Anything: checked by the typed reading (hint values, say).
    Any,
}

#[derive(PartialEq)]
struct Schema {
    name: &'static str,
    /// (key, kind, required)
    keys: &'static [(&'static str, Kind, bool)],
}

const HINTS: Schema = Schema {
    name: "hints",
    keys: &[
        ("roi_px", Kind::Any, false),
        ("root_px", Kind::Any, false),
        ("axis", Kind::Any, false),
        ("polarity", Kind::Any, false),
        ("frames", Kind::Any, false),
        ("gravity", Kind::Any, false),
        ("rest_frames", Kind::Any, false),
        ("free_end", Kind::Any, false),
    ],
};

const RUN: Schema = Schema {
    name: "run",
    keys: &[
        ("id", Kind::Text, false),
        ("footage", Kind::Text, true),
        ("f_hz", Kind::Number, true),
        ("sweep", Kind::Text, false),
        ("order", Kind::Number, false),
        ("hints", Kind::Table(&HINTS), false),
    ],
};

const LEVEL: Schema = Schema {
    name: "[[levels]]",
    keys: &[
        ("name", Kind::Text, true),
        ("base_rms_g", Kind::Number, true),
        ("hints", Kind::Table(&HINTS), false),
        ("runs", Kind::Tables(&RUN), false),
    ],
};

const BEAM: Schema = Schema {
    name: "[beam]",
    keys: &[
        ("length_mm", Kind::Number, true),
        ("thickness_mm", Kind::Number, true),
        ("width_mm", Kind::Number, true),
        ("youngs_modulus_gpa", Kind::Number, true),
        ("density_kg_m3", Kind::Number, true),
        ("orientation", Kind::Text, false),
        ("natural_frequency_hz", Kind::Number, false),
    ],
};

const CAMERA: Schema = Schema {
    name: "[camera]",
    keys: &[
        ("fps", Kind::Number, false),
        ("mm_per_px", Kind::Number, false),
        ("hints", Kind::Table(&HINTS), false),
    ],
};

const RING_DOWN: Schema = Schema {
    name: "[ring_down]",
    keys: &[
        ("footage", Kind::Text, true),
        ("hints", Kind::Table(&HINTS), false),
    ],
};

const ENVIRONMENT: Schema = Schema {
    name: "[environment]",
    keys: &[
        ("vacuum", Kind::Any, false),
        ("air_density_kg_m3", Kind::Number, false),
        ("drag_cd", Kind::Number, false),
    ],
};

const TABLES: Schema = Schema {
    name: "the manifest",
    keys: &[
        ("beam", Kind::Table(&BEAM), false),
        ("camera", Kind::Table(&CAMERA), false),
        ("levels", Kind::Tables(&LEVEL), false),
        ("ring_down", Kind::Table(&RING_DOWN), false),
        ("environment", Kind::Table(&ENVIRONMENT), false),
    ],
};

/// Every problem of the manifest's shape, each as `line N: ...`; empty where the typed
/// reading can take over (a syntax error is left to it, which names its place).
pub fn problems(text: &str) -> Vec<String> {
    let Some(doc) = read(text) else {
        return Vec::new();
    };
    let mut out = Vec::new();
    check(text, &doc, &TABLES, &mut out);
    out
}

fn line(text: &str, span: Range<usize>) -> usize {
    super::manifest::line_of(text, span)
}

fn check(text: &str, node: &Spanned, schema: &Schema, out: &mut Vec<String>) {
    let Node::Table(entries) = &node.node else {
        return;
    };
    let at = line(text, node.span.clone());
    for Entry {
        key,
        key_span,
        value,
    } in entries
    {
        let k = key.as_str();
        let here = line(text, key_span.clone());
        let Some(&(_, kind, _)) = schema.keys.iter().find(|(name, _, _)| *name == k) else {
            let known: Vec<&str> = schema.keys.iter().map(|(n, _, _)| *n).collect();
            out.push(format!(
                "line {here}: {}: unknown key `{k}` (known: {})",
                schema.name,
                known.join(", ")
            ));
            continue;
        };
        let wrong = |what: &str, out: &mut Vec<String>| {
            out.push(format!("line {here}: {}.{k}: must be {what}", schema.name));
        };
        match (kind, &value.node) {
            (Kind::Any, _) | (Kind::Number, Node::Number) | (Kind::Text, Node::Text) => {}
            (Kind::Number, _) => wrong("a number", out),
            (Kind::Text, _) => wrong("a string in quotes", out),
            (Kind::Table(s), Node::Table(_)) => check(text, value, s, out),
            (Kind::Table(_), _) => wrong("a table", out),
            (Kind::Tables(s), Node::Array(items)) => {
                for item in items {
                    match &item.node {
                        Node::Table(_) => check(text, item, s, out),
                        _ => out.push(format!(
                            "line {}: {}.{k}: each entry must be a table",
                            line(text, item.span.clone()),
                            schema.name
                        )),
                    }
                }
            }
            (Kind::Tables(_), _) => wrong("an array of tables", out),
        }
    }
    let missing: Vec<&str> = schema
        .keys
        .iter()
        .filter(|(name, _, required)| *required && !entries.iter().any(|e| e.key == *name))
        .map(|(name, _, _)| *name)
        .collect();
    if !missing.is_empty() {
        out.push(format!(
            "line {at}: {} lacks {} (a {} gives every one of {})",
            schema.name,
            missing.join(", "),
            schema.name,
            schema
                .keys
                .iter()
                .filter(|(_, _, r)| *r)
                .map(|(n, _, _)| *n)
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A dotted table header once made the whole shape check give up silently.
    #[test]
    fn a_dotted_table_header_keeps_the_shape_checks() {
        let text = "[camera.hints]\naxis = \"up\"\n\n[[levels]]\nname = \"0.2g\"\nbase_rms_g = 0.2\ncolour = 1\n";
        let p = problems(text);
        assert!(
            p.iter()
                .any(|m| m.starts_with("line 7: [[levels]]: unknown key `colour`")),
            "{p:#?}"
        );
    }

    #[test]
    fn every_shape_problem_is_found_at_once_with_its_line() {
        let text = "[beam]\nlength_mm = 60\nthickness_mm = 0.1\n\n[camera]\nfps = \"fast\"\nfrobnicate = 3\n\n[[levels]]\nname = \"0.2g\"\nruns = [ { footage = \"a.mraw\", f_hz = 9, colour = \"red\" }, 7 ]\n";
        let p = problems(text);
        let want = [
            "line 1: [beam] lacks width_mm, youngs_modulus_gpa, density_kg_m3",
            "line 6: [camera].fps: must be a number",
            "line 7: [camera]: unknown key `frobnicate`",
            "line 11: run: unknown key `colour`",
            "line 11: [[levels]].runs: each entry must be a table",
            "[[levels]] lacks base_rms_g",
        ];
        for w in want {
            assert!(
                p.iter().any(|m| m.starts_with(w) || m.contains(w)),
                "{w}: {p:#?}"
            );
        }
        assert_eq!(p.len(), want.len(), "{p:#?}");
    }

    #[test]
    fn a_well_formed_manifest_has_no_shape_problems() {
        let text = "[camera]\nfps = 1600\nhints = { axis = \"up\" }\n[[levels]]\nname = \"0.2g\"\nbase_rms_g = 0.2\nruns = [ { footage = \"a.mraw\", f_hz = 9.0, sweep = \"up\", order = 1, hints = { roi_px = [0, 0, 4, 4] } } ]\n";
        assert!(problems(text).is_empty(), "{:?}", problems(text));
    }
}
