//! The scene (`assembly-scene/1`): what lies on the table, and what the camera saw of the
//! target structure, all in the world frame.

use serde::{Deserialize, Serialize};

use crate::camera::{Camera, CameraJson};
use crate::content_id::ContentId;
use crate::foreground::{Foreground, ForegroundJson};
use crate::input_error::{InputError, finite, positive};
use crate::library::{Library, LibraryEntryJson, check_name};
use crate::name::Name;
use crate::pose::{Pose, PoseJson};

pub const SCENE_FORMAT: &str = "assembly-scene/1";

/// A primitive available on the table, to be picked.
#[derive(Clone, Debug, PartialEq)]
pub struct LayoutPrimitive {
    pub id: Name,
    pub type_name: Name,
    pub pose: Pose,
}

/// One detection of the target image (it carries no identity beyond its type).
#[derive(Clone, Debug, PartialEq)]
pub struct Detection {
    pub type_name: Name,
    pub score: f64,
    pub pose: Pose,
}

/// Everything the planner needs, validated: unique ids, known types, finite values.
#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub name: String,
    pub table_z: f64,
    pub epsilon_m: f64,
    pub library: Library,
    pub layout: Vec<LayoutPrimitive>,
    pub target: Vec<Detection>,
    pub camera: Option<Camera>,
    /// Which parts of the target image show the structure ([`Foreground`]); only with a
    /// camera, whose image it covers.
    pub foreground: Option<Foreground>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SceneJson {
    pub format: String,
    pub name: String,
    pub table_z: f64,
    pub epsilon_m: f64,
    pub library: Vec<LibraryEntryJson>,
    pub layout: Vec<LayoutJson>,
    pub target: Vec<DetectionJson>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub camera: Option<CameraJson>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub foreground: Option<ForegroundJson>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LayoutJson {
    pub id: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub pose: PoseJson,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DetectionJson {
    #[serde(rename = "type")]
    pub type_name: String,
    pub score: f64,
    pub pose: PoseJson,
}

impl Scene {
    /// Checks every invariant of a scene; the single place where a scene becomes trusted.
    pub fn validate(&self) -> Result<(), InputError> {
        check_name(&self.name).map_err(|r| InputError::field("name", r))?;
        finite("table_z", self.table_z)?;
        positive("epsilon_m", self.epsilon_m)?;
        if self.library.is_empty() {
            return Err(InputError::field("library", "is empty"));
        }
        if self.layout.is_empty() {
            return Err(InputError::field("layout", "is empty: there is nothing to build with"));
        }
        let mut ids = std::collections::HashMap::with_capacity(self.layout.len());
        for (i, p) in self.layout.iter().enumerate() {
            let at = format!("layout[{i}]");
            if let Some(j) = ids.insert(p.id, i) {
                return Err(InputError::field(
                    format!("{at}.id"),
                    format!("id `{}` is used twice (also layout[{j}])", p.id),
                ));
            }
            self.known_type(&p.type_name).map_err(|e| e.within(&at))?;
        }
        for (i, d) in self.target.iter().enumerate() {
            let at = format!("target[{i}]");
            self.known_type(&d.type_name).map_err(|e| e.within(&at))?;
            if !d.score.is_finite() || d.score < 0.0 {
                return Err(InputError::field(format!("{at}.score"), format!("{} must be a number ≥ 0", d.score)));
            }
        }
        if let Some(mask) = &self.foreground {
            let Some(camera) = &self.camera else {
                return Err(InputError::field("foreground", "needs the scene's camera, whose image it covers"));
            };
            mask.check_against(camera).map_err(|e| e.within("foreground"))?;
        }
        Ok(())
    }

    /// The scene, if [`Scene::validate`] accepts it.
    pub fn validated(self) -> Result<Scene, InputError> {
        self.validate()?;
        Ok(self)
    }

    fn known_type(&self, name: &str) -> Result<(), InputError> {
        match self.library.get(name) {
            Some(_) => Ok(()),
            None => Err(InputError::field("type", format!("unknown type `{name}`: not in the scene's library"))),
        }
    }

    /// Parses and validates an `assembly-scene/1` document.
    pub fn from_json_str(text: &str) -> Result<Scene, InputError> {
        let json: SceneJson = InputError::from_json(text)?;
        Scene::from_json(&json)
    }

    pub fn from_json(json: &SceneJson) -> Result<Scene, InputError> {
        if json.format != SCENE_FORMAT {
            return Err(InputError::field("format", format!("is `{}`, expected `{SCENE_FORMAT}`", json.format)));
        }
        let library = Library::from_json(&json.library).map_err(|e| e.within("library"))?;
        let layout = json
            .layout
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let at = |f: &str| format!("layout[{i}].{f}");
                let pose = Pose::from_json(&p.pose).map_err(|e| e.within(&at("pose")))?;
                let id = Name::new(&p.id).map_err(|r| InputError::field(at("id"), r))?;
                let type_name = Name::new(&p.type_name).map_err(|r| InputError::field(at("type"), r))?;
                Ok(LayoutPrimitive { id, type_name, pose })
            })
            .collect::<Result<Vec<_>, InputError>>()?;
        let target = json
            .target
            .iter()
            .enumerate()
            .map(|(i, d)| {
                let pose = Pose::from_json(&d.pose).map_err(|e| e.within(&format!("target[{i}].pose")))?;
                let type_name =
                    Name::new(&d.type_name).map_err(|r| InputError::field(format!("target[{i}].type"), r))?;
                Ok(Detection { type_name, score: d.score, pose })
            })
            .collect::<Result<Vec<_>, InputError>>()?;
        let camera = json.camera.as_ref().map(|c| Camera::from_json(c).map_err(|e| e.within("camera"))).transpose()?;
        let foreground = json
            .foreground
            .as_ref()
            .map(|m| Foreground::from_json(m).map_err(|e| e.within("foreground")))
            .transpose()?;
        Scene {
            name: json.name.clone(),
            table_z: json.table_z,
            epsilon_m: json.epsilon_m,
            library,
            layout,
            target,
            camera,
            foreground,
        }
        .validated()
    }

    pub fn to_json(&self) -> SceneJson {
        SceneJson {
            format: SCENE_FORMAT.into(),
            name: self.name.clone(),
            table_z: self.table_z,
            epsilon_m: self.epsilon_m,
            library: self.library.to_json(),
            layout: self
                .layout
                .iter()
                .map(|p| LayoutJson {
                    id: p.id.to_string(),
                    type_name: p.type_name.to_string(),
                    pose: p.pose.to_json(),
                })
                .collect(),
            target: self
                .target
                .iter()
                .map(|d| DetectionJson { type_name: d.type_name.to_string(), score: d.score, pose: d.pose.to_json() })
                .collect(),
            camera: self.camera.as_ref().map(Camera::to_json),
            foreground: self.foreground.as_ref().map(Foreground::to_json),
        }
    }

    /// The scene written as pretty JSON, as stored in files.
    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(&self.to_json()).unwrap_or_default()
    }

    /// The content hash: the same scene gives the same id in every process and run.
    pub fn id(&self) -> ContentId {
        ContentId::of(&self.to_json())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub const ARCH: &str = r#"{
      "format": "assembly-scene/1", "name": "arch-3", "table_z": 0.0, "epsilon_m": 0.01,
      "library": [ {"type": "brick-80", "size": [0.08, 0.04, 0.03], "mass_kg": 0.05, "bop_obj_id": 7},
                   {"type": "pillar", "size": [0.03, 0.03, 0.06], "mass_kg": 0.04} ],
      "layout": [ {"id": "L0", "type": "pillar", "pose": {"position": [0.4, -0.3, 0.03], "quat_xyzw": [0, 0, 0, 1]}},
                  {"id": "L1", "type": "pillar", "pose": {"position": [0.45, -0.3, 0.03], "quat_xyzw": [0, 0, 0, 1]}},
                  {"id": "L2", "type": "brick-80", "pose": {"position": [0.5, -0.3, 0.015], "quat_xyzw": [0, 0, 0, 1]}} ],
      "target": [ {"type": "brick-80", "score": 0.99, "pose": {"position": [0.5, 0.2, 0.075], "quat_xyzw": [0, 0, 0.7071068, 0.7071068]}} ]
    }"#;

    #[test]
    fn reads_and_round_trips() {
        let scene = Scene::from_json_str(ARCH).unwrap();
        assert_eq!(scene.layout.len(), 3);
        assert_eq!(scene.target[0].type_name, "brick-80");
        let again = Scene::from_json_str(&scene.to_json_string()).unwrap();
        assert_eq!(again, scene);
        assert_eq!(again.id(), scene.id());
    }

    #[test]
    fn id_follows_content_not_formatting() {
        let a = Scene::from_json_str(ARCH).unwrap();
        let b = Scene::from_json_str(&ARCH.replace(", \"epsilon_m\"", ",\n\n  \"epsilon_m\"")).unwrap();
        assert_eq!(a.id(), b.id());
        let c = Scene::from_json_str(&ARCH.replace("0.99", "0.98")).unwrap();
        assert_ne!(a.id(), c.id());
    }

    #[test]
    fn rejects_what_the_planner_cannot_use() {
        let cases = [
            (ARCH.replace("\"id\": \"L1\"", "\"id\": \"L0\""), "layout[1].id", "twice"),
            (
                ARCH.replace("\"type\": \"brick-80\", \"score\"", "\"type\": \"brick-90\", \"score\""),
                "target[0].type",
                "unknown",
            ),
            (ARCH.replace("0.99", "-0.5"), "target[0].score", "≥ 0"),
            (ARCH.replace("[0.03, 0.03, 0.06]", "[0.03, 0.0, 0.06]"), "library[1].size[1]", "greater than 0"),
            (ARCH.replace("assembly-scene/1", "assembly-scene/2"), "format", "expected"),
            (ARCH.replace("\"epsilon_m\": 0.01", "\"epsilon_m\": 0"), "epsilon_m", "greater than 0"),
        ];
        for (text, field, reason) in cases {
            let e = Scene::from_json_str(&text).unwrap_err();
            assert_eq!(e.field.as_deref(), Some(field), "{e}");
            assert!(e.reason.contains(reason), "{e}");
        }
        let empty = ARCH.split("\"layout\"").next().unwrap().to_owned() + "\"layout\": [], \"target\": []}";
        assert_eq!(Scene::from_json_str(&empty).unwrap_err().field.as_deref(), Some("layout"));
    }
}
