//! Every motion of a plan, planned and checked before the arm moves: for each step, the grasp,
//! the pick and place poses, and the eight phases of `spec/cell.md` (approach-pick,
//! descend-pick, grasp, lift, transfer, descend-place, release, retreat), then the way home.
//! A plan any of whose motions fails is refused with the step, the phase and the reason.
//!
//! - The grasp is the one definition of `copycell-geometry`: from the top, the fingers
//!   closing across the primitive's shorter side. Of its two twins (the wrist turned half a
//!   turn), the one that turns the wrist least over the pick and the place is taken.
//! - Pick poses are the layout's; place poses are the plan's, shifted by `[build_area]`.
//! - Vertical moves are straight lines ([`crate::cartesian`]); transfers are RRT-Connect
//!   paths ([`crate::rrt`]) seeded from the plan id, the step and the phase, so the same plan
//!   and start give the same motions.
//! - Every configuration is checked against the table, the fixed obstacles, the target
//!   structure where it stands, the primitives still on the table, those already placed, the
//!   arm itself and the primitive held; and the fingertips stay inside the workspace box.

use copycell_config::CellConfig;
use copycell_geometry::{Grasp, Gripper};
use copycell_kinematics::{Arm, Joints, UrdfArm, UrdfError, by_distance_within_limits, closest_within_limits, inverse};
use copycell_model::execution::Phase;
use copycell_model::{JointPath, Name, Plan, Scene};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};

use crate::cartesian::{LineSettings, line};
use crate::collision::{CollisionModel, Held, Obstacle};
use crate::limits::Limits;
use crate::rrt::{RrtSettings, plan as rrt_plan};
use crate::timing::time_path;

/// The robot and the fixed cell, from `cell.toml`.
#[derive(Clone)]
pub struct Cell {
    pub arm: Arm,
    pub collision: CollisionModel,
    pub limits: Limits,
    pub gripper: Gripper,
    pub tcp_offset: f64,
    pub approach_height: f64,
    pub home: Joints,
    pub workspace: (Vector3<f64>, Vector3<f64>),
    pub table_z: f64,
    pub build_offset: Vector3<f64>,
    pub fixed: Vec<Obstacle>,
    pub rrt: RrtSettings,
    pub line: LineSettings,
}

impl Cell {
    pub fn from_config(config: &CellConfig) -> Result<Cell, UrdfError> {
        let m = &config.motion;
        let mut fixed = vec![Obstacle::table(config.table.z)];
        fixed.extend(m.obstacles.iter().map(|o| {
            Obstacle::cuboid(
                &o.name,
                Isometry3::translation(o.center_m[0], o.center_m[1], o.center_m[2]),
                Vector3::from(o.half_m),
            )
        }));
        Ok(Cell {
            arm: Arm::of(config.robot.model),
            collision: CollisionModel::new(UrdfArm::load(&m.urdf)?),
            limits: Limits::new(&config.robot.joint_limits, m.speed_scale),
            gripper: config.gripper,
            tcp_offset: m.tcp_offset_m,
            approach_height: m.approach_height_m,
            home: Joints::from(m.home_q_rad),
            workspace: (Vector3::from(m.workspace_min_m), Vector3::from(m.workspace_max_m)),
            table_z: config.table.z,
            build_offset: config.build_area.offset(),
            fixed,
            rrt: RrtSettings::default(),
            line: LineSettings::default(),
        })
    }
}

/// One command of a step.
#[derive(Clone, Debug, PartialEq)]
pub enum Motion {
    /// A timed joint path, and the waypoints it was timed from.
    Path { phase: Phase, waypoints: Vec<Joints>, path: JointPath },
    /// Close the fingers to `width`, or open them to it (m).
    Gripper { phase: Phase, close: bool, width: f64 },
}

