//! The independent physics check of the benchmark and the tests: the plan built step by step
//! in rapier, a rigid-body simulator that knows nothing of the planner's constraints. After
//! each placement the world runs for half a second; a primitive that moves more than
//! [`FALL_THRESHOLD_M`] from its place pose means the plan falls.
//!
//! Rapier's defaults are tuned for games: soft contacts (30 Hz, ζ = 10) that let a stack
//! sink 1–2 mm per layer and lean, and tolerances sized for metre-scale bodies. Blocks of
//! wood or plastic are stiff, so the check runs stiffer contacts, more solver iterations
//! and tolerances scaled to 10 cm bodies. The tests show it still tells the two sides of a
//! tipping edge apart: a primitive 1 mm inside its support stands, 1 mm outside it falls.

use copycell_geometry::parry_convert::{from_vector, vector};
use copycell_model::{Plan, Scene};
use nalgebra::Vector3;
use rapier3d_f64::prelude::*;

/// A primitive that moves farther than this has fallen (m).
pub const FALL_THRESHOLD_M: f64 = 0.005;
/// Simulated time after each placement (s), and the time step.
const SETTLE_S: f64 = 0.5;
const DT: f64 = 1.0 / 240.0;
/// The size of a typical primitive (m): rapier scales its contact tolerances by it.
const LENGTH_UNIT_M: f64 = 0.1;
/// Solver iterations per step (rapier suggests 8–12 for stacks).
const SOLVER_ITERATIONS: usize = 12;
/// Contact stiffness (Hz) and damping ratio between two primitives; twice as stiff on the table.
const CONTACT_HZ: f64 = 120.0;
const CONTACT_DAMPING: f64 = 5.0;

/// How far primitives moved from their place poses while the plan was built (m).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Motion {
    /// The largest horizontal displacement: what a fall, a slide or a topple shows.
    pub horizontal: f64,
    /// The largest vertical one: a stack also settles a little by the contacts' compliance.
    pub vertical: f64,
}

/// Builds `plan` in rapier and measures how far its primitives move.
pub fn max_displacement(scene: &Scene, plan: &Plan, friction: f64) -> Motion {
    let mut world = PhysicsWorld::new();
    world.gravity = vector(&Vector3::new(0.0, 0.0, -9.81));
    let parameters = &mut world.integration_parameters;
    parameters.dt = DT;
    parameters.length_unit = LENGTH_UNIT_M;
    parameters.num_solver_iterations = SOLVER_ITERATIONS;
    parameters.contact_softness = SpringCoefficients::new(CONTACT_HZ, CONTACT_DAMPING);
    parameters.static_contact_softness = SpringCoefficients::new(2.0 * CONTACT_HZ, CONTACT_DAMPING);
    let center = plan.steps.iter().map(|s| s.place.position()).sum::<Vector3<f64>>() / plan.steps.len().max(1) as f64;
    let table = Vector3::new(center.x, center.y, scene.table_z - 0.05);
    world.insert(
        RigidBodyBuilder::fixed().translation(vector(&table)),
        ColliderBuilder::cuboid(1.0, 1.0, 0.05).friction(friction),
    );
    let mut placed: Vec<(RigidBodyHandle, Vector3<f64>)> = Vec::new();
    let mut worst = Motion::default();
    for step in &plan.steps {
        let Some(t) = scene.library.get(step.type_name.as_str()) else {
            return Motion { horizontal: f64::INFINITY, vertical: f64::INFINITY };
        };
        let (sx, sy) = if step.rotated { (t.size.y, t.size.x) } else { (t.size.x, t.size.y) };
        let at = step.place.position();
        let body = RigidBodyBuilder::dynamic().translation(vector(&at)).can_sleep(false);
        let collider = ColliderBuilder::cuboid(sx / 2.0, sy / 2.0, t.size.z / 2.0).mass(t.mass_kg).friction(friction);
        let (handle, _) = world.insert(body, collider);
        placed.push((handle, at));
        for _ in 0..(SETTLE_S / DT) as usize {
            world.step();
        }
        for (h, planned) in &placed {
            let now = from_vector(world.bodies[*h].translation());
            let d = now - planned;
            worst.horizontal = worst.horizontal.max(d.xy().norm());
            worst.vertical = worst.vertical.max(d.z.abs());
        }
    }
    worst
}
