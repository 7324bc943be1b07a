//! The planning problem read off a scene: the primitives to place, the detections they may
//! match, and which detections are outliers from the start.
//!
//! Primitives of one type are identical boxes, so the search only ever moves the first
//! unplaced primitive of a type; which detection a primitive matches is part of each operator.

use copycell_geometry::{Grasp, WorldBox, manhattan};
use copycell_model::{Camera, ContentId, Name, Pose, Scene};
use nalgebra::{Vector2, Vector3};

use crate::evidence;
use crate::foreground_fit::MaskEvidence;
use crate::hand::Hand;
use crate::settings::Settings;

/// The most primitives, and detections, one problem holds (sets of them are 64-bit masks).
pub const MAX_PRIMITIVES: usize = 64;

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ProblemError {
    #[error("layout: {0} primitives; the planner handles at most {MAX_PRIMITIVES}")]
    TooManyPrimitives(usize),
    #[error("target: {0} detections; the planner handles at most {MAX_PRIMITIVES}")]
    TooManyDetections(usize),
    #[error("{at}: unknown type `{type_name}`: not in the scene's library")]
    UnknownType { at: String, type_name: Name },
    #[error("layout[{index}] (`{id}`, a {type_name}): the gripper cannot hold it: {reason}")]
    Ungraspable { index: usize, id: Name, type_name: Name, reason: String },
}

#[derive(Clone, Debug, PartialEq)]
pub struct TypeInfo {
    pub name: Name,
    /// Full extent along its own x, y, z (m).
    pub size: Vector3<f64>,
    pub mass_kg: f64,
    /// A square footprint: yaw 90° is the same box as yaw 0°.
    pub square: bool,
}