impl Motion {
    pub fn phase(&self) -> Phase {
        match self {
            Motion::Path { phase, .. } | Motion::Gripper { phase, .. } => *phase,
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct StepMotions {
    /// Its index in the plan.
    pub step: usize,
    pub object: Name,
    /// In phase order; a resumed step holds only the phases left (the first, after a fresh
    /// start away from home, is the way home, counted as approach-pick).
    pub motions: Vec<Motion>,
}

/// Every motion of a build, and the way home after it.
#[derive(Clone, Debug, PartialEq)]
pub struct BuildMotions {
    pub steps: Vec<StepMotions>,
    /// A timed path, like every other.
    pub home: Motion,
}

/// Why a plan is refused before the arm moves.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum BuildError {
    #[error("step {step} (`{object}`): {reason}")]
    Step { step: usize, object: Name, reason: String },
    #[error("step {step} (`{object}`), {phase:?}: {reason}")]
    Phase { step: usize, object: Name, phase: Phase, reason: String },
    #[error("the way home: {0}")]
    Home(String),
}

/// A box of the scene: a primitive of `size` at `pose`.
fn solid(name: &str, pose: Isometry3<f64>, size: &Vector3<f64>) -> Obstacle {
    Obstacle::cuboid(name, pose, size / 2.0)
}

/// A seed for one query: the plan, the step and the phase, mixed (SplitMix64).
fn seed(plan: u64, step: usize, phase: Phase) -> u64 {
    let mut z = plan ^ ((step as u64) << 8) ^ phase as u64;
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The flange orientation for fingers closing along `close` (world, horizontal), tool down.
fn tool_down(close: &Vector3<f64>) -> UnitQuaternion<f64> {
    let z = -Vector3::z();
    let y = close.normalize();
    let x = y.cross(&z);
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z])))
}

impl Cell {
    fn flange_at(&self, tcp: &Isometry3<f64>) -> Isometry3<f64> {
        tcp * Translation3::new(0.0, 0.0, -self.tcp_offset)
    }

    fn raised(&self, pose: &Isometry3<f64>) -> Isometry3<f64> {
        Translation3::new(0.0, 0.0, self.approach_height) * pose
    }

    fn in_workspace(&self, q: &Joints) -> bool {
        let tcp = (self.arm.forward(q) * Translation3::new(0.0, 0.0, self.tcp_offset)).translation.vector;
        (0..3).all(|i| tcp[i] >= self.workspace.0[i] && tcp[i] <= self.workspace.1[i])
    }

    /// Why `q` is not free among `obstacles` holding `held`, if it is not.
    fn why_not_free(&self, q: &Joints, obstacles: &[Obstacle], held: Option<&Held>) -> Result<(), String> {
        if !self.in_workspace(q) {
            return Err("the fingertips leave the workspace".into());
        }
        self.collision.check(q, obstacles, held).map_err(|e| e.to_string())
    }

    /// The configuration nearest `near` that puts the flange at `pose`.
    fn reach(&self, pose: &Isometry3<f64>, near: &Joints) -> Option<Joints> {
        closest_within_limits(&inverse(&self.arm, pose), near, &self.limits.position_min, &self.limits.position_max)
    }

    /// The free configuration nearest `near` that puts the flange at `pose`, or why none is.
    fn reach_free(
        &self,
        pose: &Isometry3<f64>,
        near: &Joints,
        obstacles: &[Obstacle],
        held: Option<&Held>,
    ) -> Result<Joints, String> {
        let candidates = by_distance_within_limits(
            &inverse(&self.arm, pose),
            near,
            &self.limits.position_min,
            &self.limits.position_max,
        );
        if candidates.is_empty() {
            return Err("out of reach".into());
        }
        let mut why = Vec::new();
        for q in &candidates {
            match self.why_not_free(q, obstacles, held) {
                Ok(()) => return Ok(*q),
                Err(r) if !why.contains(&r) => why.push(r),
                Err(_) => {}
            }
        }
        Err(format!("none of the {} arm configurations is free: {}", candidates.len(), why.join("; ")))
    }

    fn timed(&self, phase: Phase, waypoints: Vec<Joints>) -> Result<Motion, String> {
        let path = time_path(&waypoints, &self.limits).map_err(|e| e.to_string())?;
        Ok(Motion::Path { phase, waypoints, path })
    }

