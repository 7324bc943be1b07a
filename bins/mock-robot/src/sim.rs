//! The simulated arm and gripper: commands accepted or rejected as a controller would, joint
//! paths followed by the same cubic Hermite the robot side uses, the gripper moving at a set
//! speed and attaching the primitive between its fingers, and injected faults. Time is the
//! simulation's own (seconds), advanced by the caller, so tests and `--time-scale` run it
//! faster than real time.

use copycell_kinematics::{Arm, Joints};
use copycell_model::{
    CommandId, CommandKind, CommandState, GripperState, JointPath, PATH_START_TOLERANCE_RAD, PathLimits, Pose,
    RobotCommand, RobotMode, RobotState, SafetyMode,
};
use copycell_sim_world::{ArmState, Hand, HandEvent, World};
use nalgebra::Isometry3;

/// Faults injected for tests.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Faults {
    /// A protective stop at this simulated time (s).
    pub protective_stop_at_s: Option<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Settings {
    /// What the mock holds a path to, as a controller would (it refuses one beyond them).
    pub limits: PathLimits,
    /// From the flange to the point between the fingertips (m).
    pub tcp_offset_m: f64,
    /// The fingers' full opening (m).
    pub stroke_m: f64,
    /// How fast the fingers move (m/s).
    pub gripper_speed_m_s: f64,
    pub faults: Faults,
}

/// Something that happened, for the log.
#[derive(Clone, Debug, PartialEq)]
pub enum Event {
    Hand(HandEvent),
    ProtectiveStop,
}

enum Active {
    Path { path: JointPath, started: f64 },
    Gripper { target: f64 },
}

pub struct Sim {
    arm: Arm,
    settings: Settings,
    pub world: World,
    q: Joints,
    qd: Joints,
    width: f64,
    hand: Hand,
    active: Option<(CommandId, Active)>,
    last: Option<CommandId>,
    command_state: CommandState,
    safety: SafetyMode,
    clock: f64,
    stop_fired: bool,
}

impl Sim {
    /// A simulation of `world`, the arm at `q` with the fingers open, or where the world
    /// says the arm was (holding what it held) when it was saved.
    pub fn new(arm: Arm, settings: Settings, q: Joints, world: World) -> Sim {
        let (q, width) = match world.arm {
            Some(a) => (Joints::from(a.q), a.gripper_width_m),
            None => (q, settings.stroke_m),
        };
        let hand = Hand::new(settings.tcp_offset_m);
        let mut sim = Sim {
            arm,
            settings,
            world,
            q,
            qd: Joints::zeros(),
            width,
            hand,
            active: None,
            last: None,
            command_state: CommandState::None,
            safety: SafetyMode::Normal,
            clock: 0.0,
            stop_fired: false,
        };
        let flange = sim.flange();
        sim.hand.resume(&sim.world, &flange);
        sim
    }

    /// The world with the arm's state in it, to save.
    pub fn world_to_save(&mut self) -> &World {
        self.world.arm = Some(ArmState { q: self.q.into(), gripper_width_m: self.width });
        &self.world
    }

    /// The simulation's clock (s).
    pub fn clock(&self) -> f64 {
        self.clock
    }

    /// Whether the arm or the fingers are moving (the world file is kept fresh meanwhile).
    pub fn moving(&self) -> bool {
        self.active.is_some()
    }

    fn flange(&self) -> Isometry3<f64> {
        self.arm.forward(&self.q)
    }

