//! A config file read and parsed once, and checked for names it does not know.
//!
//! Every table of every file kind (robot config, scenario) is checked against the fields
//! of the types that read it, taken from the types themselves ([`fields_of`]), so a
//! misspelt section or key is an error naming the file, the key and the nearest valid name
//! ("unknown section `controler` in lab.toml: did you mean `controller`?"), never a run on
//! defaults. All unknown names are reported at once.

use crate::config::ConfigError;
use serde::de::{self, Deserialize, Deserializer, Visitor};
use std::path::{Path, PathBuf};

/// A config file's text and its TOML document, read and parsed once.
#[derive(Debug, Clone)]
pub struct ConfigFile {
    /// Where it came from.
    pub path: PathBuf,
    /// The text as read (to report what a reload changes).
    pub text: String,
    /// The parsed document.
    pub table: toml::Table,
}

/// The field names of one table.
pub type Fields = fn() -> &'static [&'static str];

/// The tables of a file kind: each known top-level key with the fields of its table
/// (`None`: a plain value, a table read and checked by its own type, or a section another
/// program reads and checks).
pub type Schema<'a> = &'a [(&'static str, Option<Fields>)];

impl ConfigFile {
    /// Reads and parses `path`. Syntax errors carry the line and column.
    pub fn read(path: &Path) -> Result<Self, ConfigError> {
        Self::parse(path, crate::config::read_text(path)?)
    }

    /// Parses `text`, read from `path` already (errors name `path`).
    pub fn parse(path: &Path, text: String) -> Result<Self, ConfigError> {
        let table: toml::Table = crate::config::parse_toml(path, &text)?;
        Ok(ConfigFile { path: path.to_owned(), text, table })
    }

    /// Every name in the file that `schema` does not know, each with the nearest valid one.
    pub fn unknown_names(&self, schema: Schema) -> Vec<ConfigError> {
        let file = self.path.display().to_string();
        let mut errors = Vec::new();
        let top: Vec<&str> = schema.iter().map(|(k, _)| *k).collect();
        for (key, value) in &self.table {
            match schema.iter().find(|(k, _)| k == key) {
                None => {
                    let what = if value.is_table() { "section" } else { "key" };
                    errors.push(unknown(&file, what, key, None, &top));
                }
                Some((section, Some(fields))) => {
                    if let Some(t) = value.as_table() {
                        let fields = fields();
                        for k in t.keys().filter(|k| !fields.contains(&k.as_str())) {
                            errors.push(unknown(&file, "key", k, Some(section), fields));
                        }
                    }
                }
                Some((_, None)) => {}
            }
        }
        errors
    }

    /// The unknown names under `schema`, to which a reader adds each section's error.
    pub fn errors(&self, schema: Schema) -> FileErrors {
        let errors = self.unknown_names(schema);
        FileErrors { named: !errors.is_empty(), errors }
    }

    /// Fails with every unknown name (see [`unknown_names`](Self::unknown_names)).
    pub fn check_names(&self, schema: Schema) -> Result<(), ConfigError> {
        let errors = self.unknown_names(schema);
        if errors.is_empty() {
            Ok(())
        } else {
            Err(ConfigError::Unknown { errors: errors.iter().map(ToString::to_string).collect() })
        }
    }

    /// Section `name` as `T` (`None` when the file has none).
    pub fn section<T: serde::de::DeserializeOwned>(&self, name: &str) -> Result<Option<T>, ConfigError> {
        let Some(value) = self.table.get(name) else { return Ok(None) };
        value.clone().try_into().map(Some).map_err(|e: toml::de::Error| ConfigError::Syntax {
            path: self.path.display().to_string(),
            message: format!("[{name}]: {}", e.message()),
        })
    }

    /// The whole document as `T`.
    pub fn whole<T: serde::de::DeserializeOwned>(&self) -> Result<T, ConfigError> {
        toml::Value::Table(self.table.clone()).try_into().map_err(|e: toml::de::Error| ConfigError::Syntax {
            path: self.path.display().to_string(),
            message: e.message().to_owned(),
        })
    }
}

/// Every error of one file, in order: its unknown names, then each section's first broken
/// rule. A section's own "unknown field" error is dropped when the names check reported
/// names (it is one of them, without the suggestion), so each misspelling shows once.
#[derive(Debug)]
pub struct FileErrors {
    errors: Vec<ConfigError>,
    named: bool,
}

impl FileErrors {
    /// Adds a section's error.
    pub fn note(&mut self, e: ConfigError) {
        let repeats_a_name = matches!(&e, ConfigError::Syntax { message, .. } if message.contains("unknown field"));
        if !(self.named && repeats_a_name) {
            self.errors.push(e);
        }
    }

    /// True when nothing is wrong.
    pub fn is_empty(&self) -> bool {
        self.errors.is_empty()
    }

    /// The errors, in order.
    pub fn into_vec(self) -> Vec<ConfigError> {
        self.errors
    }
}

fn unknown(file: &str, what: &str, key: &str, section: Option<&str>, valid: &[&str]) -> ConfigError {
    let place = section.map_or(String::new(), |s| format!(" [{s}] of"));
    let hint = match nearest(key, valid) {
        Some(n) => format!("did you mean `{n}`?"),
        None => format!("valid names: {}", valid.join(", ")),
    };
    ConfigError::Unknown { errors: vec![format!("unknown {what} `{key}` in{place} {file}: {hint}")] }
}

/// The valid name closest to `key` by edit distance, if it is close enough to be a typo.
pub fn nearest<'a>(key: &str, valid: &[&'a str]) -> Option<&'a str> {
    valid
        .iter()
        .map(|v| (edit_distance(key, v), *v))
        .filter(|(d, v)| *d <= (v.len().max(key.len()) / 3).max(1) + 1)
        .min_by_key(|(d, _)| *d)
        .map(|(_, v)| v)
}

