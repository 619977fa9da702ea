//! Layering of TOML tables, `key=value` overrides and deserialisation with the failing key named.

use super::{Config, ConfigError};
use toml::{Table, Value};

pub(super) fn parse_table(text: &str) -> Result<Table, String> {
    text.parse::<Table>().map_err(|e| one_line(&e.to_string()))
}

pub(super) fn to_table(cfg: &Config) -> Table {
    match Value::try_from(cfg).expect("config serialises") {
        Value::Table(t) => t,
        _ => unreachable!("a struct serialises to a table"),
    }
}

/// Overlay `top` onto `base`, table by table; scalars and arrays replace.
pub(super) fn merge(base: &mut Table, top: Table) {
    for (k, v) in top {
        match (base.get_mut(&k), v) {
            (Some(Value::Table(b)), Value::Table(t)) => merge(b, t),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Apply `section.key=value`; the value is read as TOML (so `3`, `true`, `"x"`) or else as a string.
pub(super) fn apply_override(table: &mut Table, spec: &str) -> Result<(), ConfigError> {
    let (path, raw) = spec
        .split_once('=')
        .ok_or_else(|| ConfigError(format!("override {spec:?} is not of the form section.key=value")))?;
    let path = path.trim();
    let raw = raw.trim();
    let value = format!("v = {raw}")
        .parse::<Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(raw.to_owned()));
    let mut parts: Vec<&str> = path.split('.').collect();
    let last = parts.pop().filter(|s| !s.is_empty()).ok_or_else(|| ConfigError(format!("override {spec:?} has an empty key")))?;
    let mut cur = table;
    for p in parts {
        cur = match cur.entry(p.to_owned()).or_insert_with(|| Value::Table(Table::new())) {
            Value::Table(t) => t,
            _ => return Err(ConfigError(format!("override {spec:?}: {p} is a value, not a section"))),
        };
    }
    cur.insert(last.to_owned(), value);
    Ok(())
}

/// Deserialise, naming the key on failure: serde's own messages omit it for wrong types.
pub(super) fn from_table(table: Table) -> Result<Config, ConfigError> {
    serde_path_to_error::deserialize(Value::Table(table)).map_err(|e| {
        let path = e.path().to_string();
        let inner = one_line(&e.inner().to_string());
        if path.is_empty() || path == "." {
            ConfigError(inner)
        } else {
            ConfigError(format!("{path}: {inner}"))
        }
    })
}

fn one_line(s: &str) -> String {
    s.lines().map(str::trim).filter(|l| !l.is_empty()).collect::<Vec<_>>().join(" ")
}
