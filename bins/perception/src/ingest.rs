//! From estimates to a world-frame scene: transform, score filter, type mapping, merging
//! of duplicates, layout ids.
//!
//! Every estimate is checked (proper rotation, finite numbers) whatever its score; the
//! score filter then drops weak ones before their types are looked up, so an unknown
//! `obj_id` is only an error on an estimate that would have been used.

use copycell_model::pose::rotation_from_matrix;
use copycell_model::{Camera, Detection, Foreground, InputError, LayoutPrimitive, Library, Name, Pose, Scene};
use nalgebra::{Isometry3, Translation3};

use crate::input_file::EstimateFile;

/// More kept estimates than this in one file is not an image of a stack (and merging them,
/// pairwise, would take too long).
pub const MAX_ESTIMATES: usize = 4096;

/// What the scene is built with besides the estimates.
#[derive(Clone, Debug)]
pub struct IngestSettings {
    /// Estimates scoring below this are dropped.
    pub threshold: f64,
    pub table_z: f64,
    pub epsilon_m: f64,
    pub name: String,
}

/// Which list of a scene an estimate file provides.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    Target,
    Layout,
}

impl Role {
    fn name(self) -> &'static str {
        match self {
            Role::Target => "target",
            Role::Layout => "layout",
        }
    }
}

/// One estimate in the world frame, of a library type.
#[derive(Clone, Debug, PartialEq)]
pub struct WorldEstimate {
    /// Where it came from (`line 4`, `objects[2]`, `[3]`), for messages.
    pub origin: String,
    pub type_name: Name,
    pub score: f64,
    pub pose: Pose,
    pub id: Option<Name>,
}

/// One estimate as read, before the score filter and the type lookup.
struct Raw<'a> {
    /// Where it is in its file.
    at: At,
    label: Label<'a>,
    score: f64,
    /// The pose in the world frame: of the estimator's model frame if `model_frame`, else of
    /// the box centre already.
    pose: Isometry3<f64>,
    model_frame: bool,
    id: Option<Name>,
}

