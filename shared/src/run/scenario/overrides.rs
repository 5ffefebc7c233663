//! `--set KEY=VALUE`: one scenario key overridden by editing the file's text before it is
//! parsed, so that an override is validated exactly as the file is (`simulate`, `run`,
//! the agents and `sweep` all take the same path).
//!
//! KEY is dotted as in the file (`comms.drop`, `safety.enabled`); a number indexes an
//! array or an array of tables (`comms.links.0.drop`, `follower.2.start`). Missing tables
//! are created; a missing last key is added (the parser then refuses it if the schema has
//! no such key). VALUE is a TOML value (`0.2`, `true`, `"S1"`, `[10, 20]`); anything that
//! is not one is taken as a string, so `--set formation.normal=S2` works unquoted.

use std::fmt;
use std::str::FromStr;

use toml_edit::{DocumentMut, InlineTable, Item, Table, TableLike, Value};

/// Why an override cannot be applied.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum OverrideError {
    #[error("--set {0:?}: expected KEY=VALUE")]
    Syntax(String),
    #[error("--set {0:?}: the key has an empty part")]
    EmptyKey(String),
    #[error("the scenario is not valid TOML: {0}")]
    Document(String),
    #[error("--set {set}: {message}")]
    Path { set: String, message: String },
}

/// One `KEY=VALUE`.
#[derive(Debug, Clone, PartialEq)]
pub struct Override {
    /// The key's parts, as written.
    pub key: Vec<String>,
    /// The value as written.
    pub value: String,
}

impl FromStr for Override {
    type Err = OverrideError;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let (key, value) = s
            .split_once('=')
            .ok_or_else(|| OverrideError::Syntax(s.to_string()))?;
        let key: Vec<String> = key
            .trim()
            .split('.')
            .map(|p| p.trim().to_string())
            .collect();
        if key.iter().any(String::is_empty) {
            return Err(OverrideError::EmptyKey(s.to_string()));
        }
        Ok(Self {
            key,
            value: value.trim().to_string(),
        })
    }
}

impl fmt::Display for Override {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}={}", self.key.join("."), self.value)
    }
}

impl Override {
    /// The dotted key.
    pub fn dotted(&self) -> String {
        self.key.join(".")
    }

    /// The value as TOML: the text itself if it is a TOML value, else a string of it.
    fn toml_value(&self) -> Value {
        match Value::from_str(&self.value) {
            Ok(v) => v.decorated(" ", ""),
            Err(_) => Value::from(self.value.as_str()).decorated(" ", ""),
        }
    }
}

/// `text` with every override applied in turn (a later one wins).
pub fn apply(text: &str, sets: &[Override]) -> Result<String, OverrideError> {
    if sets.is_empty() {
        return Ok(text.to_string());
    }
    let mut doc: DocumentMut = text
        .parse()
        .map_err(|e: toml_edit::TomlError| OverrideError::Document(e.to_string()))?;
    for set in sets {
        let at = At {
            key: &set.key,
            depth: 0,
        };
        in_table(doc.as_table_mut(), false, at, set.toml_value()).map_err(|message| {
            OverrideError::Path {
                set: set.to_string(),
                message,
            }
        })?;
    }
    Ok(doc.to_string())
}

/// Where an override is on its way down the document: its key, and how many parts of it
/// are behind.
#[derive(Clone, Copy)]
struct At<'a> {
    key: &'a [String],
    depth: usize,
}

impl At<'_> {
    fn part(&self) -> &str {
        &self.key[self.depth]
    }
    fn last(&self) -> bool {
        self.depth + 1 == self.key.len()
    }
    fn next(self) -> Self {
        Self {
            depth: self.depth + 1,
            ..self
        }
    }
    /// The key down to here, for messages.
    fn here(&self) -> String {
        match self.depth {
            0 => "the file".into(),
            d => format!("`{}`", self.key[..d].join(".")),
        }
    }
    /// The key down to and with this part, for messages.
    fn through(&self) -> String {
        format!("`{}`", self.key[..=self.depth].join("."))
    }
    fn index(&self, len: usize) -> Result<usize, String> {
        let i = self
            .part()
            .parse::<usize>()
            .map_err(|_| format!("{} is a list: index it with a number", self.here()))?;
        if i >= len {
            return Err(format!("{} has {len} entries, no {i}", self.here()));
        }
        Ok(i)
    }
}

