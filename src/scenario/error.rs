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
        Self::plain(origin, e.message().trim().to_string())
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
        let from_set = overrides
            .iter()
            .rev()
            .find(|o| o.split('=').next().map(str::trim) == Some(key));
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