fn edit_distance(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    let mut row: Vec<usize> = (0..=b.len()).collect();
    for i in 1..=a.len() {
        let mut prev = row[0];
        row[0] = i;
        for j in 1..=b.len() {
            let cur = row[j];
            row[j] = (prev + usize::from(a[i - 1] != b[j - 1])).min(row[j] + 1).min(row[j - 1] + 1);
            prev = cur;
        }
    }
    row[b.len()]
}

/// The field names of struct `T` as its `Deserialize` knows them (serde passes them to
/// `deserialize_struct`; this deserializer only records them).
pub fn fields_of<'de, T: Deserialize<'de>>() -> &'static [&'static str] {
    let mut fields: &'static [&'static str] = &[];
    let _ = T::deserialize(FieldNames(&mut fields));
    fields
}

struct FieldNames<'a>(&'a mut &'static [&'static str]);

#[derive(Debug)]
struct Recorded;

impl std::fmt::Display for Recorded {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("field names recorded")
    }
}

impl std::error::Error for Recorded {}

impl de::Error for Recorded {
    fn custom<M: std::fmt::Display>(_: M) -> Self {
        Recorded
    }
}

impl<'de> Deserializer<'de> for FieldNames<'_> {
    type Error = Recorded;

    fn deserialize_any<V: Visitor<'de>>(self, _: V) -> Result<V::Value, Recorded> {
        Err(Recorded)
    }

    fn deserialize_struct<V: Visitor<'de>>(
        self,
        _: &'static str,
        fields: &'static [&'static str],
        _: V,
    ) -> Result<V::Value, Recorded> {
        *self.0 = fields;
        Err(Recorded)
    }

    serde::forward_to_deserialize_any! {
        bool i8 i16 i32 i64 i128 u8 u16 u32 u64 u128 f32 f64 char str string bytes byte_buf
        option unit unit_struct newtype_struct seq tuple tuple_struct map enum identifier
        ignored_any
    }
}
