//! Scenario errors that name the origin, the line and column, and the key.

use std::fmt;

use toml::de::{DeTable, DeValue};

/// A scenario that could not be read, parsed or validated.
#[derive(Debug, Clone, PartialEq)]
pub struct ScenarioError {
    /// File path, built-in name, or `--set …`.
    pub origin: String,
    /// 1-based line in the file, when the key is in the file.
    pub line: Option<usize>,
    /// 1-based column.
    pub column: Option<usize>,
    /// Dotted key, when known.
    pub key: Option<String>,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}", self.origin)?;
        if let (Some(l), Some(c)) = (self.line, self.column) {
            write!(f, ":{l}:{c}")?;
        }
        write!(f, ": ")?;
        if let Some(k) = &self.key {
            write!(f, "`{k}` ")?;
        }
        write!(f, "{}", self.message)
    }
}

impl std::error::Error for ScenarioError {}

/// 1-based line and column of a byte offset.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = &text[..offset];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

/// Find the dotted key whose key or value span contains `offset` (the deepest such key).
fn key_at(text: &str, offset: usize) -> Option<String> {
    let root = DeTable::parse(text).ok()?;
    fn walk(t: &DeTable<'_>, prefix: &str, offset: usize) -> Option<String> {
        for (k, v) in t.iter() {
            let name = if prefix.is_empty() {
                k.get_ref().to_string()
            } else {
                format!("{prefix}.{}", k.get_ref())
            };
            // Parent table spans do not always cover their children: search every child.
            let deeper = match v.get_ref() {
                DeValue::Table(t) => walk(t, &name, offset),
                DeValue::Array(a) => {
                    a.iter()
                        .enumerate()
                        .find_map(|(i, item)| match item.get_ref() {
                            DeValue::Table(t) => walk(t, &format!("{name}.{i}"), offset),
                            _ => None,
                        })
                }
                _ => None,
            };
            if deeper.is_some() {
                return deeper;
            }
            let (span, kspan) = (v.span(), k.span());
            if (span.start <= offset && offset < span.end)
                || (kspan.start <= offset && offset < kspan.end)
            {
                return Some(name);
            }
        }
        None
    }
    walk(root.get_ref(), "", offset)
}

/// Values of the right shape for every key that holds a fixed-size array or a table, to
/// swap in while looking for the culprit of an error without a span.
const DONOR: &str = r#"
[world]
bounds_min = [0.0, 0.0, 0.0]
bounds_max = [10.0, 10.0, 10.0]
[world.random_forest]
map_min = [0.0, 0.0, 0.0]
map_max = [10.0, 10.0, 10.0]
semi_axis_range = [0.5, 3.0]
radius_range = [0.5, 3.0]
[mission]
start = [1.0, 1.0, 1.0]
goal = [2.0, 2.0, 2.0]
waypoints = []
[vehicle]
inertia = [1.0, 1.0, 1.0]
moment_max = [1.0, 1.0, 1.0]
[trajectory]
center = [1.0, 1.0, 1.0]
durations = [1.0]
[sim]
wind = [0.0, 0.0, 0.0]
gust = [0.0, 0.0, 0.0]
[[obstacles]]
shape = "box"
center = [1.0, 1.0, 1.0]
half_extents = [1.0, 1.0, 1.0]
semi_axes = [1.0, 1.0, 1.0]
"#;

/// Append to `out` the dotted key (`prefix.key`, list items by index when they are tables,
/// as `--set` names them) of every leaf of `v`, in file order.
pub fn leaf_keys(v: &toml::Value, prefix: &str, out: &mut Vec<String>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let p = if prefix.is_empty() {
                    k.clone()
                } else {
                    format!("{prefix}.{k}")
                };
                leaf_keys(v, &p, out);
            }
        }
        toml::Value::Array(a) if a.iter().any(|x| x.is_table()) => {
            for (i, v) in a.iter().enumerate() {
                leaf_keys(v, &format!("{prefix}.{i}"), out);
            }
        }
        _ => out.push(prefix.to_string()),
    }
}