impl TypeInfo {
    /// The half extents along world x and y, and the half height.
    pub fn half(&self, rotated: bool) -> Vector3<f64> {
        WorldBox::primitive(&self.size, rotated, Vector3::zeros()).half
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Primitive {
    pub id: Name,
    pub ty: usize,
    pub pick: Pose,
}

/// A detection kept for matching.
#[derive(Clone, Debug, PartialEq)]
pub struct Target {
    /// Its index in `scene.target`.
    pub index: usize,
    pub ty: usize,
    pub position: Vector3<f64>,
    /// Its yaw, snapped to the Manhattan set.
    pub rotated: bool,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    pub scene_id: ContentId,
    pub table_z: f64,
    pub epsilon_m: f64,
    pub types: Vec<TypeInfo>,
    pub prims: Vec<Primitive>,
    pub targets: Vec<Target>,
    /// Indices into `scene.target` of tilted estimates, never matched.
    pub outliers: Vec<usize>,
    /// Their types and positions: a tilted estimate is no pose to match, but it shows that a
    /// primitive of its type stands there ([`crate::evidence`]).
    pub outlier_at: Vec<(usize, Vector3<f64>)>,
    /// The primitives of each type, in layout order.
    pub prims_of_type: Vec<Vec<u8>>,
    /// The detections' centroid.
    pub anchor: Vector2<f64>,
    /// Where an inferred primitive that neither carries nor rests on a detection is pulled:
    /// just outside the detected structure, on the side away from the camera (the side it
    /// would be hidden on), or towards −x without a camera.
    pub aside: Vector2<f64>,
    /// Per type, where its primitives that neither carry nor rest on a detection go, hidden
    /// from the camera near the structure ([`crate::evidence::hiding_spots`]; none without a
    /// camera or with negative evidence off). Those without a spot go [`Problem::aside`].
    pub hiding_spots: Vec<Vec<evidence::Spot>>,
    /// At most this many targets can be matched by any plan (see [`Problem::matchable_bound`]).
    pub matchable: usize,
    /// The targets some stack of the other primitives lifts their type to (bit `t` for
    /// target `t`; see [`Problem::reachable_targets`]). No plan matches any other: one
    /// below the table, say, or floating above anything the layout can build.
    pub reachable: u64,
    /// Per type and yaw (`[unturned, turned]`), how far the open hand reaches from the
    /// centre of the primitive it holds, along world x and y ([`crate::hand::Hand::reach`]);
    /// empty without `gripper_clearance`.
    pub hand_reach: Vec<[Vector2<f64>; 2]>,
    /// The camera that saw the target, if the scene says: the source of negative evidence.
    pub camera: Option<Camera>,
    /// The target image's foreground mask, if the scene has one (and a camera).
    pub mask: Option<MaskEvidence>,
}

impl Problem {
    pub fn new(scene: &Scene, settings: &Settings) -> Result<Problem, ProblemError> {
        if scene.layout.len() > MAX_PRIMITIVES {
            return Err(ProblemError::TooManyPrimitives(scene.layout.len()));
        }
        if scene.target.len() > MAX_PRIMITIVES {
            return Err(ProblemError::TooManyDetections(scene.target.len()));
        }
        let mut types: Vec<TypeInfo> = Vec::new();
        let mut prims = Vec::with_capacity(scene.layout.len());
        for (i, p) in scene.layout.iter().enumerate() {
            let ty = type_index(&mut types, scene, p.type_name)
                .ok_or_else(|| unknown(format!("layout[{i}]"), p.type_name))?;
            prims.push(Primitive { id: p.id, ty, pick: p.pose });
        }
        let mut targets = Vec::new();
        let mut outliers = Vec::new();
        let mut outlier_at = Vec::new();
        let max_tilt = settings.planner.max_tilt_deg.to_radians();
        for (index, d) in scene.target.iter().enumerate() {
            let ty = type_index(&mut types, scene, d.type_name)
                .ok_or_else(|| unknown(format!("target[{index}]"), d.type_name))?;
            let upright = manhattan::snap(&d.pose.rotation(), &types[ty].size);
            if upright.tilt_rad > max_tilt {
                outliers.push(index);
                outlier_at.push((ty, d.pose.position()));
                continue;
            }
            targets.push(Target { index, ty, position: d.pose.position(), rotated: upright.orientation.rotated });
        }
        if settings.planner.gripper_clearance {
            for (index, p) in prims.iter().enumerate() {
                let t = &types[p.ty];
                if let Err(e) = Grasp::of(&settings.gripper, &t.size, false) {
                    return Err(ProblemError::Ungraspable {
                        index,
                        id: p.id,
                        type_name: t.name,
                        reason: e.to_string(),
                    });
                }
            }
        }
        let mut prims_of_type = vec![Vec::new(); types.len()];
        for (i, p) in prims.iter().enumerate() {
            prims_of_type[p.ty].push(i as u8);
        }
        let anchor = if targets.is_empty() {
            let sum: Vector2<f64> = prims.iter().map(|p| p.pick.position().xy()).sum();
            sum / prims.len().max(1) as f64
        } else {
            targets.iter().map(|t| t.position.xy()).sum::<Vector2<f64>>() / targets.len() as f64
        };
        let away = scene
            .camera
            .as_ref()
            .map(|c| {
                let forward = c.t_world_camera.rotation * Vector3::z();
                Vector2::new(forward.x, forward.y)
            })
            .filter(|v| v.norm() > 1e-6)
            .map_or(Vector2::new(-1.0, 0.0), |v| v.normalize());
        let reach = targets
            .iter()
            .map(|t| {
                let size = types[t.ty].size;
                (t.position.xy() - anchor).norm() + size.x.max(size.y) / 2.0
            })
            .fold(0.0, f64::max);
        let widest = types.iter().map(|t| t.size.x.max(t.size.y)).fold(0.0, f64::max);
        let aside = anchor + away * (reach + widest / 2.0 + 0.02);
        let mut problem = Problem {
            scene_id: scene.id(),
            table_z: scene.table_z,
            epsilon_m: scene.epsilon_m,
            types,
            prims,
            targets,
            outliers,
            outlier_at,
            prims_of_type,
            anchor,
            aside,
            hiding_spots: Vec::new(),
            hand_reach: Vec::new(),
            matchable: 0,
            reachable: 0,
            camera: scene.camera.clone(),
            mask: None,
        };
        if settings.planner.gripper_clearance {
            let hand = Hand::new(settings);
            problem.hand_reach =
                problem.types.iter().map(|t| [false, true].map(|turned| hand.reach(&t.size, turned))).collect();
        }
        problem.reachable = problem.reachable_targets();
        problem.matchable = problem.matchable_bound();
        let inferred_max = settings.planner.inferred_visible_max;
        if settings.planner.use_foreground_mask
            && let (Some(camera), Some(mask)) = (&scene.camera, &scene.foreground)
        {
            problem.mask = Some(MaskEvidence::new(camera, mask, problem.anchor));
        }
        if problem.camera.is_some() && (inferred_max < 1.0 || problem.mask.is_some()) {
            let mut spare: Vec<(Vector3<f64>, usize)> = (0..problem.types.len())
                .map(|ty| {
                    let detected = problem.targets.iter().filter(|t| t.ty == ty).count();
                    (problem.types[ty].size, problem.prims_of_type[ty].len().saturating_sub(detected))
                })
                .collect();
            let mut detected: Vec<WorldBox> = (0..problem.targets.len()).map(|t| problem.target_box(t)).collect();
            // Where the mask shows hidden primitives first, then hidden from the camera.
            let mut spots = vec![Vec::new(); problem.types.len()];
            if let Some(mask) = &problem.mask {
                spots = mask.spots(&spare, &detected, problem.table_z);
                for (ty, found) in spots.iter().enumerate() {
                    spare[ty].1 -= found.len();
                    for s in found {
                        let rotated = s.hides[1];
                        let at = Vector3::new(s.xy.x, s.xy.y, problem.table_z + spare[ty].0.z / 2.0);
                        detected.push(WorldBox::primitive(&spare[ty].0, rotated, at));
                    }
                }
            }
            if let Some(camera) = problem.camera.as_ref().filter(|_| inferred_max < 1.0) {
                let hand = settings.gripper.finger_length_m + settings.gripper.palm_m[2];
                let hidden = evidence::hiding_spots(
                    camera,
                    &spare,
                    &detected,
                    problem.anchor,
                    problem.table_z,
                    inferred_max,
                    hand,
                );
                for (ty, h) in hidden.into_iter().enumerate() {
                    spots[ty].extend(h);
                }
            }
            problem.hiding_spots = spots;
        }
        Ok(problem)
    }

    /// Where a free inferred primitive of type `ty`, turned or not, goes: the first of its
    /// type's hiding spots not `used` yet that hides it turned so (failing that, the first
    /// not used), marked used; aside when every one is.
    pub fn free_spot(&self, ty: usize, rotated: bool, used: &mut u64) -> Vector2<f64> {
        let spots = self.hiding_spots.get(ty).map_or(&[][..], |s| &s[..]);
        let free = |k: &usize| *used & (1 << k) == 0;
        let pick = (0..spots.len().min(64))
            .filter(free)
            .find(|&k| spots[k].hides[usize::from(rotated)])
            .or_else(|| (0..spots.len().min(64)).find(free));
        match pick {
            Some(k) => {
                *used |= 1 << k;
                spots[k].xy
            }
            None => self.aside,
        }
    }

    pub fn n(&self) -> usize {
        self.prims.len()
    }

    /// The box a target's primitive would occupy at the detected pose.
    pub fn target_box(&self, t: usize) -> WorldBox {
        let target = &self.targets[t];
        WorldBox::primitive(&self.types[target.ty].size, target.rotated, target.position)
    }

    /// The targets that some stack of the other primitives lifts their type to, within the
    /// tolerance, as a bitmask: the only ones a plan can match.
    pub fn reachable_targets(&self) -> u64 {
        let eps = self.epsilon_m;
        let heights: Vec<f64> = self.prims.iter().map(|p| self.types[p.ty].size.z).collect();
        let mut reachable = 0u64;
        for (t, target) in self.targets.iter().enumerate() {
            let own = self.types[target.ty].size.z;
            let bottom = target.position.z - own / 2.0 - self.table_z;
            // The stack below uses the other primitives; leaving out one of the target's
            // own type is enough, as heights of one type are equal.
            let mut skip = true;
            let others: Vec<f64> = heights
                .iter()
                .zip(&self.prims)
                .filter(|(_, p)| {
                    let drop = skip && p.ty == target.ty;
                    if drop {
                        skip = false;
                    }
                    !drop
                })
                .map(|(h, _)| *h)
                .collect();
            if subset_sum_near(&others, bottom, eps) {
                reachable |= 1 << t;
            }
        }
        reachable
    }

    /// Whether some plan could match target `t` ([`Problem::reachable`]).
    #[inline]
    pub fn is_reachable(&self, t: usize) -> bool {
        self.reachable & (1 << t) != 0
    }

    /// An upper bound on how many targets any plan can match, so that a scene with a false
    /// positive need not spend its whole budget proving what is certain. A target cannot be
    /// matched when no stack of the other primitives lifts its type to its height
    /// ([`Problem::reachable`]); of the rest, each type matches at most as many targets as it
    /// has primitives, and of two targets whose boxes overlap by more than the tolerance at
    /// most one is matched.
    pub fn matchable_bound(&self) -> usize {
        let eps = self.epsilon_m;
        let reachable: Vec<usize> = (0..self.targets.len()).filter(|&t| self.is_reachable(t)).collect();
        let mut excess = 0;
        for ty in 0..self.types.len() {
            let count = reachable.iter().filter(|&&t| self.targets[t].ty == ty).count();
            excess += count.saturating_sub(self.prims_of_type[ty].len());
        }
        // A greedy maximal matching of the conflict graph: each edge costs one target.
        let mut used = vec![false; self.targets.len()];
        let mut conflicts = 0;
        for (i, &a) in reachable.iter().enumerate() {
            for &b in &reachable[i + 1..] {
                if used[a] || used[b] {
                    continue;
                }
                let (ba, bb) = (self.target_box(a), self.target_box(b));
                let shrink = |mut w: WorldBox| {
                    w.half = w.half.map(|h| (h - eps).max(0.0));
                    w
                };
                if shrink(ba).intersects(&shrink(bb), 0.0) {
                    used[a] = true;
                    used[b] = true;
                    conflicts += 1;
                }
            }
        }
        reachable.len() - excess.max(conflicts)
    }
}

/// The index of type `name` in `types`, adding it from the scene's library when new; `None`
/// if the library does not have it (a scene that skipped `Scene::validate`).
fn type_index(types: &mut Vec<TypeInfo>, scene: &Scene, name: Name) -> Option<usize> {
    if let Some(i) = types.iter().position(|t| t.name == name) {
        return Some(i);
    }
    let t = scene.library.get(name.as_str())?;
    types.push(TypeInfo { name, size: t.size, mass_kg: t.mass_kg, square: (t.size.x - t.size.y).abs() <= 1e-6 });
    Some(types.len() - 1)
}

fn unknown(at: String, type_name: Name) -> ProblemError {
    ProblemError::UnknownType { at, type_name }
}

/// Resolution of [`subset_sums`] (m).
const SUM_RESOLUTION: f64 = 1e-4;

/// Every sum of a subset of `values` (the empty one included) up to `max`, ascending, to
/// [`SUM_RESOLUTION`]; `None` when there are too many to track.
pub fn subset_sums(values: &[f64], max: f64) -> Option<Vec<f64>> {
    const MAX_SUMS: usize = 1 << 14;
    let mut sums: Vec<i64> = vec![0];
    let key = |v: f64| (v / SUM_RESOLUTION).round() as i64;
    let hi = key(max);
    for &v in values {
        let add = key(v);
        let mut next: Vec<i64> = sums.iter().map(|s| s + add).filter(|&s| s <= hi).collect();
        next.extend_from_slice(&sums);
        next.sort_unstable();
        next.dedup();
        if next.len() > MAX_SUMS {
            return None;
        }
        sums = next;
    }
    Some(sums.into_iter().map(|s| s as f64 * SUM_RESOLUTION).collect())
}

/// Whether some subset of `values` sums to within `tolerance` of `goal`.
fn subset_sum_near(values: &[f64], goal: f64, tolerance: f64) -> bool {
    match subset_sums(values, goal + tolerance) {
        Some(sums) => sums.iter().any(|s| (s - goal).abs() <= tolerance + SUM_RESOLUTION),
        // Too many to track: assume reachable rather than wrongly ruling a target out.
        None => true,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn subset_sums_find_stack_heights() {
        let h = [0.03, 0.03, 0.06, 0.02];
        assert!(subset_sum_near(&h, 0.0, 0.005));
        assert!(subset_sum_near(&h, 0.11, 0.005));
        assert!(subset_sum_near(&h, 0.14, 0.005));
        assert!(!subset_sum_near(&h, 0.16, 0.005));
        assert!(!subset_sum_near(&h, 0.01, 0.005));
    }
}
