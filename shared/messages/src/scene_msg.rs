//! `cell/scene`: the scene id, library, layout primitives and target detections.

use bytemuck::{NoUninit, Zeroable};
use copycell_model::{Camera, ContentId, Detection, Foreground, LayoutPrimitive, Library, PrimitiveType, Scene};
use iceoryx2::prelude::ZeroCopySend;
use nalgebra::{IsometryMatrix3, Matrix3, Vector3};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::fixed_str::FixedStr;
use crate::header::Header;
use crate::pose_msg::PoseMsg;
use crate::{MessageError, check_count, stored_count};

pub const MAX_LIBRARY: usize = 64;
pub const MAX_LAYOUT: usize = 64;
pub const MAX_DETECTIONS: usize = 64;
/// Words of the foreground mask: [`copycell_model::foreground::MAX_CELLS`] cells, 64 a word.
pub const MASK_WORDS: usize = copycell_model::foreground::MAX_CELLS / 64;

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema, NoUninit)]
#[repr(C)]
pub struct LibraryEntryMsg {
    pub type_name: FixedStr<32>,
    pub has_bop_obj_id: u32,
    pub bop_obj_id: u32,
    pub size: [f64; 3],
    pub mass_kg: f64,
    pub model_center: [f64; 3],
}

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema, NoUninit)]
#[repr(C)]
pub struct LayoutMsg {
    pub id: FixedStr<32>,
    pub type_name: FixedStr<32>,
    pub pose: PoseMsg,
}

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema, NoUninit)]
#[repr(C)]
pub struct DetectionMsg {
    pub type_name: FixedStr<32>,
    pub score: f64,
    pub pose: PoseMsg,
}

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct CameraMsg {
    /// Row-major rotation of `T_world_camera`.
    pub rotation: [f64; 9],
    pub translation: [f64; 3],
    /// Row-major intrinsics.
    pub k: [f64; 9],
    pub width: u32,
    pub height: u32,
}

/// The target image's foreground mask ([`Foreground`]): present when `cell_px` is not 0.
#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
pub struct ForegroundMsg {
    pub cell_px: u32,
    pub cols: u32,
    pub rows: u32,
    pub _pad: u32,
    /// One bit per cell, row-major from the top left; unused words (all zero) are left out
    /// of the JSON form.
    #[serde(with = "crate::json::trimmed")]
    #[schemars(with = "Vec<u64>", length(max = MASK_WORDS))]
    pub words: [u64; MASK_WORDS],
}

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
#[type_name("copycell::SceneMsg")]
pub struct SceneMsg {
    pub header: Header,
    /// The content hash of the scene ([`Scene::id`]).
    pub scene_id: u64,
    pub name: FixedStr<64>,
    pub table_z: f64,
    pub epsilon_m: f64,
    pub library_len: u32,
    pub layout_len: u32,
    pub target_len: u32,
    pub has_camera: u32,
    pub camera: CameraMsg,
    pub foreground: ForegroundMsg,
    /// Unused slots (all zero) are left out of the JSON form.
    #[serde(with = "crate::json::trimmed")]
    #[schemars(with = "Vec<LibraryEntryMsg>", length(max = MAX_LIBRARY))]
    pub library: [LibraryEntryMsg; MAX_LIBRARY],
    /// Unused slots (all zero) are left out of the JSON form.
    #[serde(with = "crate::json::trimmed")]
    #[schemars(with = "Vec<LayoutMsg>", length(max = MAX_LAYOUT))]
    pub layout: [LayoutMsg; MAX_LAYOUT],
    /// Unused slots (all zero) are left out of the JSON form.
    #[serde(with = "crate::json::trimmed")]
    #[schemars(with = "Vec<DetectionMsg>", length(max = MAX_DETECTIONS))]
    pub target: [DetectionMsg; MAX_DETECTIONS],
}

message!(SceneMsg, version 2, "scene");

