//! Reading an input file and recognising its format by extension and content.
//!
//! `.csv` is a BOP results CSV. A JSON array is a list of layout entries; a JSON object is
//! an `assembly-scene/1` scene when its `format` says so, and a CosyPose
//! `predicted_scene.json` when it has `objects`. `-` reads standard input.

use std::io::Read;
use std::path::Path;

use copycell_model::pose::PoseJson;
use copycell_model::{FileError, InputError, Name, Pose, Scene};
use serde::Deserialize;

use crate::bop_csv::{self, BopEstimate};
use crate::cosypose::{self, CosyEstimate};

/// The contents of one estimate file.
#[derive(Clone, Debug)]
pub enum EstimateFile {
    /// Camera-frame estimates from a BOP CSV.
    Bop(Vec<BopEstimate>),
    /// Estimates in CosyPose's world (its first camera's frame).
    CosyPose(Vec<CosyEstimate>),
    /// A whole scene, already in the world frame.
    Scene(Box<Scene>),
    /// World-frame layout entries, optionally with ids.
    LayoutEntries(Vec<LayoutEntry>),
}

impl EstimateFile {
    pub fn kind(&self) -> &'static str {
        match self {
            EstimateFile::Bop(_) => "BOP CSV",
            EstimateFile::CosyPose(_) => "CosyPose predicted_scene.json",
            EstimateFile::Scene(_) => "assembly-scene/1",
            EstimateFile::LayoutEntries(_) => "layout entries",
        }
    }
}

/// One layout entry of a JSON array: `{"id"?, "type", "score"?, "pose"}`, world frame.
#[derive(Clone, Debug, PartialEq)]
pub struct LayoutEntry {
    pub index: usize,
    pub id: Option<Name>,
    /// A library type name or a BOP label (`obj_000007`).
    pub type_label: String,
    pub score: f64,
    pub pose: Pose,
}

#[derive(Deserialize)]
struct LayoutEntryJson {
    id: Option<String>,
    #[serde(rename = "type")]
    type_label: String,
    score: Option<f64>,
    pose: PoseJson,
}

/// Reads a whole text file (or standard input for `-`), refusing files over `max_bytes`.
pub fn read_text(path: &Path, max_bytes: u64) -> Result<String, FileError> {
    let bytes = read_bytes(path, max_bytes)?;
    String::from_utf8(bytes)
        .map_err(|e| InputError::whole(format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to())).in_file(path))
}

/// Reads a whole file (`-`: standard input), refusing one larger than `max_bytes`.
pub fn read_bytes(path: &Path, max_bytes: u64) -> Result<Vec<u8>, FileError> {
    let mut bytes = Vec::new();
    let limit = max_bytes.saturating_add(1);
    let read = if path == Path::new("-") {
        std::io::stdin().lock().take(limit).read_to_end(&mut bytes)
    } else {
        let file = std::fs::File::open(path).map_err(|e| FileError::io(path, &e))?;
        if let Ok(meta) = file.metadata()
            && meta.len() > max_bytes
        {
            return Err(too_big(meta.len(), max_bytes).in_file(path));
        }
        file.take(limit).read_to_end(&mut bytes)
    };
    read.map_err(|e| FileError::io(path, &e))?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_big(bytes.len() as u64, max_bytes).in_file(path));
    }
    Ok(bytes)
}

fn too_big(len: u64, max: u64) -> InputError {
    InputError::whole(format!("the file is {len} bytes, more than the {max} allowed (perception.max_input_bytes)"))
}

/// Reads and parses an estimate file.
pub fn read_estimates(path: &Path, max_bytes: u64) -> Result<EstimateFile, FileError> {
    let text = read_text(path, max_bytes)?;
    parse_estimates(&text, path).map_err(|e| e.in_file(path))
}