    /// Takes a command, or refuses it (state `Rejected`) without moving.
    pub fn command(&mut self, command: RobotCommand) {
        let id = command.id;
        match command.kind {
            CommandKind::Stop | CommandKind::Hold => {
                if let Some((old, _)) = self.active.take() {
                    tracing::info!("command {} ended by command {}", old.0, id.0);
                }
                self.qd = Joints::zeros();
                self.finish(id, CommandState::Done);
            }
            _ if !self.safety.allows_motion() => {
                tracing::warn!("refusing command {}: safety mode {:?}", id.0, self.safety);
                self.finish(id, CommandState::Rejected);
            }
            _ if self.active.is_some() => {
                tracing::warn!("refusing command {}: another command is running", id.0);
                self.finish(id, CommandState::Rejected);
            }
            CommandKind::JointPath(path) => {
                match path.check(&self.q, PATH_START_TOLERANCE_RAD, &self.settings.limits) {
                    Ok(()) => self.begin(id, Active::Path { path, started: self.clock }),
                    Err(why) => {
                        let k = path.knots();
                        tracing::warn!("refusing command {}: {why} (first knots {:?})", id.0, &k[..k.len().min(3)]);
                        self.finish(id, CommandState::Rejected);
                    }
                }
            }
            CommandKind::Gripper { width_m, .. } => {
                if !(width_m.is_finite() && (0.0..=self.settings.stroke_m).contains(&width_m)) {
                    tracing::warn!("refusing command {}: gripper width {width_m} m is outside the stroke", id.0);
                    self.finish(id, CommandState::Rejected);
                } else {
                    self.begin(id, Active::Gripper { target: width_m });
                }
            }
        }
    }

    fn begin(&mut self, id: CommandId, active: Active) {
        self.active = Some((id, active));
        self.last = Some(id);
        self.command_state = CommandState::Executing;
    }

    fn finish(&mut self, id: CommandId, state: CommandState) {
        self.last = Some(id);
        self.command_state = state;
    }

    /// Clears a protective stop (the operator's `recover`).
    pub fn recover(&mut self) -> Result<String, String> {
        match self.safety {
            SafetyMode::ProtectiveStop => {
                self.safety = SafetyMode::Normal;
                Ok("protective stop cleared".into())
            }
            other => Err(format!("nothing to recover: safety mode {other:?}")),
        }
    }

    /// Runs the simulation `dt` seconds on.
    pub fn advance(&mut self, dt: f64) -> Vec<Event> {
        let mut events = Vec::new();
        self.clock += dt;
        if let Some(at) = self.settings.faults.protective_stop_at_s
            && !self.stop_fired
            && self.clock >= at
        {
            self.stop_fired = true;
            self.safety = SafetyMode::ProtectiveStop;
            self.qd = Joints::zeros();
            if let Some((id, _)) = self.active.take() {
                self.finish(id, CommandState::Failed);
            }
            events.push(Event::ProtectiveStop);
        }
        match self.active.take() {
            Some((id, Active::Path { path, started })) => {
                let t = self.clock - started;
                let (q, qd) = path.sample(t);
                self.q = q;
                if t >= path.duration() {
                    self.qd = Joints::zeros();
                    self.finish(id, CommandState::Done);
                } else {
                    self.qd = qd;
                    self.active = Some((id, Active::Path { path, started }));
                }
            }
            Some((id, Active::Gripper { target })) => {
                let step = self.settings.gripper_speed_m_s * dt;
                let closing = target < self.width;
                // Closing on a held primitive stops at its width.
                self.width = if closing { (self.width - step).max(target) } else { (self.width + step).min(target) };
                if (self.width - target).abs() < 1e-12 {
                    self.gripped(closing, &mut events);
                    self.finish(id, CommandState::Done);
                } else {
                    self.active = Some((id, Active::Gripper { target }));
                }
            }
            None => {}
        }
        let flange = self.flange();
        self.hand.carry(&mut self.world, &flange);
        events
    }

    /// The fingers reached their target: attach what is between them, or let go.
    fn gripped(&mut self, closed: bool, events: &mut Vec<Event>) {
        let event = if closed {
            let flange = self.flange();
            self.hand.close(&mut self.world, &flange)
        } else {
            self.hand.open(&mut self.world)
        };
        events.extend(event.map(Event::Hand));
    }

    pub fn state(&self) -> RobotState {
        RobotState {
            q: self.q,
            qd: self.qd,
            tcp: Pose(self.flange()),
            gripper: GripperState { width_m: self.width, holding: self.hand.holding().is_some() },
            robot_mode: RobotMode::Running,
            safety_mode: self.safety,
            program_running: true,
            last_command: self.last,
            command_state: self.command_state,
        }
    }
}
