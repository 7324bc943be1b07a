//! The whole emulated controller, as one value the process guards with one lock: the
//! [`ControllerState`] RTDE serves, the control program once uploaded (and restartable by the
//! dashboard's `play`), the Robotiq gripper, the primitives on the table (optional), the
//! injected faults, and the count of RTDE connection drops. The control loop calls [`Emulator::tick`] every period; the sockets call
//! the rest. Everything here runs without a socket, so it is tested as is.

use std::time::Duration;

use copycell_kinematics::Arm;
use copycell_rtde::registers::{Frame, INPUTS};

use crate::controller::{ControllerState, safety_mode};
use crate::faults::{FaultError, FaultPlan, Faults};
use crate::gripper_emulation::{Gripper, GripperError};
use crate::script_emulation::{Limits, PLAYING, ProgramParams, STOPPED, ScriptEmulation};
use crate::workcell::Workcell;

/// The line a program must hold to be taken for `config/ur5_control.script`.
pub const CONTROL_PROGRAM: &str = "def copycell_control():";

/// What the controller is made of.
#[derive(Clone, Debug, PartialEq)]
pub struct Setup {
    /// The arm's joints at power-on (rad).
    pub q: [f64; 6],
    pub arm: Arm,
    pub limits: Limits,
    /// The control program's watchdog: its minimum heartbeat frequency (Hz).
    pub watchdog_hz: f64,
    /// The controller version reported over RTDE and the dashboard.
    pub version: (u32, u32, u32, u32),
    pub faults: FaultPlan,
    /// The width of an object between the gripper's fingers (m), if any.
    pub grip_object_width_m: Option<f64>,
    /// How many times faster than real time the clock runs: the frames still come in real
    /// time, so each carries that many times the motion, and the program's largest servo
    /// step is scaled alike.
    pub time_scale: f64,
}

/// A setup that cannot be emulated.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum SetupError {
    #[error("the watchdog's frequency is {0} Hz: it must be greater than 0")]
    WatchdogHz(f64),
    #[error(transparent)]
    Gripper(#[from] GripperError),
    #[error(transparent)]
    Faults(#[from] FaultError),
}

/// Why a program sent to the script port does not run.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum ProgramError {
    #[error("a program of {0} bytes without `{CONTROL_PROGRAM}`: only the cell's control program is emulated")]
    NotControlProgram(usize),
    #[error("the robot is not in normal safety mode (safety_mode {0}): no program starts")]
    NotNormal(i32),
}

#[derive(Debug)]
pub struct Emulator {
    pub controller: ControllerState,
    pub gripper: Gripper,
    /// The primitives, when the controller's cell has them.
    pub workcell: Option<Workcell>,
    /// The control program, once uploaded (stopped or playing), and what its text sets.
    program: Option<ScriptEmulation>,
    params: ProgramParams,
    limits: Limits,
    watchdog_hz: f64,
    time_scale: f64,
    version: (u32, u32, u32, u32),
    faults: Faults,
    /// Counts the drops of every RTDE connection; a connection ends when it changes.
    rtde_epoch: u64,
}

impl Emulator {
    pub fn new(setup: Setup) -> Result<Emulator, SetupError> {
        if !(setup.watchdog_hz.is_finite() && setup.watchdog_hz > 0.0) {
            return Err(SetupError::WatchdogHz(setup.watchdog_hz));
        }
        Ok(Emulator {
            controller: ControllerState::running_at(setup.q).on_arm(setup.arm),
            params: ProgramParams::default(),
            time_scale: setup.time_scale,
            gripper: Gripper::new(setup.grip_object_width_m)?,
            workcell: None,
            program: None,
            limits: setup.limits,
            watchdog_hz: setup.watchdog_hz,
            version: setup.version,
            faults: Faults::new(setup.faults)?,
            rtde_epoch: 0,
        })
    }

    /// One control period of `dt` controller seconds: the faults due, the control program on
    /// the newest register frame (or just the clock, before any program), the gripper.
    pub fn tick(&mut self, dt: f64) {
        let due = self.faults.due(self.controller.timestamp);
        if due.protective_stop {
            tracing::warn!("fault injected: protective stop at {:.3} s", self.controller.timestamp);
            self.protective_stop();
        }
        if due.drop_connections {
            tracing::warn!("fault injected: every RTDE connection dropped at {:.3} s", self.controller.timestamp);
            self.rtde_epoch += 1;
        }
        let c = &mut self.controller;
        let values: Option<Vec<_>> = INPUTS.iter().map(|(n, _)| c.inputs.get(*n).copied()).collect();
        let frame = values.and_then(|v| Frame::from_values(&v).ok());
        match &mut self.program {
            Some(program) => program.tick(c, frame.as_ref(), dt),
            None => c.timestamp += dt,
        }
        // The primitives first: fingers that start closing this period find their object
        // before they move (at a fast clock one period moves them centimetres).
        if let Some(cell) = &mut self.workcell {
            for event in cell.tick(&self.controller, &mut self.gripper) {
                event.log();
            }
        }
        self.gripper.tick(dt);
    }

    /// A protective stop, as a real UR makes one: the arm halts at once and the program stops.
    pub fn protective_stop(&mut self) {
        let c = &mut self.controller;
        c.safety_mode = safety_mode::PROTECTIVE_STOP;
        c.qd = [0.0; 6];
        c.runtime_state = STOPPED;
    }

