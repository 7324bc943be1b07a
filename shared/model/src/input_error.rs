//! Errors for bad input: every reader says where (line, field) and why.
//!
//! Readers of a format return [`InputError`], which knows the field but not the file;
//! the caller that opened the file wraps it in [`FileError`], so that the message a user
//! sees names the file, the field and the reason.

use std::fmt;
use std::path::{Path, PathBuf};

/// What is wrong with one input, and where in it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputError {
    /// 1-based line of a line-oriented (or located JSON) input, when known.
    pub line: Option<usize>,
    /// The field's path, e.g. `target[2].pose.quat_xyzw`, or a CSV column name.
    pub field: Option<String>,
    /// Why it was rejected, in plain words.
    pub reason: String,
}

impl InputError {
    /// An error about the input as a whole (empty file, unknown format, …).
    pub fn whole(reason: impl Into<String>) -> Self {
        Self { line: None, field: None, reason: reason.into() }
    }

    /// An error about one field.
    pub fn field(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { line: None, field: Some(field.into()), reason: reason.into() }
    }

    /// An error on one line, optionally about one of its fields.
    pub fn line(line: usize, field: Option<&str>, reason: impl Into<String>) -> Self {
        Self { line: Some(line), field: field.map(str::to_owned), reason: reason.into() }
    }

    /// Prefixes the field path with `parent` (e.g. `layout[3]` + `pose` → `layout[3].pose`).
    pub fn within(mut self, parent: &str) -> Self {
        self.field = Some(match self.field.take() {
            None => parent.to_owned(),
            Some(f) if f.starts_with('[') => format!("{parent}{f}"),
            Some(f) => format!("{parent}.{f}"),
        });
        self
    }

    /// Attaches the file this input came from.
    pub fn in_file(self, path: impl AsRef<Path>) -> FileError {
        FileError { path: path.as_ref().to_path_buf(), error: self }
    }

    /// Reads a JSON document into `T`, reporting the path of the field that failed.
    pub fn from_json<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, InputError> {
        let mut de = serde_json::Deserializer::from_str(text);
        let value: T = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let line = (inner.line() > 0).then_some(inner.line());
            let reason = json_reason(&inner);
            InputError { line, field: (path != ".").then_some(path), reason }
        })?;
        de.end().map_err(|e| InputError {
            line: Some(e.line()),
            field: None,
            reason: "trailing characters after the JSON document".into(),
        })?;
        Ok(value)
    }
}

fn json_reason(e: &serde_json::Error) -> String {
    use serde_json::error::Category;
    let text = e.to_string();
    // serde_json appends " at line L column C"; we report the line separately.
    let text = match text.rfind(" at line ") {
        Some(i) => text[..i].to_owned(),
        None => text,
    };
    match e.classify() {
        Category::Eof => format!("the JSON ends early (truncated file?): {text}"),
        Category::Syntax => format!("not valid JSON: {text}"),
        Category::Data | Category::Io => text,
    }
}

impl fmt::Display for InputError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match (&self.line, &self.field) {
            (Some(l), Some(field)) => write!(f, "line {l}, field `{field}`: {}", self.reason),
            (Some(l), None) => write!(f, "line {l}: {}", self.reason),
            (None, Some(field)) => write!(f, "field `{field}`: {}", self.reason),
            (None, None) => f.write_str(&self.reason),
        }
    }
}

impl std::error::Error for InputError {}

/// An [`InputError`] together with the file it was found in.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{}: {error}", path.display())]
pub struct FileError {
    pub path: PathBuf,
    pub error: InputError,
}

impl FileError {
    /// An error about a file that could not be read at all.
    pub fn io(path: impl AsRef<Path>, err: &std::io::Error) -> Self {
        InputError::whole(format!("cannot read: {err}")).in_file(path)
    }
}

/// Checks that `v` is finite, naming `field` if not.
pub fn finite(field: &str, v: f64) -> Result<f64, InputError> {
    if v.is_finite() { Ok(v) } else { Err(InputError::field(field, format!("{v} is not a finite number"))) }
}

/// Checks that `v` is finite and strictly positive.
pub fn positive(field: &str, v: f64) -> Result<f64, InputError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(InputError::field(field, format!("{v} must be a finite number greater than 0")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(serde::Deserialize, Debug)]
    #[allow(dead_code)]
    struct Doc {
        items: Vec<Item>,
    }
    #[derive(serde::Deserialize, Debug)]
    #[allow(dead_code)]
    struct Item {
        score: f64,
    }

    #[test]
    fn json_errors_name_the_field_and_line() {
        let e = InputError::from_json::<Doc>("{\"items\": [{\"score\": 1},\n {\"score\": \"x\"}]}").unwrap_err();
        assert_eq!(e.field.as_deref(), Some("items[1].score"));
        assert_eq!(e.line, Some(2));
        assert!(e.to_string().contains("invalid type"), "{e}");
    }

    #[test]
    fn truncated_json_says_so() {
        let e = InputError::from_json::<Doc>("{\"items\": [{\"score\": 1}").unwrap_err();
        assert!(e.reason.contains("truncated"), "{e}");
    }

    #[test]
    fn field_paths_nest() {
        let e = InputError::field("pose", "bad").within("layout[3]");
        assert_eq!(e.to_string(), "field `layout[3].pose`: bad");
        let e = InputError::field("[2]", "bad").within("layout");
        assert_eq!(e.field.as_deref(), Some("layout[2]"));
        let f = e.in_file("scene.json");
        assert_eq!(f.to_string(), "scene.json: field `layout[2]`: bad");
    }
}