    /// A straight flange line of `phase` from `from` to `to`, free among `world` holding
    /// `held`: the timed motion and where it ends.
    fn straight(
        &self,
        phase: Phase,
        from: &Joints,
        to: &Isometry3<f64>,
        world: &[Obstacle],
        held: Option<&Held>,
    ) -> Result<(Motion, Joints), String> {
        let path = line(&self.arm, from, to, &self.limits, &self.line, &mut |q| self.why_not_free(q, world, held))
            .map_err(|e| e.to_string())?;
        let end = *path.last().unwrap_or(from);
        Ok((self.timed(phase, path)?, end))
    }

    /// An RRT-Connect transfer of `phase` from `from` to a free configuration reaching `to`
    /// (`what` names it in errors), among `world` holding `held`: the timed motion and its end.
    #[allow(clippy::too_many_arguments)]
    fn transfer(
        &self,
        phase: Phase,
        from: &Joints,
        to: &Isometry3<f64>,
        what: &str,
        world: &[Obstacle],
        held: Option<&Held>,
        seed: u64,
    ) -> Result<(Motion, Joints), String> {
        let goal = self.reach_free(to, from, world, held).map_err(|r| format!("{what}: {r}"))?;
        let mut free = |q: &Joints| self.why_not_free(q, world, held).is_ok();
        let path = rrt_plan(from, &goal, &self.limits, &self.rrt, seed, &mut free).map_err(|e| e.to_string())?;
        Ok((self.timed(phase, path)?, goal))
    }
}

/// Where the motions to plan begin: the next phase of a build (from the journal), or only the
/// way home once every step is done.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum From {
    Phase { step: usize, phase: Phase },
    Home,
}

impl From {
    pub const START: From = From::Phase { step: 0, phase: Phase::ApproachPick };
}

impl std::fmt::Display for From {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            From::Phase { step, phase } => write!(f, "step {} {}", step + 1, phase.name()),
            From::Home => f.write_str("the way home"),
        }
    }
}

/// Plans every motion of `plan` (for `scene`), the arm starting at `start`: to the home pose
/// first if it is not there, then every step, then home again.
pub fn plan_build(cell: &Cell, scene: &Scene, plan: &Plan, start: &Joints) -> Result<BuildMotions, BuildError> {
    plan_rest(cell, scene, plan, start, From::START)
}

/// The arm counts as at home within this (rad, per joint).
const AT_HOME_RAD: f64 = 1e-3;