enum At {
    /// A line of a CSV (the type is in its `obj_id` column).
    Line(usize),
    /// An entry of a JSON document, e.g. `objects[3]`, whose type is in field `field`.
    Entry { entry: String, field: &'static str },
}

enum Label<'a> {
    /// A BOP `obj_id`.
    BopId(u32),
    /// A type name or a BOP label (`obj_000007`).
    Name(&'a str),
}

/// Puts one estimate file's estimates into the world frame, keeps those at or above the
/// threshold, maps them to library types, and merges duplicates.
pub fn world_estimates(
    file: &EstimateFile,
    camera: Option<&Camera>,
    library: &Library,
    threshold: f64,
    role: Role,
) -> Result<Vec<WorldEstimate>, InputError> {
    let camera = || {
        camera.ok_or_else(|| {
            InputError::whole(format!(
                "{} estimates are in a camera frame: the {} file needs its camera (--{}-camera)",
                file.kind(),
                role.name(),
                role.name()
            ))
        })
    };
    let raw: Vec<Raw> = match file {
        EstimateFile::Bop(rows) => {
            let camera = camera()?;
            rows.iter()
                .map(|row| {
                    // Checked whatever the score: a broken rotation means a broken producer.
                    let rotation =
                        rotation_from_matrix(&row.r).map_err(|r| InputError::line(row.line, Some("R"), r))?;
                    let in_camera = Isometry3::from_parts(Translation3::from(row.t_mm / 1000.0), rotation);
                    Ok(Raw {
                        at: At::Line(row.line),
                        label: Label::BopId(row.obj_id),
                        score: row.score,
                        pose: camera.to_world(&in_camera),
                        model_frame: true,
                        id: None,
                    })
                })
                .collect::<Result<_, InputError>>()?
        }
        EstimateFile::CosyPose(objects) => {
            let camera = camera()?;
            objects
                .iter()
                .map(|o| Raw {
                    at: At::Entry { entry: format!("objects[{}]", o.index), field: "label" },
                    label: Label::Name(&o.label),
                    score: o.score,
                    pose: camera.to_world(&o.t_camera_object),
                    model_frame: true,
                    id: None,
                })
                .collect()
        }
        EstimateFile::LayoutEntries(entries) => entries
            .iter()
            .map(|e| Raw {
                at: At::Entry { entry: format!("[{}]", e.index), field: "type" },
                label: Label::Name(&e.type_label),
                score: e.score,
                pose: e.pose.0,
                model_frame: false,
                id: e.id,
            })
            .collect(),
        EstimateFile::Scene(scene) => match role {
            Role::Target => scene
                .target
                .iter()
                .enumerate()
                .map(|(i, d)| Raw {
                    at: At::Entry { entry: format!("target[{i}]"), field: "type" },
                    label: Label::Name(&d.type_name),
                    score: d.score,
                    pose: d.pose.0,
                    model_frame: false,
                    id: None,
                })
                .collect(),
            // Layout primitives carry no score: every one is used.
            Role::Layout => scene
                .layout
                .iter()
                .enumerate()
                .map(|(i, p)| Raw {
                    at: At::Entry { entry: format!("layout[{i}]"), field: "type" },
                    label: Label::Name(&p.type_name),
                    score: f64::INFINITY,
                    pose: p.pose.0,
                    model_frame: false,
                    id: Some(p.id),
                })
                .collect(),
        },
    };

    let mut kept = Vec::with_capacity(raw.len());
    let used = raw.iter().filter(|r| r.score >= threshold).count();
    if used > MAX_ESTIMATES {
        return Err(InputError::whole(format!(
            "{used} estimates score at least {threshold}; one image holds at most {MAX_ESTIMATES} (is this the right file?)"
        )));
    }
    for r in raw.into_iter().filter(|r| r.score >= threshold) {
        let found = match r.label {
            Label::BopId(id) => library.by_bop_id(id),
            Label::Name(name) => library.by_label(name),
        };
        let t = found.ok_or_else(|| {
            let what = match r.label {
                Label::BopId(id) => format!("obj_id {id}"),
                Label::Name(name) => format!("`{name}`"),
            };
            let reason = format!("{what} is not in the library ({})", known_ids(library));
            match &r.at {
                At::Line(line) => InputError::line(*line, Some("obj_id"), reason),
                At::Entry { entry, field } => InputError::field(format!("{entry}.{field}"), reason),
            }
        })?;
        let pose = if r.model_frame { r.pose * Translation3::from(t.model_center) } else { r.pose };
        kept.push(WorldEstimate {
            origin: match &r.at {
                At::Line(line) => format!("line {line}"),
                At::Entry { entry, .. } => entry.clone(),
            },
            type_name: t.name,
            score: r.score.min(1.0),
            pose: Pose(pose),
            id: r.id,
        });
    }
    Ok(merge_duplicates(kept, library))
}

fn known_ids(library: &Library) -> String {
    let known: Vec<String> = library
        .types()
        .iter()
        .map(|t| match t.bop_obj_id {
            Some(id) => format!("{id} = {}", t.name),
            None => t.name.to_string(),
        })
        .collect();
    format!("known: {}", known.join(", "))
}

/// Merges estimates of one primitive: same type, centres closer than half its smallest
/// size. The merged estimate keeps the place of the first one in file order and the pose
/// and score of the best-scoring one.
pub fn merge_duplicates(estimates: Vec<WorldEstimate>, library: &Library) -> Vec<WorldEstimate> {
    let mut merged: Vec<WorldEstimate> = Vec::with_capacity(estimates.len());
    for e in estimates {
        let radius = library.get(&e.type_name).map_or(0.0, |t| t.smallest_size() / 2.0);
        let twin = merged.iter_mut().find(|k| {
            k.type_name == e.type_name
                && k.id.is_none()
                && e.id.is_none()
                && (k.pose.position() - e.pose.position()).norm() < radius
        });
        match twin {
            Some(k) => {
                tracing::debug!("{} duplicates {}: merged", e.origin, k.origin);
                if e.score > k.score {
                    k.score = e.score;
                    k.pose = e.pose;
                }
            }
            None => merged.push(e),
        }
    }
    merged
}

/// Target detections, in file order.
pub fn detections(estimates: &[WorldEstimate]) -> Vec<Detection> {
    estimates.iter().map(|e| Detection { type_name: e.type_name, score: e.score, pose: e.pose }).collect()
}

/// Layout primitives with stable ids: the file's ids, else `L0`, `L1`, … in file order.
pub fn layout(estimates: &[WorldEstimate]) -> Result<Vec<LayoutPrimitive>, InputError> {
    let mut out: Vec<LayoutPrimitive> = Vec::with_capacity(estimates.len());
    let mut ids = std::collections::HashMap::with_capacity(estimates.len());
    for (i, e) in estimates.iter().enumerate() {
        let id = match e.id {
            Some(id) => id,
            None => Name::new(&format!("L{i}")).map_err(|r| InputError::field(format!("{}.id", e.origin), r))?,
        };
        if let Some(prev) = ids.insert(id, i) {
            return Err(InputError::field(
                format!("{}.id", e.origin),
                format!("layout id `{id}` is used twice (also by {})", estimates[prev].origin),
            ));
        }
        out.push(LayoutPrimitive { id, type_name: e.type_name, pose: e.pose });
    }
    Ok(out)
}

/// Assembles and validates the scene.
pub fn scene(
    library: Library,
    layout: Vec<LayoutPrimitive>,
    target: Vec<Detection>,
    camera: Option<Camera>,
    foreground: Option<Foreground>,
    settings: &IngestSettings,
) -> Result<Scene, InputError> {
    Scene {
        name: settings.name.clone(),
        table_z: settings.table_z,
        epsilon_m: settings.epsilon_m,
        library,
        layout,
        target,
        camera,
        foreground,
    }
    .validated()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bop_csv;
    use copycell_model::library::LibraryEntryJson;
    use nalgebra::{Matrix3, Vector3};

    fn library() -> Library {
        Library::from_json(&[
            LibraryEntryJson {
                type_name: "brick-80".into(),
                size: [0.08, 0.04, 0.03],
                mass_kg: 0.05,
                bop_obj_id: Some(7),
                model_center: None,
            },
            LibraryEntryJson {
                type_name: "cube".parse().unwrap(),
                size: [0.04, 0.04, 0.04],
                mass_kg: 0.04,
                bop_obj_id: Some(3),
                model_center: Some([0.0, 0.0, 0.02]),
            },
        ])
        .unwrap()
    }

    /// A camera 1 m above the origin, looking straight down.
    fn camera() -> Camera {
        let r = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
        Camera {
            t_world_camera: nalgebra::IsometryMatrix3::from_parts(
                Translation3::new(0.0, 0.0, 1.0),
                copycell_model::pose::proper_rotation(&r).unwrap(),
            ),
            k: Matrix3::new(600.0, 0.0, 360.0, 0.0, 600.0, 270.0, 0.0, 0.0, 1.0),
            width: 720,
            height: 540,
        }
    }

    fn estimates(csv: &str, threshold: f64) -> Result<Vec<WorldEstimate>, InputError> {
        let file = EstimateFile::Bop(bop_csv::parse(csv).unwrap());
        world_estimates(&file, Some(&camera()), &library(), threshold, Role::Target)
    }

    const DOWN: &str = "1 0 0 0 -1 0 0 0 -1";

    #[test]
    fn transforms_into_the_world_frame() {
        // 985 mm below the camera = 15 mm above the table; model frame = box centre.
        let e = estimates(&format!("1,1,7,0.99,{DOWN},100 -200 985,-1"), 0.95).unwrap();
        assert!((e[0].pose.position() - Vector3::new(0.1, 0.2, 0.015)).norm() < 1e-12, "{:?}", e[0].pose);
        assert!(e[0].pose.rotation().angle() < 1e-9, "camera-down · model-down = upright");
        // The cube's model origin sits 2 cm below its box centre.
        let e = estimates(&format!("1,1,3,0.99,{DOWN},0 0 1000,-1"), 0.95).unwrap();
        assert!((e[0].pose.position() - Vector3::new(0.0, 0.0, 0.02)).norm() < 1e-12, "{:?}", e[0].pose);
    }

    #[test]
    fn filters_by_score_then_maps_types() {
        let csv = format!(
            "1,1,7,0.99,{DOWN},0 0 985,-1\n1,1,7,0.5,{DOWN},300 0 985,-1\n1,1,99,0.2,{DOWN},0 0 985,-1\n1,1,7,0.95,{DOWN},-300 0 985,-1\n"
        );
        let e = estimates(&csv, 0.95).unwrap();
        assert_eq!(e.len(), 2, "below-threshold estimates (even of unknown ids) are dropped");
        assert_eq!(e[1].origin, "line 4", "file order is kept");
        let err = estimates(&format!("1,1,99,0.99,{DOWN},0 0 985,-1"), 0.95).unwrap_err();
        assert_eq!((err.line, err.field.as_deref()), (Some(1), Some("obj_id")));
        assert!(err.reason.contains("7 = brick-80"), "{err}");
    }

    #[test]
    fn rejects_improper_rotations_whatever_the_score() {
        let err = estimates("1,1,7,0.1,1 0 0 0 1 0 0 0 -1,0 0 985,-1", 0.95).unwrap_err();
        assert_eq!(err.field.as_deref(), Some("R"));
        let err = estimates("1,1,7,0.99,1 0.1 0 0 1 0 0 0 1,0 0 985,-1", 0.95).unwrap_err();
        assert!(err.reason.contains("orthonormal"), "{err}");
    }

    #[test]
    fn merges_duplicates_keeping_order_and_the_best_pose() {
        // Two estimates of one brick 5 mm apart (< 15 mm), a cube in between, a far brick.
        let csv = format!(
            "1,1,7,0.96,{DOWN},0 0 985,-1\n1,1,3,0.99,{DOWN},0 0 1000,-1\n1,1,7,0.99,{DOWN},5 0 985,-1\n1,1,7,0.97,{DOWN},100 0 985,-1\n"
        );
        let e = estimates(&csv, 0.95).unwrap();
        let types: Vec<_> = e.iter().map(|e| e.type_name.as_str()).collect();
        assert_eq!(types, ["brick-80", "cube", "brick-80"]);
        assert_eq!(e[0].score, 0.99);
        assert!((e[0].pose.position().x - 0.005).abs() < 1e-12, "pose of the better estimate");
    }

    #[test]
    fn layout_ids_are_stable_and_unique() {
        let est = |id: Option<&str>| WorldEstimate {
            origin: "[0]".into(),
            type_name: "cube".parse().unwrap(),
            score: 1.0,
            pose: Pose::identity(),
            id: id.map(|i| i.parse().unwrap()),
        };
        let l = layout(&[est(None), est(None)]).unwrap();
        assert_eq!((l[0].id.as_str(), l[1].id.as_str()), ("L0", "L1"));
        let err = layout(&[est(Some("a")), est(Some("a"))]).unwrap_err();
        assert!(err.reason.contains("used twice"), "{err}");
        let err = layout(&[est(Some("L1")), est(None)]).unwrap_err();
        assert!(err.reason.contains("`L1`"), "{err}");
    }

    #[test]
    fn refuses_files_with_more_estimates_than_an_image_holds() {
        let row = format!("1,1,7,0.99,{DOWN},0 0 985,-1\n");
        let err = estimates(&row.repeat(MAX_ESTIMATES + 1), 0.95).unwrap_err();
        assert!(err.reason.contains("at most 4096"), "{err}");
        assert_eq!(estimates(&row.repeat(MAX_ESTIMATES + 1), 0.999).unwrap().len(), 0, "weak estimates do not count");
    }

    #[test]
    fn camera_frame_estimates_need_a_camera() {
        let file = EstimateFile::Bop(bop_csv::parse(&format!("1,1,7,0.99,{DOWN},0 0 985,-1")).unwrap());
        let err = world_estimates(&file, None, &library(), 0.95, Role::Layout).unwrap_err();
        assert!(err.reason.contains("--layout-camera"), "{err}");
    }
}
