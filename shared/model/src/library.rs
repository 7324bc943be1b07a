//! The object library: which box primitives exist, their sizes and masses.
//!
//! A primitive is a box whose own frame sits at the box centre; `size` is its full extent
//! along its own x, y and z. `bop_obj_id` maps a pose estimator's label onto a type.

use std::collections::HashMap;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::input_error::{InputError, positive};
use crate::name::Name;

/// One kind of box primitive.
#[derive(Clone, Debug, PartialEq)]
pub struct PrimitiveType {
    pub name: Name,
    /// Full extent along the box's own x, y, z (m).
    pub size: Vector3<f64>,
    pub mass_kg: f64,
    /// The BOP / CosyPose object id this type is reported as, if any.
    pub bop_obj_id: Option<u32>,
    /// Where the box centre lies in the pose estimator's model frame (m). Zero for models
    /// whose origin is the box centre; BOP models may be offset (`models_info.json` min/size).
    pub model_center: Vector3<f64>,
}

impl PrimitiveType {
    /// The smallest of the three extents.
    pub fn smallest_size(&self) -> f64 {
        self.size.min()
    }
}

/// One library entry as written in files (formats.md), also the rows of `objects.toml`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LibraryEntryJson {
    #[serde(rename = "type")]
    pub type_name: String,
    pub size: [f64; 3],
    pub mass_kg: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub bop_obj_id: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_center: Option<[f64; 3]>,
}

/// The known primitive types, in file order, with unique names and BOP ids.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Library {
    types: Vec<PrimitiveType>,
    by_name: HashMap<Name, usize>,
    by_bop_id: HashMap<u32, usize>,
}

impl Library {
    /// Builds a library, checking that it is not empty and that names and BOP ids are unique.
    pub fn new(types: Vec<PrimitiveType>) -> Result<Library, InputError> {
        if types.is_empty() {
            return Err(InputError::whole("the library is empty: it must list at least one primitive type"));
        }
        let mut by_name = HashMap::with_capacity(types.len());
        let mut by_bop_id = HashMap::new();
        for (i, t) in types.iter().enumerate() {
            let at = |f: &str| format!("[{i}].{f}");
            for (axis, v) in t.size.iter().enumerate() {
                positive(&at(&format!("size[{axis}]")), *v)?;
            }
            positive(&at("mass_kg"), t.mass_kg)?;
            if !t.model_center.iter().all(|v| v.is_finite()) {
                return Err(InputError::field(at("model_center"), "has a value that is not finite"));
            }
            if let Some(j) = by_name.insert(t.name, i) {
                return Err(InputError::field(
                    at("type"),
                    format!("type `{}` is listed twice (also at [{j}])", t.name),
                ));
            }
            if let Some(id) = t.bop_obj_id
                && let Some(j) = by_bop_id.insert(id, i)
            {
                return Err(InputError::field(
                    at("bop_obj_id"),
                    format!("bop_obj_id {id} is already used by `{}` at [{j}]", types[j].name),
                ));
            }
        }
        Ok(Library { types, by_name, by_bop_id })
    }

    /// Builds a library from its file entries.
    pub fn from_json(entries: &[LibraryEntryJson]) -> Result<Library, InputError> {
        let types = entries
            .iter()
            .enumerate()
            .map(|(i, e)| {
                Ok(PrimitiveType {
                    name: Name::new(&e.type_name).map_err(|r| InputError::field(format!("[{i}].type"), r))?,
                    size: Vector3::from(e.size),
                    mass_kg: e.mass_kg,
                    bop_obj_id: e.bop_obj_id,
                    model_center: e.model_center.map(Vector3::from).unwrap_or_else(Vector3::zeros),
                })
            })
            .collect::<Result<Vec<_>, InputError>>()?;
        Library::new(types)
    }

    pub fn to_json(&self) -> Vec<LibraryEntryJson> {
        self.types
            .iter()
            .map(|t| LibraryEntryJson {
                type_name: t.name.to_string(),
                size: t.size.into(),
                mass_kg: t.mass_kg,
                bop_obj_id: t.bop_obj_id,
                model_center: (t.model_center != Vector3::zeros()).then(|| t.model_center.into()),
            })
            .collect()
    }

    pub fn types(&self) -> &[PrimitiveType] {
        &self.types
    }

    pub fn get(&self, name: &str) -> Option<&PrimitiveType> {
        let name = Name::new(name).ok()?;
        self.by_name.get(&name).map(|i| &self.types[*i])
    }

    pub fn by_bop_id(&self, obj_id: u32) -> Option<&PrimitiveType> {
        self.by_bop_id.get(&obj_id).map(|i| &self.types[*i])
    }

    /// Resolves a CosyPose label (`obj_000007`) through the BOP ids, else as a type name.
    pub fn by_label(&self, label: &str) -> Option<&PrimitiveType> {
        let bop = label.strip_prefix("obj_").and_then(|n| n.parse::<u32>().ok()).and_then(|id| self.by_bop_id(id));
        bop.or_else(|| self.get(label))
    }

    pub fn len(&self) -> usize {
        self.types.len()
    }

    pub fn is_empty(&self) -> bool {
        self.types.is_empty()
    }
}

/// Scene names: like a [`Name`] (non-empty printable ASCII, no spaces or quotes), of any
/// length.
pub fn check_name(name: &str) -> Result<(), String> {
    crate::name::check_chars(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brick(name: &str, id: Option<u32>) -> LibraryEntryJson {
        LibraryEntryJson {
            type_name: name.into(),
            size: [0.08, 0.04, 0.03],
            mass_kg: 0.05,
            bop_obj_id: id,
            model_center: None,
        }
    }

    #[test]
    fn looks_up_by_name_bop_id_and_label() {
        let lib = Library::from_json(&[brick("brick-80", Some(7)), brick("cube", None)]).unwrap();
        assert_eq!(lib.by_bop_id(7).unwrap().name, "brick-80");
        assert_eq!(lib.by_label("obj_000007").unwrap().name, "brick-80");
        assert_eq!(lib.by_label("cube").unwrap().name, "cube");
        assert!(lib.by_label("obj_000008").is_none());
        assert_eq!(lib.to_json(), vec![brick("brick-80", Some(7)), brick("cube", None)]);
    }

    #[test]
    fn rejects_duplicates_and_bad_sizes() {
        let e = Library::from_json(&[brick("a", None), brick("a", None)]).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("[1].type"));
        let e = Library::from_json(&[brick("a", Some(1)), brick("b", Some(1))]).unwrap_err();
        assert!(e.reason.contains("already used"), "{e}");
        let mut flat = brick("flat", None);
        flat.size[2] = 0.0;
        let e = Library::from_json(&[flat]).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("[0].size[2]"));
        assert!(Library::from_json(&[]).is_err());
        assert!(Library::from_json(&[brick("has space", None)]).is_err());
    }
}
