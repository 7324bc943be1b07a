//! Is a configuration of the arm free? Its primitive collision shapes (from the URDF) are
//! tested with parry3d against each other, against the cell's obstacles (the table, fixtures,
//! primitives standing or placed), and, while it holds one, against the primitive in the
//! gripper.
//!
//! Shapes of links that always touch by construction (a joint's housing and the next link's)
//! are not tested against each other: which pairs those are is found once, by sampling the
//! joint space with a fixed seed, as MoveIt's setup assistant does. A pair that touches in
//! most samples is structural; every other pair is tested.

use copycell_geometry::parry_convert::pose as parry_pose;
use copycell_kinematics::urdf_chain::Shape;
use copycell_kinematics::{Joints, UrdfArm};
use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use parry3d_f64::math::Vector;
use parry3d_f64::query;
use parry3d_f64::shape::{Ball, Capsule, Cuboid, Cylinder};
use rand::rngs::SmallRng;
use rand::{Rng, SeedableRng};

/// Samples used to find the structural pairs, and the share of them a pair must touch in.
const PAIR_SAMPLES: usize = 400;
const STRUCTURAL_SHARE: f64 = 0.5;
/// A held primitive is tested shrunk by this much on every side (m): it ends every place
/// touching its support, and starts every pick touching the table.
pub const HELD_CLEARANCE_M: f64 = 0.001;

/// A primitive shape, by value (parry's shared shapes need its `alloc` feature).
#[derive(Clone, Copy, Debug)]
enum Solid {
    Ball(Ball),
    Capsule(Capsule),
    Cuboid(Cuboid),
    Cylinder(Cylinder),
}

impl Solid {
    fn shape(&self) -> &dyn parry3d_f64::shape::Shape {
        match self {
            Solid::Ball(s) => s,
            Solid::Capsule(s) => s,
            Solid::Cuboid(s) => s,
            Solid::Cylinder(s) => s,
        }
    }
}

/// One shape of the arm.
#[derive(Clone)]
struct Body {
    link: String,
    frame: usize,
    origin: Isometry3<f64>,
    shape: Solid,
}

/// Something the arm must not touch.
#[derive(Clone)]
pub struct Obstacle {
    pub name: String,
    pub pose: Isometry3<f64>,
    shape: Solid,
    /// Shapes on frames below this are not tested against it (the base stands on the table).
    pub from_frame: usize,
}

impl Obstacle {
    /// A box of half extents `half` at `pose`.
    pub fn cuboid(name: &str, pose: Isometry3<f64>, half: Vector3<f64>) -> Obstacle {
        Obstacle { name: name.into(), pose, shape: Solid::Cuboid(cuboid(&half)), from_frame: 0 }
    }

    /// The table: a slab whose top is at `top_z`, 3 m across. The base and shoulder stand on
    /// it, so only the links from the upper arm on are tested against it.
    pub fn table(top_z: f64) -> Obstacle {
        let half = Vector3::new(1.5, 1.5, 0.05);
        let mut table = Obstacle::cuboid("table", Isometry3::translation(0.0, 0.0, top_z - half.z), half);
        table.from_frame = 2;
        table
    }
}

/// A primitive in the gripper: a box of half extents `half`, at `grasp` in the flange frame.
#[derive(Clone, Debug, PartialEq)]
pub struct Held {
    pub name: String,
    pub grasp: Isometry3<f64>,
    pub half: Vector3<f64>,
}

/// What a configuration touches.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum Collision {
    #[error("the arm touches itself: `{a}` and `{b}`")]
    SelfContact { a: String, b: String },
    #[error("`{link}` touches `{obstacle}`")]
    Obstacle { link: String, obstacle: String },
    #[error("the held primitive `{held}` touches `{other}`")]
    Held { held: String, other: String },
}

/// The arm's shapes, and which pairs of them are tested against each other.
#[derive(Clone)]
pub struct CollisionModel {
    arm: UrdfArm,
    bodies: Vec<Body>,
    pairs: Vec<(usize, usize)>,
}

fn cuboid(half: &Vector3<f64>) -> Cuboid {
    Cuboid::new(Vector::new(half.x, half.y, half.z))
}

fn parry_shape(shape: &Shape) -> (Solid, Isometry3<f64>) {
    match *shape {
        Shape::Sphere { radius } => (Solid::Ball(Ball::new(radius)), Isometry3::identity()),
        Shape::Capsule { radius, length } => {
            (Solid::Capsule(Capsule::new_z(length / 2.0, radius)), Isometry3::identity())
        }
        // parry's cylinders stand along y, URDF's along z.
        Shape::Cylinder { radius, length } => (
            Solid::Cylinder(Cylinder::new(length / 2.0, radius)),
            Isometry3::from_parts(
                Default::default(),
                UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::FRAC_PI_2),
            ),
        ),
        Shape::Box { half } => (Solid::Cuboid(cuboid(&half)), Isometry3::identity()),
    }
}

