//! The cell around the emulated controller: the primitives on its table, so that a build
//! through `ur-bridge` and `mock-ur` is judged as one on `mock-robot` is. As the fingers start
//! to close, the primitive between them (if any) becomes the gripper's object, so they stall
//! on it and `OBJ` says holding; it then moves with the flange until the fingers open, and is
//! placed or dropped. Before a new build's first grasp the table is laid out afresh from the
//! build motion stored, and the world is written to `state/mock-world.json` on every change
//! (`copycell-sim-world`, shared with `mock-robot`).

use std::path::{Path, PathBuf};

use copycell_kinematics::Joints;
use copycell_sim_world::{BUILD_SCENE_FILE, BuildLayout, Hand, HandEvent, WORLD_FILE, World};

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
}

impl Workcell {
    /// The cell whose state folder is `state_dir`; the fingertips `tcp_offset_m` beyond the
    /// flange. The world is the one saved there, if it reads back.
    pub fn new(state_dir: &Path, tcp_offset_m: f64) -> Workcell {
        let world_file = state_dir.join(WORLD_FILE);
        let mut world = World::load(&world_file).unwrap_or_default();
        // The controller starts its arm at home: whatever was held when the world was saved
        // fell (World::load counts it dropped without an arm state); none is kept here.
        world.arm = None;
        Workcell {
            world,
            hand: Hand::new(tcp_offset_m),
            layout: BuildLayout::new(state_dir.join(BUILD_SCENE_FILE)),
            world_file,
            sensed: false,
        }
    }

    pub fn world(&self) -> &World {
        &self.world
    }

    /// One control period, after the arm and the gripper moved: what the fingers did.
    pub fn tick(&mut self, controller: &ControllerState, gripper: &mut Gripper) -> Vec<HandEvent> {
        let flange = controller.arm.forward(&Joints::from(controller.q));
        let mut events = Vec::new();
        let mut changed = false;
        if gripper.closing() && self.hand.holding().is_none() {
            if !self.sensed {
                self.sensed = true;
                if let Some(l) = self.layout.follow(&mut self.world) {
                    tracing::info!("{l}");
                    changed = true;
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
            events.extend(self.hand.close(&mut self.world, &flange));
        }
        if gripper.opening() && self.hand.holding().is_some() {
            events.extend(self.hand.open(&mut self.world));
            let _ = gripper.set_object(None);
        }
        self.hand.carry(&mut self.world, &flange);
        if (changed || !events.is_empty())
            && let Err(e) = self.world.save(&self.world_file)
        {
            tracing::error!("{}: cannot write the world: {e}", self.world_file.display());
        }
        events
    }
}
