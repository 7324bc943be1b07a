//! `copycell export --csv`: one channel of a recording as a table, one row per message, so a
//! plot is one command away. Columns are the log time, the publish time, then every field of
//! the message's JSON form flattened (`q.0` … `q.5`, `header.sequence`, `tcp.position.2`).

use std::collections::{HashMap, HashSet};
use std::io::Write;
use std::path::Path;

use serde_json::Value;

use super::recording::{RecordingError, read};

#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error("{}: no message on channel {channel} (the recording has: {})", path.display(), if found.is_empty() { "nothing".to_string() } else { found.join(", ") })]
    NoSuchChannel { path: std::path::PathBuf, channel: String, found: Vec<String> },
    #[error("{}: message {index}: {reason}", path.display())]
    Message { path: std::path::PathBuf, index: usize, reason: String },
    #[error("cannot write the table: {0}")]
    Write(#[from] std::io::Error),
}

/// Writes the messages of `channel` in `path` as CSV to `out`; returns the number of rows.
pub fn csv(path: &Path, channel: &str, out: &mut dyn Write) -> Result<usize, ExportError> {
    let all = read(path)?;
    let mut rows = Vec::new();
    for (index, m) in all.iter().enumerate().filter(|(_, m)| m.channel == channel) {
        let value: Value = serde_json::from_slice(&m.json).map_err(|e| ExportError::Message {
            path: path.into(),
            index,
            reason: e.to_string(),
        })?;
        let mut fields = Vec::new();
        flatten(String::new(), &value, &mut fields);
        rows.push((m.log_time_ns, m.publish_time_ns, fields));
    }
    if rows.is_empty() {
        let mut found: Vec<String> = all.iter().map(|m| m.channel.clone()).collect();
        found.sort();
        found.dedup();
        return Err(ExportError::NoSuchChannel { path: path.into(), channel: channel.into(), found });
    }
    // Every column any row has (arrays whose unused slots are left out vary in length), in
    // the order of the first row that has it.
    let mut columns: Vec<String> = Vec::new();
    let mut known = HashSet::new();
    for (_, _, fields) in &rows {
        for (key, _) in fields {
            if known.insert(key.clone()) {
                columns.push(key.clone());
            }
        }
    }
    let rows: Vec<_> = rows.into_iter().map(|(l, p, f)| (l, p, f.into_iter().collect::<HashMap<_, _>>())).collect();
    let mut header = vec!["log_time_ns".to_string(), "publish_time_ns".to_string()];
    header.extend(columns.iter().cloned());
    writeln!(out, "{}", header.iter().map(|h| escape(h)).collect::<Vec<_>>().join(","))?;
    for (log, publish, fields) in &rows {
        let mut line = format!("{log},{publish}");
        for c in &columns {
            line.push(',');
            line.push_str(&fields.get(c).map_or_else(String::new, |v| escape(v)));
        }
        writeln!(out, "{line}")?;
    }
    Ok(rows.len())
}

/// The leaves of `value` in order (objects' keys sorted, arrays' entries by index), with
/// their dotted paths.
fn flatten(prefix: String, value: &Value, out: &mut Vec<(String, String)>) {
    let join = |key: &str| if prefix.is_empty() { key.to_string() } else { format!("{prefix}.{key}") };
    match value {
        Value::Object(map) => map.iter().for_each(|(k, v)| flatten(join(k), v, out)),
        Value::Array(items) => items.iter().enumerate().for_each(|(k, v)| flatten(join(&k.to_string()), v, out)),
        Value::String(s) => out.push((prefix, s.clone())),
        Value::Null => out.push((prefix, String::new())),
        other => out.push((prefix, other.to_string())),
    }
}

/// A CSV field, quoted if it must be.
fn escape(field: &str) -> String {
    if field.contains([',', '"', '\n', '\r']) { format!("\"{}\"", field.replace('"', "\"\"")) } else { field.into() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nested_fields_flatten_to_dotted_columns_and_text_is_quoted() {
        let v: Value = serde_json::json!({"header": {"sequence": 3}, "q": (0..12).map(f64::from).collect::<Vec<_>>(), "detail": "a, \"b\""});
        let mut out = Vec::new();
        flatten(String::new(), &v, &mut out);
        let keys: Vec<&str> = out.iter().map(|(k, _)| k.as_str()).collect();
        assert_eq!(&keys[..4], ["detail", "header.sequence", "q.0", "q.1"]);
        assert_eq!(keys[13], "q.11", "entries in index order, not as text");
        let map: HashMap<_, _> = out.into_iter().collect();
        assert_eq!(map["q.1"], "1.0");
        assert_eq!(escape(&map["detail"]), "\"a, \"\"b\"\"\"");
    }
}