fn touch(p1: &Isometry3<f64>, s1: &Solid, p2: &Isometry3<f64>, s2: &Solid) -> bool {
    // Every pair of the shapes used here is supported; an unsupported pair counts as touching.
    query::intersection_test(&parry_pose(p1), s1.shape(), &parry_pose(p2), s2.shape()).map_or(true, |i| i.intersecting)
}

impl CollisionModel {
    /// The shapes of `arm`, with the structural pairs found by sampling joint space within
    /// one turn of every joint.
    pub fn new(arm: UrdfArm) -> CollisionModel {
        let bodies: Vec<Body> = arm
            .shapes
            .iter()
            .map(|s| {
                let (shape, turn) = parry_shape(&s.shape);
                Body { link: s.link.clone(), frame: s.frame, origin: s.origin * turn, shape }
            })
            .collect();
        let candidates: Vec<(usize, usize)> = (0..bodies.len())
            .flat_map(|a| (a + 1..bodies.len()).map(move |b| (a, b)))
            .filter(|&(a, b)| bodies[a].frame != bodies[b].frame)
            .collect();
        let mut touching = vec![0usize; candidates.len()];
        let mut rng = SmallRng::seed_from_u64(0);
        let mut model = CollisionModel { arm, bodies, pairs: Vec::new() };
        for _ in 0..PAIR_SAMPLES {
            let q = Joints::from_fn(|_, _| rng.random_range(-std::f64::consts::PI..std::f64::consts::PI));
            let poses = model.body_poses(&q);
            for (n, &(a, b)) in candidates.iter().enumerate() {
                touching[n] += usize::from(touch(&poses[a], &model.bodies[a].shape, &poses[b], &model.bodies[b].shape));
            }
        }
        model.pairs = candidates
            .into_iter()
            .zip(touching)
            .filter(|&(_, t)| (t as f64) < STRUCTURAL_SHARE * PAIR_SAMPLES as f64)
            .map(|(pair, _)| pair)
            .collect();
        model
    }

    pub fn arm(&self) -> &UrdfArm {
        &self.arm
    }

    /// The pairs of the arm's own links whose shapes are tested against each other.
    pub fn tested_pairs(&self) -> Vec<(&str, &str)> {
        self.pairs.iter().map(|&(a, b)| (self.bodies[a].link.as_str(), self.bodies[b].link.as_str())).collect()
    }

    fn body_poses(&self, q: &Joints) -> Vec<Isometry3<f64>> {
        let frames = self.arm.frames(q);
        self.bodies.iter().map(|b| frames[b.frame] * b.origin).collect()
    }

    /// `Ok` when the arm at `q`, holding `held` if anything, touches nothing.
    pub fn check(&self, q: &Joints, obstacles: &[Obstacle], held: Option<&Held>) -> Result<(), Collision> {
        let poses = self.body_poses(q);
        for &(a, b) in &self.pairs {
            if touch(&poses[a], &self.bodies[a].shape, &poses[b], &self.bodies[b].shape) {
                return Err(Collision::SelfContact { a: self.bodies[a].link.clone(), b: self.bodies[b].link.clone() });
            }
        }
        for o in obstacles {
            for (body, pose) in self.bodies.iter().zip(&poses) {
                if body.frame >= o.from_frame && touch(pose, &body.shape, &o.pose, &o.shape) {
                    return Err(Collision::Obstacle { link: body.link.clone(), obstacle: o.name.clone() });
                }
            }
        }
        if let Some(h) = held {
            let flange = self.arm.forward(q);
            let pose = flange * h.grasp;
            let shrunk = (h.half - Vector3::repeat(HELD_CLEARANCE_M)).map(|v| v.max(1e-4));
            let shape = Solid::Cuboid(cuboid(&shrunk));
            for o in obstacles {
                if touch(&pose, &shape, &o.pose, &o.shape) {
                    return Err(Collision::Held { held: h.name.clone(), other: o.name.clone() });
                }
            }
            // The gripper holds it; the rest of the arm must keep clear of it.
            for (body, p) in self.bodies.iter().zip(&poses) {
                if body.frame < 6 && touch(p, &body.shape, &pose, &shape) {
                    return Err(Collision::Held { held: h.name.clone(), other: body.link.clone() });
                }
            }
        }
        Ok(())
    }
}