impl SceneMsg {
    /// Writes `scene` and its content id ([`Scene::id`], computed once by the caller:
    /// hashing is far slower than the copy) into a zeroed message.
    pub fn fill(&mut self, scene: &Scene, id: ContentId) -> Result<(), MessageError> {
        check_count("library", scene.library.len(), MAX_LIBRARY)?;
        check_count("layout", scene.layout.len(), MAX_LAYOUT)?;
        check_count("target", scene.target.len(), MAX_DETECTIONS)?;
        self.scene_id = id.0;
        self.name.set(&scene.name, || "name".into())?;
        self.table_z = scene.table_z;
        self.epsilon_m = scene.epsilon_m;
        self.library_len = scene.library.len() as u32;
        for (slot, t) in self.library.iter_mut().zip(scene.library.types()) {
            slot.type_name.set_name(&t.name);
            slot.has_bop_obj_id = u32::from(t.bop_obj_id.is_some());
            slot.bop_obj_id = t.bop_obj_id.unwrap_or(0);
            slot.size = t.size.into();
            slot.mass_kg = t.mass_kg;
            slot.model_center = t.model_center.into();
        }
        self.layout_len = scene.layout.len() as u32;
        for (slot, p) in self.layout.iter_mut().zip(&scene.layout) {
            slot.id.set_name(&p.id);
            slot.type_name.set_name(&p.type_name);
            slot.pose = PoseMsg::from_pose(&p.pose);
        }
        self.target_len = scene.target.len() as u32;
        for (slot, d) in self.target.iter_mut().zip(&scene.target) {
            slot.type_name.set_name(&d.type_name);
            slot.score = d.score;
            slot.pose = PoseMsg::from_pose(&d.pose);
        }
        self.has_camera = u32::from(scene.camera.is_some());
        if let Some(c) = &scene.camera {
            let r = c.t_world_camera.rotation.matrix();
            self.camera = CameraMsg {
                rotation: std::array::from_fn(|i| r[(i / 3, i % 3)]),
                translation: c.t_world_camera.translation.vector.into(),
                k: std::array::from_fn(|i| c.k[(i / 3, i % 3)]),
                width: c.width,
                height: c.height,
            };
        }
        if let Some(mask) = &scene.foreground {
            let words = mask.words();
            check_count("foreground words", words.len(), MASK_WORDS)?;
            let f = &mut self.foreground;
            (f.cell_px, f.cols, f.rows) = (mask.cell_px, mask.cols, mask.rows);
            f.words[..words.len()].copy_from_slice(words);
        }
        Ok(())
    }

    pub fn scene_id(&self) -> ContentId {
        ContentId(self.scene_id)
    }