/// The dotted key of the value that causes deserialisation error `message` (which has no
/// span): the first leaf (file order) that, replaced by a value of the right shape (or
/// removed, when there is none), makes the tree stop failing with that message.
fn culprit_key(table: &toml::Table, message: &str) -> Option<String> {
    /// The value at `parts`, mutably.
    fn at<'a>(v: &'a mut toml::Value, parts: &[&str]) -> Option<&'a mut toml::Value> {
        let Some((first, rest)) = parts.split_first() else {
            return Some(v);
        };
        let child = match v {
            toml::Value::Table(t) => t.get_mut(*first)?,
            toml::Value::Array(a) => a.get_mut(first.parse::<usize>().ok()?)?,
            _ => return None,
        };
        at(child, rest)
    }
    let donor = toml::Value::Table(toml::from_str(DONOR).ok()?);
    let root = toml::Value::Table(table.clone());
    let mut keys = Vec::new();
    leaf_keys(&root, "", &mut keys);
    // Bounded: a scenario has tens of keys, and this runs only on the error path.
    keys.into_iter().take(2000).find(|key| {
        let parts: Vec<&str> = key.split('.').collect();
        // List items take the donor's first item.
        let donor_parts: Vec<&str> = parts
            .iter()
            .map(|p| if p.parse::<usize>().is_ok() { "0" } else { p })
            .collect();
        let mut d = donor.clone();
        let replacement = at(&mut d, &donor_parts).cloned();
        let mut t = root.clone();
        match (replacement, parts.split_last()) {
            (Some(r), _) => {
                if let Some(slot) = at(&mut t, &parts) {
                    *slot = r;
                }
            }
            (None, Some((last, parent))) => {
                if let Some(toml::Value::Table(p)) = at(&mut t, parent) {
                    p.remove(*last);
                }
            }
            (None, None) => return false,
        }
        match t.try_into::<super::Scenario>() {
            Ok(_) => true,
            Err(e) => {
                let m = e.message().trim();
                m != message && !m.starts_with("missing field")
            }
        }
    })
}

/// Span of the value at a dotted key (array items by index).
fn span_of(text: &str, key: &str) -> Option<std::ops::Range<usize>> {
    let root = DeTable::parse(text).ok()?;
    let mut parts = key.split('.');
    let mut table: &DeTable<'_> = root.get_ref();
    let mut span = None;
    while let Some(p) = parts.next() {
        let (_, v) = table.iter().find(|(k, _)| k.get_ref() == p)?;
        span = Some(v.span());
        match v.get_ref() {
            DeValue::Table(t) => table = t,
            DeValue::Array(a) => {
                let Some(idx) = parts.next() else { break };
                let item = a.get(idx.parse::<usize>().ok()?)?;
                span = Some(item.span());
                match item.get_ref() {
                    DeValue::Table(t) => table = t,
                    _ => break,
                }
            }
            _ => break,
        }
    }
    span
}

impl ScenarioError {
    /// An error with no position.
    pub fn plain(origin: &str, message: impl Into<String>) -> Self {
        Self {
            origin: origin.into(),
            line: None,
            column: None,
            key: None,
            message: message.into(),
        }
    }

    pub(crate) fn io(origin: &str, e: &std::io::Error) -> Self {
        Self::plain(origin, format!("cannot read the file: {e}"))
    }

    /// A TOML syntax or type error while parsing the text.
    pub(crate) fn from_toml(origin: &str, text: &str, e: &toml::de::Error) -> Self {
        let (line, column, key) = match e.span() {
            Some(s) => {
                let (l, c) = line_col(text, s.start);
                (Some(l), Some(c), key_at(text, s.start))
            }
            None => (None, None, None),
        };
        Self {
            origin: origin.into(),
            line,
            column,
            key,
            message: e.message().trim().to_string(),
        }
    }

    /// A schema error found while deserialising the parsed tree (unknown key, wrong type,
    /// missing key). The tree has no spans, so the message's key is located in the text.
    pub(crate) fn from_toml_value(origin: &str, text: &str, e: &toml::de::Error) -> Self {
        // Re-deserialise from the text to get spans where toml can give them.
        if let Err(e2) = toml::from_str::<super::Scenario>(text)
            && e2.span().is_some()
        {
            return Self::from_toml(origin, text, &e2);
        }
        // No span (e.g. "invalid length 4, expected fewer elements in array"): find the key
        // whose removal makes this error go away, and point at it.
        let message = e.message().trim().to_string();
        if let Ok(table) = toml::from_str::<toml::Table>(text)
            && let Some(key) = culprit_key(&table, &message)
        {
            let pos = span_of(text, &key).map(|s| line_col(text, s.start));
            return Self {
                origin: origin.into(),
                line: pos.map(|p| p.0),
                column: pos.map(|p| p.1),
                key: Some(key),
                message,
            };
        }
        Self::plain(origin, message)
    }

    /// An error caused by a `--set` override.
    pub(crate) fn set(set: &str, message: String) -> Self {
        Self::plain(&format!("--set {set}"), message)
    }

    /// A validation error at a dotted key: located in the file when it is there, else
    /// attributed to the override that set it.
    pub(crate) fn invalid(
        origin: &str,
        text: &str,
        overrides: &[String],
        key: &str,
        message: String,
    ) -> Self {
        // The last override that set the key or a table or list holding it.
        let from_set = overrides.iter().rev().find(|o| {
            o.split('=').next().map(str::trim).is_some_and(|k| {
                key == k || (key.starts_with(k) && key[k.len()..].starts_with('.'))
            })
        });
        if let Some(o) = from_set {
            let mut e = Self::plain(&format!("--set {o}"), message);
            e.key = Some(key.into());
            return e;
        }
        let pos = span_of(text, key).map(|s| line_col(text, s.start));
        Self {
            origin: origin.into(),
            line: pos.map(|p| p.0),
            column: pos.map(|p| p.1),
            key: Some(key.into()),
            message,
        }
    }
}
