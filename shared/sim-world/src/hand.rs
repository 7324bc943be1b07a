//! The gripper's hold on a primitive. Fingers that close around a primitive attach it to the
//! flange, and it moves with the flange until they open; both simulated robot sides hold
//! primitives this way, so what `mock-robot` and `mock-ur` build is judged alike.

use copycell_model::Name;
use nalgebra::{Isometry3, Translation3, Vector3};

use crate::world::{Released, World};

/// What closing or opening the fingers did.
#[derive(Clone, Debug, PartialEq)]
pub enum HandEvent {
    Grasped(Name),
    ClosedOnNothing,
    Placed(Name),
    Dropped(Name),
}

impl HandEvent {
    /// Logs it, as both simulated robot sides do: a drop or an empty grasp is a warning.
    pub fn log(&self) {
        match self {
            HandEvent::Grasped(id) => tracing::info!("grasped `{id}`"),
            HandEvent::Placed(id) => tracing::info!("placed `{id}`"),
            HandEvent::Dropped(id) => tracing::warn!("`{id}` released with nothing under its centre of mass: dropped"),
            HandEvent::ClosedOnNothing => tracing::warn!("the gripper closed on nothing"),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Hand {
    /// From the flange to the point between the fingertips, along the flange's z (m).
    tcp_offset_m: f64,
    /// The held primitive and its pose in the flange frame.
    holding: Option<(usize, Isometry3<f64>)>,
}

impl Hand {
    pub fn new(tcp_offset_m: f64) -> Hand {
        Hand { tcp_offset_m, holding: None }
    }

    /// Takes hold again of the primitive the world says is held (a restarted mock, whose
    /// world file kept the arm where it was).
    pub fn resume(&mut self, world: &World, flange: &Isometry3<f64>) {
        self.holding = world.held().map(|i| (i, flange.inverse() * world.prims[i].pose));
    }

    /// The index of the primitive held.
    pub fn holding(&self) -> Option<usize> {
        self.holding.map(|(i, _)| i)
    }

    /// Forgets the hold (the world was laid out afresh).
    pub fn clear(&mut self) {
        self.holding = None;
    }

    /// The point between the fingertips (world).
    pub fn fingertips(&self, flange: &Isometry3<f64>) -> Vector3<f64> {
        (flange * Translation3::new(0.0, 0.0, self.tcp_offset_m)).translation.vector
    }

    /// The primitive between the fingers, and its width across them: the fingers close
    /// along the flange's y axis.
    pub fn between_fingers(&self, world: &World, flange: &Isometry3<f64>) -> Option<(usize, f64)> {
        let i = world.under_fingers(&self.fingertips(flange))?;
        let across = flange.rotation * Vector3::y();
        Some((i, world.prims[i].extent_along(&across)))
    }

    /// The fingers closed: attaches what is between them, if anything.
    pub fn close(&mut self, world: &mut World, flange: &Isometry3<f64>) -> Option<HandEvent> {
        if self.holding.is_some() {
            return None;
        }
        Some(match self.between_fingers(world, flange) {
            Some((i, _)) => {
                let in_flange = world.attach(i, flange);
                self.holding = Some((i, in_flange));
                HandEvent::Grasped(world.prims[i].id)
            }
            None => HandEvent::ClosedOnNothing,
        })
    }

    /// The fingers opened: lets go of the primitive held, if one is.
    pub fn open(&mut self, world: &mut World) -> Option<HandEvent> {
        let (i, _) = self.holding.take()?;
        let id = world.prims[i].id;
        Some(match world.release(i) {
            Released::Placed => HandEvent::Placed(id),
            Released::Dropped => HandEvent::Dropped(id),
        })
    }

    /// Moves the held primitive with the flange.
    pub fn carry(&self, world: &mut World, flange: &Isometry3<f64>) {
        if let Some((i, in_flange)) = &self.holding {
            world.carry(*i, flange, in_flange);
        }
    }
}