    /// The scene carried, validated like a scene file.
    pub fn to_domain(&self) -> Result<Scene, MessageError> {
        let library = self.library[..stored_count("library", self.library_len, MAX_LIBRARY)?]
            .iter()
            .map(|e| {
                Ok(PrimitiveType {
                    name: e.type_name.name(|| "library type".into())?,
                    size: Vector3::from(e.size),
                    mass_kg: e.mass_kg,
                    bop_obj_id: (e.has_bop_obj_id != 0).then_some(e.bop_obj_id),
                    model_center: Vector3::from(e.model_center),
                })
            })
            .collect::<Result<Vec<_>, MessageError>>()?;
        let library = Library::new(library).map_err(|e| MessageError::invalid("library", e.to_string()))?;
        let layout = self.layout[..stored_count("layout", self.layout_len, MAX_LAYOUT)?]
            .iter()
            .map(|p| {
                Ok(LayoutPrimitive {
                    id: p.id.name(|| "layout id".into())?,
                    type_name: p.type_name.name(|| "layout type".into())?,
                    pose: p.pose.to_pose(|| "layout pose".into())?,
                })
            })
            .collect::<Result<Vec<_>, MessageError>>()?;
        let target = self.target[..stored_count("target", self.target_len, MAX_DETECTIONS)?]
            .iter()
            .map(|d| {
                Ok(Detection {
                    type_name: d.type_name.name(|| "target type".into())?,
                    score: d.score,
                    pose: d.pose.to_pose(|| "target pose".into())?,
                })
            })
            .collect::<Result<Vec<_>, MessageError>>()?;
        let camera = if self.has_camera != 0 {
            let c = &self.camera;
            let k = Matrix3::from_fn(|i, j| c.k[i * 3 + j]);
            Camera::check_intrinsics(&k, c.width, c.height)
                .map_err(|e| MessageError::invalid("camera", e.to_string()))?;
            let r = Matrix3::from_fn(|i, j| c.rotation[i * 3 + j]);
            let rotation =
                copycell_model::pose::proper_rotation(&r).map_err(|e| MessageError::invalid("camera rotation", e))?;
            if !c.translation.iter().all(|v| v.is_finite()) {
                return Err(MessageError::invalid("camera translation", "not finite"));
            }
            let t_world_camera = IsometryMatrix3::from_parts(Vector3::from(c.translation).into(), rotation);
            Some(Camera { t_world_camera, k, width: c.width, height: c.height })
        } else {
            None
        };
        let f = &self.foreground;
        let foreground = (f.cell_px != 0)
            .then(|| Foreground::from_words(f.cell_px, f.cols, f.rows, &f.words))
            .transpose()
            .map_err(|e| MessageError::invalid("foreground", e.to_string()))?;
        let scene = Scene {
            name: self.name.to_string(|| "name".into())?,
            table_z: self.table_z,
            epsilon_m: self.epsilon_m,
            library,
            layout,
            target,
            camera,
            foreground,
        };
        scene.validate().map_err(|e| MessageError::invalid("scene", e.to_string()))?;
        Ok(scene)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::zeroed;
    use copycell_model::samples::scene;

    #[test]
    fn round_trip_is_exact() {
        for (n, cam) in [(1, false), (10, true), (MAX_LAYOUT, true)] {
            let s = scene(n, cam);
            let mut msg = zeroed::<SceneMsg>();
            msg.fill(&s, s.id()).unwrap();
            assert_eq!(msg.to_domain().unwrap(), s);
            assert_eq!(msg.scene_id(), s.id());
        }
    }

    #[test]
    fn a_foreground_mask_travels_exactly_and_a_corrupt_one_is_refused() {
        let mut s = scene(4, true);
        let camera = s.camera.clone().unwrap();
        let mut mask = Foreground::for_camera(&camera, 4).unwrap();
        for (c, r) in [(0, 0), (17, 3), (179, 134), (90, 70)] {
            mask.set(c, r, true);
        }
        s.foreground = Some(mask);
        let mut msg = zeroed::<SceneMsg>();
        msg.fill(&s, s.id()).unwrap();
        assert_eq!(msg.to_domain().unwrap(), s);
        // A bit past the grid's last cell, or a grid that does not cover the image.
        let mut bad = msg.clone();
        bad.foreground.words[MASK_WORDS - 1] = 1;
        assert!(bad.to_domain().is_err());
        let mut bad = msg.clone();
        bad.foreground.cols = 10;
        assert!(bad.to_domain().is_err());
    }

    #[test]
    fn refuses_what_does_not_fit() {
        let mut msg = zeroed::<SceneMsg>();
        assert!(matches!(
            msg.fill(&scene(MAX_LAYOUT + 1, false), ContentId(1)),
            Err(MessageError::TooMany { what: "layout", .. })
        ));
        let mut s = scene(2, false);
        s.name = "a-scene-name-longer-than-the-sixty-four-bytes-a-scene-message-holds-for-it".into();
        assert!(matches!(msg.fill(&s, ContentId(1)), Err(MessageError::TooLong { .. })));
    }

    #[test]
    fn rejects_corrupt_messages() {
        let mut msg = zeroed::<SceneMsg>();
        msg.fill(&scene(3, false), ContentId(1)).unwrap();
        msg.layout_len = 65;
        assert!(msg.to_domain().is_err());
        msg.layout_len = 3;
        msg.layout[1].pose.quat_xyzw = [0.0, 0.0, 0.0, 2.0];
        assert!(msg.to_domain().is_err());
        assert!(zeroed::<SceneMsg>().to_domain().is_err(), "an all-zero scene is not a scene");
    }
}