    /// A program received on the script port: the control program (re)starts.
    pub fn upload(&mut self, text: &str) -> Result<(), ProgramError> {
        if !text.contains(CONTROL_PROGRAM) {
            return Err(ProgramError::NotControlProgram(text.len()));
        }
        if self.controller.safety_mode != safety_mode::NORMAL {
            return Err(ProgramError::NotNormal(self.controller.safety_mode));
        }
        let params = ProgramParams::of(text);
        self.params = ProgramParams { max_step: params.max_step * self.time_scale, ..params };
        self.start_program();
        Ok(())
    }

    fn start_program(&mut self) {
        let limits = self.limits.clone();
        self.program = Some(ScriptEmulation::start_with(&mut self.controller, limits, self.watchdog_hz, self.params));
    }

    /// The dashboard's `play`: the last program uploaded starts again, as if uploaded anew;
    /// `false` when there is none or the robot is not in normal safety mode. A program
    /// already playing goes on.
    pub fn play(&mut self) -> bool {
        if self.program.is_none() || self.controller.safety_mode != safety_mode::NORMAL {
            return false;
        }
        if self.controller.runtime_state != PLAYING {
            self.start_program();
        }
        true
    }

    /// The dashboard's `stop`: the program stops (the arm brakes to rest).
    pub fn stop_program(&mut self) {
        self.controller.runtime_state = STOPPED;
    }

    /// The dashboard's `unlock protective stop`: normal safety mode again; the program stays
    /// stopped. `false` if the robot was not protective-stopped.
    pub fn unlock_protective_stop(&mut self) -> bool {
        let stopped = self.controller.safety_mode == safety_mode::PROTECTIVE_STOP;
        if stopped {
            self.controller.safety_mode = safety_mode::NORMAL;
        }
        stopped
    }

    /// The controller version (major, minor, bugfix, build).
    pub fn version(&self) -> (u32, u32, u32, u32) {
        self.version
    }

    /// Changes each time every RTDE connection is to be dropped.
    pub fn rtde_epoch(&self) -> u64 {
        self.rtde_epoch
    }

    /// How long the data package sampled now is held back (a slow controller), if at all.
    pub fn hold_back(&self) -> Option<Duration> {
        self.faults.hold_back(self.controller.timestamp)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

    use super::*;
    use crate::rtde_session::CONTROLLER_VERSION;

    pub(crate) fn setup(faults: FaultPlan) -> Setup {
        Setup {
            q: [0.0, -1.57, 1.57, -1.57, -1.57, 0.0],
            arm: Arm::UR5,
            limits: Limits { velocity: [3.0; 6], acceleration: [10.0; 6] },
            // Slow enough that no test here trips it.
            watchdog_hz: 0.01,
            version: CONTROLLER_VERSION,
            faults,
            grip_object_width_m: None,
            time_scale: 1.0,
        }
    }

    #[test]
    fn a_protective_stop_halts_the_arm_and_stops_the_program_once() {
        let plan = FaultPlan { protective_stop_at: Some(0.1), ..FaultPlan::default() };
        let mut e = Emulator::new(setup(plan)).unwrap();
        e.upload(&format!("{CONTROL_PROGRAM}\n  sync()\nend\n")).unwrap();
        assert_eq!(e.controller.runtime_state, PLAYING);
        e.controller.qd = [0.5; 6];
        while e.controller.timestamp < 0.1 {
            e.controller.qd = [0.5; 6];
            e.tick(0.01);
        }
        e.tick(0.01);
        assert_eq!((e.controller.safety_mode, e.controller.runtime_state), (3, STOPPED));
        assert_eq!(e.controller.qd, [0.0; 6]);
        // No program starts in a protective stop, by upload or play.
        assert_eq!(e.upload(CONTROL_PROGRAM), Err(ProgramError::NotNormal(3)));
        assert!(!e.play());
        assert!(e.unlock_protective_stop());
        assert!(!e.unlock_protective_stop(), "nothing left to unlock");
        assert_eq!(e.controller.runtime_state, STOPPED, "unlocking does not start the program");
        for _ in 0..100 {
            e.tick(0.01);
        }
        assert_eq!(e.controller.safety_mode, 1, "the stop fires once");
        assert!(e.play());
        assert_eq!(e.controller.runtime_state, PLAYING);
        e.stop_program();
        assert_eq!(e.controller.runtime_state, STOPPED);
    }

    #[test]
    fn play_needs_a_program_and_other_programs_do_not_run() {
        let mut e = Emulator::new(setup(FaultPlan::default())).unwrap();
        assert!(!e.play(), "nothing uploaded yet");
        assert_eq!(e.upload("def other():\nend\n"), Err(ProgramError::NotControlProgram(17)));
        assert_eq!(e.controller.runtime_state, STOPPED);
    }

    #[test]
    fn dropping_connections_changes_the_epoch_once_and_the_clock_runs_without_a_program() {
        let plan = FaultPlan { drop_connections_at: Some(0.05), ..FaultPlan::default() };
        let mut e = Emulator::new(setup(plan)).unwrap();
        for _ in 0..20 {
            e.tick(0.01);
        }
        assert_eq!(e.rtde_epoch(), 1);
        assert!((e.controller.timestamp - 0.2).abs() < 1e-9);
        assert!(matches!(
            Emulator::new(Setup { watchdog_hz: 0.0, ..setup(FaultPlan::default()) }),
            Err(SetupError::WatchdogHz(_))
        ));
        assert!(matches!(
            Emulator::new(Setup { grip_object_width_m: Some(-0.01), ..setup(FaultPlan::default()) }),
            Err(SetupError::Gripper(_))
        ));
    }
}