/// Plans the motions of `plan` left from `from`, the arm at `start` (where it actually is:
/// a resumed phase is planned again from there, whatever it had done of it). Every step is
/// planned and checked before the first motion is returned. A fresh build (`From::START`)
/// goes home first.
pub fn plan_rest(
    cell: &Cell,
    scene: &Scene,
    plan: &Plan,
    start: &Joints,
    from: From,
) -> Result<BuildMotions, BuildError> {
    let plan_seed = plan.id().0;
    let size_of = |i: usize| {
        let step = &plan.steps[i];
        scene.library.get(step.type_name.as_str()).map(|t| t.size).ok_or_else(|| BuildError::Step {
            step: i,
            object: step.object,
            reason: format!("type `{}` is not in the scene's library", step.type_name),
        })
    };
    // The target structure where it stands, as the plan has it (detected and inferred).
    let mut target = Vec::new();
    for (i, step) in plan.steps.iter().enumerate() {
        target.push(solid(&format!("target {}", step.object), *step.place.isometry(), &size_of(i)?));
    }
    let placed_box = |k: usize| -> Result<Obstacle, BuildError> {
        let s = &plan.steps[k];
        Ok(solid(
            &format!("placed {}", s.object),
            Translation3::from(cell.build_offset) * s.place.isometry(),
            &size_of(k)?,
        ))
    };
    let mut current = *start;
    // A fresh build starts at home.
    let mut first = None;
    if from == From::START && (current - cell.home).amax() > AT_HOME_RAD {
        let mut world = cell.fixed.clone();
        world.extend(target.iter().cloned());
        for (k, s) in plan.steps.iter().enumerate() {
            world.push(solid(&format!("{} on the table", s.object), *s.pick.isometry(), &size_of(k)?));
        }
        let mut free = |q: &Joints| cell.why_not_free(q, &world, None).is_ok();
        let path =
            rrt_plan(&current, &cell.home, &cell.limits, &cell.rrt, seed(plan_seed, 0, Phase::Retreat), &mut free)
                .map_err(|e| BuildError::Home(format!("from the start: {e}")))?;
        first = Some(cell.timed(Phase::ApproachPick, path).map_err(BuildError::Home)?);
        current = cell.home;
    }
    let (first_step, first_phase) = match from {
        From::Phase { step, phase } => (step, phase),
        From::Home => (plan.steps.len(), Phase::ApproachPick),
    };
    let mut steps = Vec::new();
    for (i, step) in plan.steps.iter().enumerate().skip(first_step) {
        let size = size_of(i)?;
        let object = step.object;
        let fail = |phase: Phase, reason: String| BuildError::Phase { step: i, object, phase, reason };
        // The phases of this step still to do.
        let skip = if i == first_step { first_phase } else { Phase::ApproachPick };
        let wanted = |phase: Phase| phase >= skip;
        let grasp = Grasp::of(&cell.gripper, &size, false).map_err(|e| BuildError::Step {
            step: i,
            object,
            reason: e.to_string(),
        })?;
        // The closing axis in the primitive's own frame: across its shorter side.
        let close_own = if size.y <= size.x { Vector3::y() } else { Vector3::x() };
        let pick = *step.pick.isometry();
        let place = Translation3::from(cell.build_offset) * step.place.isometry();
        let tcp_in_object = |object_pose: &Isometry3<f64>, twin: f64| {
            let close = object_pose.rotation * close_own * twin;
            let top = object_pose.translation.vector + Vector3::new(0.0, 0.0, size.z / 2.0 - grasp.depth_m);
            Isometry3::from_parts(Translation3::from(top), tool_down(&close))
        };
        // The obstacles of this step: what stands on the table still, and what is built.
        let on_table: Vec<Obstacle> = plan.steps[i + 1..]
            .iter()
            .enumerate()
            .map(|(k, s)| {
                size_of(i + 1 + k).map(|z| solid(&format!("{} on the table", s.object), *s.pick.isometry(), &z))
            })
            .collect::<Result<_, _>>()?;
        let built: Vec<Obstacle> = (0..i).map(placed_box).collect::<Result<_, _>>()?;
        let picked = solid(&format!("{object} on the table"), pick, &size);
        let world = |with_picked: bool| -> Vec<Obstacle> {
            let mut w = cell.fixed.clone();
            w.extend(target.iter().cloned());
            w.extend(on_table.iter().cloned());
            w.extend(built.iter().cloned());
            if with_picked {
                w.push(picked.clone());
            }
            w
        };
        // Of the two twins, the one whose pick and place turn the wrist least. A step
        // resumed after its grasp keeps the grasp it has: the twin nearest the wrist's turn.
        let mut best: Option<(f64, [Isometry3<f64>; 2], Isometry3<f64>)> = None;
        for twin in [1.0, -1.0] {
            let (pick_flange, place_flange) =
                (cell.flange_at(&tcp_in_object(&pick, twin)), cell.flange_at(&tcp_in_object(&place, twin)));
            let (Some(qp), Some(ql)) =
                (cell.reach(&cell.raised(&pick_flange), &current), cell.reach(&cell.raised(&place_flange), &current))
            else {
                continue;
            };
            let turn = if skip > Phase::Grasp {
                (ql[5] - current[5]).abs()
            } else {
                (qp[5] - current[5]).abs() + (ql[5] - qp[5]).abs()
            };
            // The held primitive in the flange frame, fixed from the grasp on.
            let held_in_flange = pick_flange.inverse() * pick;
            if best.as_ref().is_none_or(|b| turn < b.0) {
                best = Some((turn, [pick_flange, place_flange], held_in_flange));
            }
        }
        let Some((_, [pick_flange, place_flange], held_in_flange)) = best else {
            return Err(BuildError::Step {
                step: i,
                object,
                reason: "neither grasp reaches both the pick and the place from above".into(),
            });
        };
        let held = Held { name: object.to_string(), grasp: held_in_flange, half: size / 2.0 };
        let mut motions = Vec::new();
        if i == first_step
            && let Some(m) = first.take()
        {
            motions.push(m);
        }
        let pick_world = world(true);
        let empty_world = world(false);
        let mut after = empty_world.clone();
        after.push(solid(&format!("placed {object}"), place, &size));
        // approach-pick: the fingers opened fully (the collision model's gripper; a release
        // opens them only as far as the planner checked beside what is built), then a
        // transfer to above the pick.
        // Each phase still to do, from where the last one ended.
        type Made = Result<(Motion, Joints), String>;
        let mut run = |phase: Phase, make: &dyn Fn(&Joints) -> Made| -> Result<(), BuildError> {
            let (motion, end) = make(&current).map_err(|e| fail(phase, e))?;
            motions.push(motion);
            current = end;
            Ok(())
        };
        let gripper = |phase: Phase, close: bool, width: f64| {
            move |at: &Joints| -> Made { Ok((Motion::Gripper { phase, close, width }, *at)) }
        };
        let (above_pick, above_place) = (cell.raised(&pick_flange), cell.raised(&place_flange));
        // approach-pick: the fingers opened fully (the collision model's gripper; a release
        // opens them only as far as the planner checked beside what is built), then a
        // transfer to above the pick.
        if wanted(Phase::ApproachPick) {
            let phase = Phase::ApproachPick;
            run(phase, &gripper(phase, false, cell.gripper.stroke_m))?;
            let s = seed(plan_seed, i, phase);
            run(phase, &|q| cell.transfer(phase, q, &above_pick, "above the pick", &pick_world, None, s))?;
        }
        // descend-pick: down around the primitive (it is not an obstacle to the open fingers).
        if wanted(Phase::DescendPick) {
            let phase = Phase::DescendPick;
            run(phase, &|q| cell.straight(phase, q, &pick_flange, &empty_world, None))?;
        }
        if wanted(Phase::Grasp) {
            run(Phase::Grasp, &gripper(Phase::Grasp, true, grasp.width_m))?;
        }
        // lift: straight up, holding it.
        if wanted(Phase::Lift) {
            run(Phase::Lift, &|q| cell.straight(Phase::Lift, q, &above_pick, &empty_world, Some(&held)))?;
        }
        // transfer: to above the place, holding it.
        if wanted(Phase::Transfer) {
            let (phase, s) = (Phase::Transfer, seed(plan_seed, i, Phase::Transfer));
            run(phase, &|q| cell.transfer(phase, q, &above_place, "above the place", &empty_world, Some(&held), s))?;
        }
        // descend-place: down onto its support.
        if wanted(Phase::DescendPlace) {
            let phase = Phase::DescendPlace;
            run(phase, &|q| cell.straight(phase, q, &place_flange, &empty_world, Some(&held)))?;
        }
        if wanted(Phase::Release) {
            run(Phase::Release, &gripper(Phase::Release, false, grasp.opening_m))?;
        }
        // retreat: straight up, the primitive now part of what is built.
        if wanted(Phase::Retreat) {
            run(Phase::Retreat, &|q| cell.straight(Phase::Retreat, q, &above_place, &after, None))?;
        }
        steps.push(StepMotions { step: i, object, motions });
    }
    // Home, among everything built.
    let mut done = cell.fixed.clone();
    done.extend(target.iter().cloned());
    for k in 0..plan.steps.len() {
        done.push(placed_box(k)?);
    }
    let mut free = |q: &Joints| cell.why_not_free(q, &done, None).is_ok();
    let home = rrt_plan(
        &current,
        &cell.home,
        &cell.limits,
        &cell.rrt,
        seed(plan_seed, plan.steps.len(), Phase::Retreat),
        &mut free,
    )
    .map_err(|e| BuildError::Home(e.to_string()))?;
    let home = cell.timed(Phase::Retreat, home).map_err(BuildError::Home)?;
    Ok(BuildMotions { steps, home })
}
