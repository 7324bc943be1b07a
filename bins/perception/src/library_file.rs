//! Reading the object library: `objects.toml`, a JSON array of library entries
//! (formats.md), or a BOP `models_info.json` (sizes in mm, mass from a density).

use std::collections::BTreeMap;
use std::path::Path;

use copycell_model::library::LibraryEntryJson;
use copycell_model::{FileError, InputError, Library};
use serde::Deserialize;

use crate::input_file::read_text;

/// One `[[object]]` of `objects.toml`; unlike JSON entries, unknown keys are errors.
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectToml {
    #[serde(rename = "type")]
    type_name: String,
    size: [f64; 3],
    mass_kg: f64,
    bop_obj_id: Option<u32>,
    model_center: Option<[f64; 3]>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectsToml {
    object: Vec<ObjectToml>,
}

/// One model of a BOP `models_info.json` (mm). Other keys (diameter, symmetries) are ignored.
#[derive(Deserialize)]
struct BopModelInfo {
    size_x: f64,
    size_y: f64,
    size_z: f64,
    min_x: Option<f64>,
    min_y: Option<f64>,
    min_z: Option<f64>,
}

/// Reads a library file of any supported kind.
pub fn load_library(path: &Path, density_kg_m3: f64, max_bytes: u64) -> Result<Library, FileError> {
    let text = read_text(path, max_bytes)?;
    parse_library(&text, path, density_kg_m3).map_err(|e| e.in_file(path))
}

/// Parses a library; `path` only selects TOML (by its `.toml` extension) over JSON.
pub fn parse_library(text: &str, path: &Path, density_kg_m3: f64) -> Result<Library, InputError> {
    if text.trim().is_empty() {
        return Err(InputError::whole("the file is empty"));
    }
    if path.extension().is_some_and(|e| e == "toml") {
        let file: ObjectsToml = copycell_config::from_toml(text)?;
        let entries: Vec<LibraryEntryJson> = file
            .object
            .into_iter()
            .map(|o| LibraryEntryJson {
                type_name: o.type_name,
                size: o.size,
                mass_kg: o.mass_kg,
                bop_obj_id: o.bop_obj_id,
                model_center: o.model_center,
            })
            .collect();
        return Library::from_json(&entries).map_err(|e| e.within("object"));
    }
    match text.trim_start().as_bytes().first() {
        Some(b'[') => {
            let entries: Vec<LibraryEntryJson> = InputError::from_json(text)?;
            Library::from_json(&entries)
        }
        Some(b'{') => {
            let models: BTreeMap<String, BopModelInfo> = InputError::from_json(text)?;
            bop_models(&models, density_kg_m3)
        }
        _ => Err(InputError::whole(
            "not a library: expected objects.toml, a JSON array of library entries, or a BOP models_info.json object",
        )),
    }
}

fn bop_models(models: &BTreeMap<String, BopModelInfo>, density_kg_m3: f64) -> Result<Library, InputError> {
    let mut entries: Vec<(u32, LibraryEntryJson)> = Vec::new();
    for (key, m) in models {
        let id: u32 = key
            .parse()
            .map_err(|_| InputError::field(key.clone(), "a models_info.json key must be an obj_id (a whole number)"))?;
        let size_mm = [m.size_x, m.size_y, m.size_z];
        if let Some(bad) = size_mm.iter().find(|v| !(v.is_finite() && **v > 0.0)) {
            return Err(InputError::field(format!("{key}.size"), format!("{bad} mm must be greater than 0")));
        }
        let size = size_mm.map(|v| v / 1000.0);
        let center = match (m.min_x, m.min_y, m.min_z) {
            (Some(x), Some(y), Some(z)) => {
                Some([(x + m.size_x / 2.0) / 1000.0, (y + m.size_y / 2.0) / 1000.0, (z + m.size_z / 2.0) / 1000.0])
            }
            _ => None,
        };
        entries.push((
            id,
            LibraryEntryJson {
                type_name: format!("obj_{id:06}"),
                size,
                mass_kg: density_kg_m3 * size[0] * size[1] * size[2],
                bop_obj_id: Some(id),
                model_center: center.filter(|c| c.iter().any(|v| v.abs() > 1e-12)),
            },
        ));
    }
    entries.sort_by_key(|(id, _)| *id);
    let entries: Vec<_> = entries.into_iter().map(|(_, e)| e).collect();
    Library::from_json(&entries)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reads_the_shipped_objects_toml() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/objects.toml");
        let lib = load_library(&path, 700.0, 1 << 20).unwrap();
        assert_eq!(lib.get("brick-80").unwrap().bop_obj_id, Some(1));
        assert_eq!(lib.len(), 5);
    }

    #[test]
    fn reads_json_arrays_and_models_info() {
        let lib = parse_library(
            r#"[{"type": "brick-80", "size": [0.08, 0.04, 0.03], "mass_kg": 0.05, "bop_obj_id": 7}]"#,
            Path::new("lib.json"),
            700.0,
        )
        .unwrap();
        assert_eq!(lib.by_bop_id(7).unwrap().name, "brick-80");
        let info = r#"{"7": {"diameter": 95.0, "min_x": -40, "min_y": -20, "min_z": -10, "size_x": 80, "size_y": 40, "size_z": 30},
                       "2": {"diameter": 50.0, "size_x": 40, "size_y": 40, "size_z": 40}}"#;
        let lib = parse_library(info, Path::new("models_info.json"), 1000.0).unwrap();
        assert_eq!(lib.types()[0].name, "obj_000002");
        let t = lib.by_label("obj_000007").unwrap();
        assert!((t.size.x - 0.08).abs() < 1e-15);
        assert!((t.mass_kg - 1000.0 * 0.08 * 0.04 * 0.03).abs() < 1e-12);
        assert!((t.model_center.z - 0.005).abs() < 1e-15, "box centre sits 5 mm above the model origin");
    }

    #[test]
    fn errors_name_the_entry() {
        let e = parse_library(
            "[[object]]\ntype = \"a\"\nsize = [0.1, 0.1, 0.1]\nmass_kg = 1\ncolour = \"red\"\n",
            Path::new("o.toml"),
            700.0,
        )
        .unwrap_err();
        assert!(e.reason.contains("unknown field `colour`"), "{e}");
        let e = parse_library(
            "[[object]]\ntype = \"a\"\nsize = [0.1, -0.1, 0.1]\nmass_kg = 1\n",
            Path::new("o.toml"),
            700.0,
        )
        .unwrap_err();
        assert_eq!(e.field.as_deref(), Some("object[0].size[1]"), "{e}");
        let e =
            parse_library(r#"{"x": {"size_x": 1, "size_y": 1, "size_z": 1}}"#, Path::new("m.json"), 700.0).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("x"));
        assert!(parse_library("   ", Path::new("m.json"), 700.0).unwrap_err().reason.contains("empty"));
    }
}
