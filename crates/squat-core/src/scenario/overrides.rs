//! `--set KEY=VALUE` on the TOML tree, before deserialisation.
//!
//! KEY is a dotted path (`controller.kp`, `obstacles.0.radius`); VALUE is TOML (`100`,
//! `[1.0, 2.0, 3.0]`, `"pd"`, `true`), or else taken as a string (`--set controller.kind=pd`).

/// Longest accepted `KEY=VALUE`, bytes.
pub const MAX_SET_BYTES: usize = 64 * 1024;

/// Apply one override to the tree. Errors name the part of the path that is wrong.
pub fn apply_override(root: &mut toml::Table, set: &str) -> Result<(), String> {
    let (key, value) = split_override(set)?;
    let parts: Vec<&str> = key.split('.').collect();
    let mut node = toml::Value::Table(std::mem::take(root));
    let result = set_path(&mut node, &parts, value, "");
    if let toml::Value::Table(t) = node {
        *root = t;
    }
    result
}

/// Split `KEY=VALUE` into its dotted key (trimmed) and its value (TOML, else a string),
/// refusing control characters, over-long lines and malformed keys.
pub fn split_override(set: &str) -> Result<(&str, toml::Value), String> {
    if let Some(c) = set.chars().find(|c| c.is_control() && *c != '\t') {
        return Err(format!(
            "contains the control character {c:?}: a KEY=VALUE is one line"
        ));
    }
    if set.len() > MAX_SET_BYTES {
        return Err(format!(
            "is {} bytes long; a KEY=VALUE is at most {MAX_SET_BYTES} bytes",
            set.len()
        ));
    }
    let (key, raw) = set
        .split_once('=')
        .ok_or_else(|| "expected KEY=VALUE, e.g. controller.kp=100".to_string())?;
    let key = key.trim();
    if key.is_empty() || key.split('.').any(str::is_empty) {
        return Err(format!("`{key}` is not a dotted key"));
    }
    Ok((key, parse_value(raw.trim())))
}

fn set_path(
    node: &mut toml::Value,
    parts: &[&str],
    value: toml::Value,
    walked: &str,
) -> Result<(), String> {
    let Some((part, rest)) = parts.split_first() else {
        *node = value;
        return Ok(());
    };
    let here = if walked.is_empty() {
        part.to_string()
    } else {
        format!("{walked}.{part}")
    };
    match node {
        toml::Value::Table(t) => {
            if rest.is_empty() {
                t.insert(part.to_string(), value);
                return Ok(());
            }
            let child = t
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            set_path(child, rest, value, &here)
        }
        toml::Value::Array(items) => {
            let len = items.len();
            let idx: usize = part.parse().map_err(|_| {
                format!("`{walked}` is a list: index it by number (e.g. {walked}.0)")
            })?;
            let item = items.get_mut(idx).ok_or_else(|| {
                format!("`{walked}` has {len} entries; index {idx} does not exist")
            })?;
            set_path(item, rest, value, &here)
        }
        _ => Err(format!("`{walked}` is a value, not a table")),
    }
}

/// A TOML value, or a plain string when the text is not valid TOML.
fn parse_value(raw: &str) -> toml::Value {
    match toml::from_str::<toml::Table>(&format!("v = {raw}")) {
        Ok(mut t) => t.remove("v").unwrap_or(toml::Value::String(raw.into())),
        Err(_) => toml::Value::String(raw.into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sets_nested_and_indexed_values() {
        let mut t: toml::Table = toml::from_str("[a]\nx = 1\n[[obs]]\nr = 1.0\n").unwrap();
        apply_override(&mut t, "a.x=2").unwrap();
        apply_override(&mut t, "a.kind=pd").unwrap();
        apply_override(&mut t, "b.c=[1.0, 2.0]").unwrap();
        apply_override(&mut t, "obs.0.r=3.5").unwrap();
        assert_eq!(t["a"]["x"].as_integer(), Some(2));
        assert_eq!(t["a"]["kind"].as_str(), Some("pd"));
        assert_eq!(t["b"]["c"].as_array().unwrap().len(), 2);
        assert_eq!(t["obs"].as_array().unwrap()[0]["r"].as_float(), Some(3.5));
        assert!(
            apply_override(&mut t, "obs.3.r=1")
                .unwrap_err()
                .contains("index 3")
        );
        assert!(
            apply_override(&mut t, "a.x.y=1")
                .unwrap_err()
                .contains("not a table")
        );
        assert!(apply_override(&mut t, "novalue").is_err());
    }
}