fn in_table(t: &mut dyn TableLike, inline: bool, at: At<'_>, value: Value) -> Result<(), String> {
    let part = at.part();
    if at.last() {
        if let Some(Item::Table(_) | Item::ArrayOfTables(_)) = t.get(part) {
            return Err(format!("{} is a table: set one of its keys", at.through()));
        }
        if let Some(Item::Value(Value::InlineTable(_))) = t.get(part) {
            return Err(format!("{} is a table: set one of its keys", at.through()));
        }
        let mut value = value;
        if let Some(Item::Value(old)) = t.get(part) {
            // The comment after the old value stays.
            *value.decor_mut() = old.decor().clone();
        }
        t.insert(part, Item::Value(value));
        return Ok(());
    }
    if t.get(part).is_none() {
        let new = if inline {
            Item::Value(Value::InlineTable(InlineTable::new()))
        } else {
            let mut new = Table::new();
            new.set_implicit(true);
            Item::Table(new)
        };
        t.insert(part, new);
    }
    let item = t.get_mut(part).expect("present or just inserted");
    in_item(item, at.next(), value)
}

fn in_item(item: &mut Item, at: At<'_>, value: Value) -> Result<(), String> {
    match item {
        Item::Table(t) => in_table(t, false, at, value),
        Item::ArrayOfTables(aot) => {
            let i = at.index(aot.len())?;
            if at.last() {
                return Err(format!("{} is a table: set one of its keys", at.through()));
            }
            let t = aot.get_mut(i).expect("index checked");
            in_table(t, false, at.next(), value)
        }
        Item::Value(v) => in_value(v, at, value),
        Item::None => Err(format!("{} holds nothing", at.here())),
    }
}

fn in_value(v: &mut Value, at: At<'_>, value: Value) -> Result<(), String> {
    match v {
        Value::InlineTable(t) => in_table(t, true, at, value),
        Value::Array(arr) => {
            let i = at.index(arr.len())?;
            if at.last() {
                let mut value = value;
                *value.decor_mut() = arr.get(i).expect("index checked").decor().clone();
                arr.replace(i, value);
                Ok(())
            } else {
                in_value(arr.get_mut(i).expect("index checked"), at.next(), value)
            }
        }
        _ => Err(format!("{} is a value, not a table or a list", at.here())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(text: &str, sets: &[&str]) -> Result<String, OverrideError> {
        let sets: Vec<Override> = sets.iter().map(|s| s.parse().unwrap()).collect();
        apply(text, &sets)
    }

    const TEXT: &str = "name = \"x\"\n[comms]\ndrop = 0.1 # loss\n\n[[comms.links]]\nfrom = 1\nto = 2\ndrop = 0.5\n\n[[follower]]\nstart = [1, 2]\n";

    #[test]
    fn a_value_is_replaced_and_the_rest_of_the_file_kept() {
        let out = set(TEXT, &["comms.drop=0.3"]).unwrap();
        assert_eq!(out, TEXT.replace("drop = 0.1", "drop = 0.3"));
    }

    #[test]
    fn indices_reach_arrays_of_tables_and_arrays() {
        let out = set(TEXT, &["comms.links.0.drop=0.25", "follower.0.start.1=7"]).unwrap();
        let doc: toml::Table = toml::from_str(&out).unwrap();
        assert_eq!(doc["comms"]["links"][0]["drop"].as_float(), Some(0.25));
        assert_eq!(doc["follower"][0]["start"][1].as_integer(), Some(7));
    }

    #[test]
    fn missing_tables_are_created_and_bare_words_are_strings() {
        let out = set(TEXT, &["safety.enabled=false", "formation.normal=S2"]).unwrap();
        let doc: toml::Table = toml::from_str(&out).unwrap();
        assert_eq!(doc["safety"]["enabled"].as_bool(), Some(false));
        assert_eq!(doc["formation"]["normal"].as_str(), Some("S2"));
    }

    #[test]
    fn a_later_override_wins() {
        let out = set(TEXT, &["comms.drop=0.3", "comms.drop=0.4"]).unwrap();
        assert!(out.contains("drop = 0.4") && !out.contains("0.3"));
    }

    #[test]
    fn bad_overrides_are_refused_naming_them() {
        for (sets, want) in [
            (&["comms.drop"][..], "expected KEY=VALUE"),
            (&["comms..drop=1"][..], "empty part"),
            (
                &["comms.links.3.drop=1"][..],
                "`comms.links` has 1 entries, no 3",
            ),
            (&["comms.links.x=1"][..], "index it with a number"),
            (&["comms=1"][..], "`comms` is a table"),
            (&["name.first=1"][..], "`name` is a value"),
            (&["follower.0=1"][..], "`follower.0` is a table"),
        ] {
            let err = sets
                .iter()
                .map(|s| s.parse::<Override>())
                .collect::<Result<Vec<_>, _>>()
                .and_then(|v| apply(TEXT, &v))
                .unwrap_err()
                .to_string();
            assert!(err.contains(want), "{sets:?}: {err}");
            assert!(err.contains("--set") || err.contains("TOML"), "{err}");
        }
    }
}
