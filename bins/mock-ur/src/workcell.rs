//! The cell around the emulated controller: the primitives on its table, so that a build
//! through `ur-bridge` and `mock-ur` is judged as one on `mock-robot` is. As the fingers start
//! to close, the primitive between them (if any) becomes the gripper's object, so they stall
//! on it and `OBJ` says holding; it then moves with the flange until the fingers open, and is
//! placed or dropped. Before a new build's first grasp the table is laid out afresh from the
//! build motion stored, and the world is written to `state/mock-world.json` after every change
//! (`copycell-sim-world`, shared with `mock-robot`), by the caller and outside the
//! controller's lock ([`Workcell::take_unsaved`]): a file write must not hold up the clock.

use std::path::{Path, PathBuf};

use copycell_config::BuildStore;
use copycell_config::state_files::MOCK_WORLD;
use copycell_kinematics::Joints;
use copycell_sim_world::{BuildLayout, Hand, HandEvent, Where, World};

use crate::controller::ControllerState;
use crate::gripper_emulation::Gripper;

#[derive(Debug)]
pub struct Workcell {
    world: World,
    hand: Hand,
    layout: BuildLayout,
    world_file: PathBuf,
    /// The current closing move has had its object looked up.
    sensed: bool,
    /// The world changed since [`Workcell::take_unsaved`] last took it.
    unsaved: bool,
}

impl Workcell {
    /// The cell whose state folder is `state_dir`; the fingertips `tcp_offset_m` beyond the
    /// flange. The world is the one saved there, if it reads back.
    pub fn new(state_dir: &Path, tcp_offset_m: f64) -> Workcell {
        let world_file = state_dir.join(MOCK_WORLD);
        let mut world = World::load(&world_file).unwrap_or_default();
        // The controller starts its arm at home: whatever was held when the world was saved
        // fell. No arm state is kept here.
        world.arm = None;
        for p in world.prims.iter_mut().filter(|p| p.at == Where::Held) {
            p.at = Where::Dropped;
        }
        Workcell {
            world,
            hand: Hand::new(tcp_offset_m),
            layout: BuildLayout::new(BuildStore::new(state_dir)),
            world_file,
            sensed: false,
            unsaved: false,
        }
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// One control period, after the arm and the gripper moved: what the fingers did.
    pub fn tick(&mut self, controller: &ControllerState, gripper: &mut Gripper) -> Vec<HandEvent> {
        let flange = controller.arm.forward(&Joints::from(controller.q));
        let mut events = Vec::new();
        if gripper.closing() && self.hand.holding().is_none() {
            if !self.sensed {
                self.sensed = true;
                if let Some(l) = self.layout.follow(&mut self.world) {
                    tracing::info!("{l}");
                    self.unsaved = true;
                }
                let width = self.hand.between_fingers(&self.world, &flange).map(|(_, w)| w);
                if let Err(e) = gripper.set_object(width) {
                    tracing::warn!("the primitive between the fingers: {e}");
                }
            }
        } else {
            self.sensed = false;
        }
        if gripper.stalled_on_object() && self.hand.holding().is_none() {
            let closed = self.hand.close(&mut self.world, &flange);
            if closed == Some(HandEvent::ClosedOnNothing) {
                // The arm moved while the fingers closed: what they stalled on is not there.
                gripper.slip();
            }
            events.extend(closed);
        }
        if gripper.opening() && self.hand.holding().is_some() {
            events.extend(self.hand.open(&mut self.world));
            let _ = gripper.set_object(None);
        }
        self.hand.carry(&mut self.world, &flange);
        self.unsaved |= !events.is_empty();
        events
    }

    /// The world to write and where, if it changed since it was last taken.
    pub fn take_unsaved(&mut self) -> Option<(PathBuf, World)> {
        std::mem::take(&mut self.unsaved).then(|| (self.world_file.clone(), self.world.clone()))
    }
}
