//! The primitives a simulated robot handles: where each one is, and whether it lies on the
//! table as laid out, is held, was placed, or was dropped. A grasp attaches the primitive
//! between the fingers; a release leaves it where it is, standing if something is under its
//! centre of mass, dropped otherwise. The state is written to a file after every change
//! (`copycell-mock-world/1`), for the cell's build report and end-to-end checks, and so a
//! restarted mock remembers what it built.

use std::path::Path;

use copycell_config::durable::write_atomic;
use copycell_model::{ContentId, Name, Pose, Scene};
use nalgebra::{Isometry3, Vector3};
use serde_json::json;

/// How far a face may be from the one it rests on, or the grasp point from the box (m).
const CONTACT_M: f64 = 0.003;

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Where {
    /// Where the layout put it, not moved yet.
    Table,
    Held,
    /// Released onto something that carries it.
    Placed,
    /// Released with nothing under its centre of mass.
    Dropped,
}

impl Where {
    pub fn name(self) -> &'static str {
        match self {
            Where::Table => "table",
            Where::Held => "held",
            Where::Placed => "placed",
            Where::Dropped => "dropped",
        }
    }

    fn parse(text: &str) -> Option<Where> {
        [Where::Table, Where::Held, Where::Placed, Where::Dropped].into_iter().find(|w| w.name() == text)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct SimPrimitive {
    pub id: Name,
    pub type_name: Name,
    /// Full extent along its own axes (m).
    pub size: Vector3<f64>,
    pub pose: Isometry3<f64>,
    pub at: Where,
    /// How many times the gripper has picked it up (a copy picks each primitive once).
    pub picks: u32,
}

impl SimPrimitive {
    /// Whether `p` (world) lies inside the box, within `tolerance`.
    fn contains(&self, p: &Vector3<f64>, tolerance: f64) -> bool {
        let local = self.pose.inverse_transform_point(&(*p).into());
        (0..3).all(|k| local[k].abs() <= self.size[k] / 2.0 + tolerance)
    }

    /// The box's extent along the world direction `dir` (a unit vector), as fingers closing
    /// along it meet it.
    pub fn extent_along(&self, dir: &Vector3<f64>) -> f64 {
        let r = self.pose.rotation.to_rotation_matrix();
        (0..3).map(|k| r.matrix().column(k).dot(dir).abs() * self.size[k]).sum()
    }

    /// The world-axis half extents (the primitives stay upright, yaw 0 or 90°).
    fn half(&self) -> Vector3<f64> {
        let r = self.pose.rotation.to_rotation_matrix();
        let m = r.matrix().abs();
        m * self.size / 2.0
    }

    fn bottom(&self) -> f64 {
        self.pose.translation.z - self.half().z
    }

    fn top(&self) -> f64 {
        self.pose.translation.z + self.half().z
    }
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct World {
    /// The scene whose layout was put on the table (`None`: nothing laid out yet).
    pub scene: Option<ContentId>,
    /// The plan whose build it was laid out for.
    pub build: Option<ContentId>,
    pub prims: Vec<SimPrimitive>,
    pub table_z: f64,
    /// Where the arm and the fingers were when the world was saved: a restarted mock starts
    /// there, holding what it held, as a real arm outlives its driver.
    pub arm: Option<ArmState>,
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmState {
    pub q: [f64; 6],
    pub gripper_width_m: f64,
}

/// What a release did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Released {
    Placed,
    Dropped,
}

impl World {
    /// A world with the scene's layout primitives on the table, where the layout says.
    pub fn laid_out(scene: &Scene) -> World {
        let mut world = World { scene: Some(scene.id()), table_z: scene.table_z, ..World::default() };
        for p in &scene.layout {
            let Some(t) = scene.library.get(p.type_name.as_str()) else { continue };
            world.prims.push(SimPrimitive {
                id: p.id,
                type_name: p.type_name,
                size: t.size,
                pose: *p.pose.isometry(),
                at: Where::Table,
                picks: 0,
            });
        }
        world
    }

    /// The index of the primitive held, if one is.
    pub fn held(&self) -> Option<usize> {
        self.prims.iter().position(|p| p.at == Where::Held)
    }

    /// The primitive with layout id `id`.
    pub fn get(&self, id: &Name) -> Option<&SimPrimitive> {
        self.prims.iter().find(|p| p.id == *id)
    }

    /// The primitive not held whose box holds the point between the fingertips, if any.
    pub fn under_fingers(&self, tcp: &Vector3<f64>) -> Option<usize> {
        self.prims.iter().position(|p| p.at != Where::Held && p.contains(tcp, CONTACT_M))
    }

    /// Attaches primitive `i`; returns its pose in the flange frame.
    pub fn attach(&mut self, i: usize, flange: &Isometry3<f64>) -> Isometry3<f64> {
        self.prims[i].at = Where::Held;
        self.prims[i].picks += 1;
        flange.inverse() * self.prims[i].pose
    }

    /// Moves the held primitive with the flange.
    pub fn carry(&mut self, i: usize, flange: &Isometry3<f64>, in_flange: &Isometry3<f64>) {
        self.prims[i].pose = flange * in_flange;
    }

    /// Lets go of primitive `i` where it is: placed if the table or primitives whose tops
    /// touch its bottom reach under its centre of mass, dropped otherwise.
    pub fn release(&mut self, i: usize) -> Released {
        let me = self.prims[i].clone();
        let com = me.pose.translation.vector;
        let bottom = me.bottom();
        let on_table = (bottom - self.table_z).abs() <= CONTACT_M;
        // The contact patches with what is under it, as a bounding rectangle.
        let mut lo = Vector3::repeat(f64::INFINITY);
        let mut hi = Vector3::repeat(f64::NEG_INFINITY);
        for (j, p) in self.prims.iter().enumerate() {
            if j == i || p.at == Where::Held || (p.top() - bottom).abs() > CONTACT_M {
                continue;
            }
            let (a, b) = (me.half(), p.half());
            let (mc, pc) = (com, p.pose.translation.vector);
            let patch_lo = Vector3::new((mc.x - a.x).max(pc.x - b.x), (mc.y - a.y).max(pc.y - b.y), 0.0);
            let patch_hi = Vector3::new((mc.x + a.x).min(pc.x + b.x), (mc.y + a.y).min(pc.y + b.y), 0.0);
            if patch_lo.x < patch_hi.x && patch_lo.y < patch_hi.y {
                lo = lo.inf(&patch_lo);
                hi = hi.sup(&patch_hi);
            }
        }
        let carried = on_table || (lo.x <= com.x && com.x <= hi.x && lo.y <= com.y && com.y <= hi.y);
        let released = if carried { Released::Placed } else { Released::Dropped };
        self.prims[i].at = if carried { Where::Placed } else { Where::Dropped };
        released
    }

    /// The world as JSON: every primitive's pose and where it is.
    pub fn to_json(&self) -> serde_json::Value {
        let prims: Vec<serde_json::Value> = self
            .prims
            .iter()
            .map(|p| {
                json!({
                    "id": p.id.as_str(),
                    "type": p.type_name.as_str(),
                    "size": [p.size.x, p.size.y, p.size.z],
                    "pose": Pose(p.pose).to_json(),
                    "at": p.at.name(),
                    "picks": p.picks,
                })
            })
            .collect();
        let arm = self.arm.map(|a| json!({"q": a.q, "gripper_width_m": a.gripper_width_m}));
        let id = |c: Option<ContentId>| c.map(|c| c.to_string());
        json!({
            "format": "copycell-mock-world/1",
            "scene": id(self.scene),
            "build": id(self.build),
            "table_z": self.table_z,
            "primitives": prims,
            "arm": arm
        })
    }

    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        let text = serde_json::to_string_pretty(&self.to_json()).unwrap_or_default() + "\n";
        write_atomic(path, text.as_bytes())
    }

    /// Reads a world written by [`World::save`]; `None` if there is none, or (logged) if it
    /// does not read back: the caller starts afresh.
    pub fn load(path: &Path) -> Option<World> {
        match World::read(path) {
            Ok(w) => Some(w),
            Err(WorldError::Io { source, .. }) if source.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => {
                tracing::error!("{e}; starting from the layout");
                None
            }
        }
    }

    /// Reads a world written by [`World::save`], or says why it cannot.
    pub fn read(path: &Path) -> Result<World, WorldError> {
        let text = std::fs::read_to_string(path).map_err(|source| WorldError::Io { path: path.into(), source })?;
        let parsed = (|| -> Result<World, String> {
            let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| e.to_string())?;
            let table_z = v["table_z"].as_f64().ok_or("no table_z")?;
            let id = |field: &str| match &v[field] {
                serde_json::Value::Null => Ok(None),
                s => s.as_str().and_then(ContentId::parse).map(Some).ok_or(format!("{field} is not a 16-hex-digit id")),
            };
            let (scene, build) = (id("scene")?, id("build")?);
            let mut prims = Vec::new();
            for (k, p) in v["primitives"].as_array().ok_or("no primitives")?.iter().enumerate() {
                let field = |name: &str| p[name].as_str().ok_or(format!("primitives[{k}].{name} missing"));
                let size: Vec<f64> =
                    p["size"].as_array().map(|a| a.iter().filter_map(|x| x.as_f64()).collect()).unwrap_or_default();
                if size.len() != 3 {
                    return Err(format!("primitives[{k}].size is not 3 numbers"));
                }
                let pose: copycell_model::pose::PoseJson =
                    serde_json::from_value(p["pose"].clone()).map_err(|e| format!("primitives[{k}].pose: {e}"))?;
                let pose = Pose::from_json(&pose).map_err(|e| format!("primitives[{k}].pose: {e}"))?;
                prims.push(SimPrimitive {
                    id: Name::new(field("id")?).map_err(|e| format!("primitives[{k}].id: {e}"))?,
                    type_name: Name::new(field("type")?).map_err(|e| format!("primitives[{k}].type: {e}"))?,
                    size: Vector3::new(size[0], size[1], size[2]),
                    pose: *pose.isometry(),
                    // Held stays held when the arm's state was kept with it.
                    at: match Where::parse(field("at")?) {
                        Some(Where::Held) if v["arm"].is_null() => Where::Dropped,
                        Some(w) => w,
                        None => return Err(format!("primitives[{k}].at is not table, held, placed or dropped")),
                    },
                    picks: p["picks"].as_u64().and_then(|n| u32::try_from(n).ok()).unwrap_or(0),
                });
            }
            let arm = match &v["arm"] {
                serde_json::Value::Null => None,
                a => {
                    let q: Vec<f64> =
                        a["q"].as_array().map(|q| q.iter().filter_map(|x| x.as_f64()).collect()).unwrap_or_default();
                    let q: [f64; 6] = q.try_into().map_err(|_| "arm.q is not 6 numbers".to_string())?;
                    let gripper_width_m = a["gripper_width_m"].as_f64().ok_or("no arm.gripper_width_m")?;
                    Some(ArmState { q, gripper_width_m })
                }
            };
            Ok(World { scene, build, prims, table_z, arm })
        })();
        parsed.map_err(|reason| WorldError::Invalid { path: path.into(), reason })
    }
}

/// Why a world file does not read back.
#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error("{}: {source}", path.display())]
    Io { path: std::path::PathBuf, source: std::io::Error },
    #[error("{}: {reason}", path.display())]
    Invalid { path: std::path::PathBuf, reason: String },
}