/// Parses estimates, choosing the format by `path`'s extension, else by content.
pub fn parse_estimates(text: &str, path: &Path) -> Result<EstimateFile, InputError> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    let first = text.trim_start().as_bytes().first().copied();
    let is_json = match ext.as_deref() {
        Some("csv") => false,
        Some("json") => true,
        _ => matches!(first, Some(b'{') | Some(b'[')),
    };
    if !is_json {
        return bop_csv::parse(text).map(EstimateFile::Bop);
    }
    if text.trim().is_empty() {
        return Err(InputError::whole("the file is empty"));
    }
    match first {
        Some(b'[') => layout_entries(text).map(EstimateFile::LayoutEntries),
        Some(b'{') => {
            // Look at the keys first, then read with the right schema for good messages.
            let value: serde_json::Value = InputError::from_json(text)?;
            if value.get("format").is_some() {
                Scene::from_json_str(text).map(|s| EstimateFile::Scene(Box::new(s)))
            } else if value.get("objects").is_some() {
                cosypose::parse(text).map(EstimateFile::CosyPose)
            } else {
                Err(InputError::whole(
                    "unrecognised JSON: expected an assembly-scene/1 (`format`), a CosyPose predicted_scene.json (`objects`) or an array of layout entries",
                ))
            }
        }
        _ => Err(InputError::whole("not JSON: a .json file must hold an object or an array")),
    }
}

fn layout_entries(text: &str) -> Result<Vec<LayoutEntry>, InputError> {
    let entries: Vec<LayoutEntryJson> = InputError::from_json(text)?;
    entries
        .into_iter()
        .enumerate()
        .map(|(index, e)| {
            let pose = Pose::from_json(&e.pose).map_err(|err| err.within(&format!("[{index}].pose")))?;
            let score = e.score.unwrap_or(1.0);
            if !score.is_finite() || score < 0.0 {
                return Err(InputError::field(format!("[{index}].score"), format!("{score} must be a number ≥ 0")));
            }
            let id =
                e.id.as_deref()
                    .map(|id| Name::new(id).map_err(|r| InputError::field(format!("[{index}].id"), r)))
                    .transpose()?;
            Ok(LayoutEntry { index, id, type_label: e.type_label, score, pose })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recognises_formats() {
        let csv = "1,1,4,0.97,1 0 0 0 1 0 0 0 1,1 2 3,-1\n";
        assert!(matches!(parse_estimates(csv, Path::new("t.csv")).unwrap(), EstimateFile::Bop(_)));
        assert!(matches!(parse_estimates(csv, Path::new("-")).unwrap(), EstimateFile::Bop(_)));
        let cosy = r#"{"objects": []}"#;
        assert!(matches!(parse_estimates(cosy, Path::new("p.json")).unwrap(), EstimateFile::CosyPose(_)));
        let layout = r#"[{"type": "brick-80", "pose": {"position": [0.4, -0.3, 0.015], "quat_xyzw": [0, 0, 0, 1]}}]"#;
        match parse_estimates(layout, Path::new("layout.json")).unwrap() {
            EstimateFile::LayoutEntries(e) => assert_eq!((e[0].id.as_deref(), e[0].score), (None, 1.0)),
            other => panic!("{other:?}"),
        }
        let e = parse_estimates(r#"{"hello": 1}"#, Path::new("x.json")).unwrap_err();
        assert!(e.reason.contains("unrecognised JSON"), "{e}");
        let e = parse_estimates(r#"{"objects": [{"label": "x", "#, Path::new("x.json")).unwrap_err();
        assert!(e.reason.contains("truncated"), "{e}");
    }

    #[test]
    fn refuses_files_over_the_limit() {
        let path = std::env::temp_dir().join(format!("copycell-big-{}.csv", std::process::id()));
        std::fs::write(&path, vec![b'1'; 4096]).unwrap();
        let e = read_text(&path, 1024).unwrap_err();
        assert!(e.to_string().contains("4096 bytes, more than the 1024"), "{e}");
        assert!(read_text(&path, 8192).is_ok());
        std::fs::remove_file(path).unwrap();
    }
}
