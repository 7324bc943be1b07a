//! The simulated robot without shared memory: paths followed to their goal or refused when
//! they break a limit, a grasp attaching the primitive under the fingers, a release placing
//! it or dropping it, and an injected protective stop that only `recover` clears.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use copycell_kinematics::{Arm, Joints};
use copycell_mock_robot::sim::{Event, Faults, Settings, Sim};
use copycell_model::{CommandId, CommandKind, CommandState, JointPath, PathLimits, RobotCommand, SafetyMode};
use copycell_planner::suite;
use copycell_sim_world::{HandEvent, SimPrimitive, Where, World, WorldError};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use std::f64::consts::FRAC_PI_2;

const HOME: [f64; 6] = [0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0];
const TCP: f64 = 0.15;
/// Every joint's range in these tests (rad).
const LIMIT: f64 = 6.0;

fn settings(faults: Faults) -> Settings {
    Settings {
        limits: PathLimits {
            position_min: Joints::repeat(-LIMIT),
            position_max: Joints::repeat(LIMIT),
            velocity: Joints::repeat(1.0),
            acceleration: Joints::repeat(2.0),
        },
        tcp_offset_m: TCP,
        stroke_m: 0.085,
        gripper_speed_m_s: 0.1,
        faults,
    }
}

/// A one-joint rest-to-rest move of `dq` rad over `t_total` s (smoothstep), knots 10 ms apart:
/// peak speed 1.5 dq / t, peak acceleration 6 dq / t².
fn path(from: Joints, dq: f64, t_total: f64) -> JointPath {
    path_of(0, from, dq, t_total)
}

fn path_of(joint: usize, from: Joints, dq: f64, t_total: f64) -> JointPath {
    cell_harness::smooth_move(from, joint, dq, t_total)
}

fn run(sim: &mut Sim, seconds: f64) -> Vec<Event> {
    let mut events = Vec::new();
    for _ in 0..(seconds / 0.002).ceil() as usize {
        events.extend(sim.advance(0.002));
    }
    events
}

/// The arm, tool down, with the point between its fingertips 1 cm under `p`'s top.
fn fingertips_in(p: &SimPrimitive, near: &Joints) -> Joints {
    let top = p.pose.translation.vector + Vector3::new(0.0, 0.0, p.size.z / 2.0 - 0.01);
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let flange = Isometry3::from_parts(Translation3::from(top), down) * Translation3::new(0.0, 0.0, -TCP);
    let solutions = copycell_kinematics::inverse(&Arm::UR5, &flange);
    copycell_kinematics::closest_within_limits(&solutions, near, &Joints::repeat(-LIMIT), &Joints::repeat(LIMIT))
        .unwrap()
}

fn empty_world() -> World {
    World::default()
}

#[test]
fn a_path_is_followed_to_its_goal_and_one_beyond_a_limit_is_refused() {
    let home = Joints::from(HOME);
    let mut sim = Sim::new(Arm::UR5, settings(Faults::default()), home, empty_world());
    sim.command(RobotCommand { id: CommandId(1), kind: CommandKind::JointPath(path(home, 0.5, 2.0)) });
    assert_eq!(sim.state().command_state, CommandState::Executing);
    run(&mut sim, 2.5);
    let s = sim.state();
    assert_eq!((s.last_command, s.command_state), (Some(CommandId(1)), CommandState::Done));
    assert!((s.q[0] - 0.5).abs() < 1e-9 && s.qd.amax() == 0.0);
    // Too fast: refused, and the arm does not move.
    sim.command(RobotCommand { id: CommandId(2), kind: CommandKind::JointPath(path(s.q, 1.0, 0.5)) });
    assert_eq!(sim.state().command_state, CommandState::Rejected);
    run(&mut sim, 1.0);
    assert_eq!(sim.state().q, s.q);
    // Not starting where the arm is: refused.
    sim.command(RobotCommand { id: CommandId(3), kind: CommandKind::JointPath(path(home, 0.2, 2.0)) });
    assert_eq!(sim.state().command_state, CommandState::Rejected);
}

#[test]
fn a_grasp_attaches_the_primitive_under_the_fingers_and_a_release_places_or_drops_it() {
    let a = suite::paper_structures().swap_remove(0);
    let world = World::laid_out(&a.synth.scene);
    let home = Joints::from(HOME);
    // Put the fingertips inside the first layout primitive: the arm where IK says.
    let target = world.prims[0].clone();
    let q = fingertips_in(&target, &home);
    let mut sim = Sim::new(Arm::UR5, settings(Faults::default()), q, world);
    sim.command(RobotCommand { id: CommandId(1), kind: CommandKind::Gripper { width_m: 0.03, force_n: 20.0 } });
    let events = run(&mut sim, 1.0);
    assert_eq!(events, [Event::Hand(HandEvent::Grasped(target.id))]);
    assert!(sim.state().gripper.holding);
    assert_eq!(sim.world.prims[0].at, Where::Held);
    // Lifted (the shoulder turned) and released in the air: dropped.
    sim.command(RobotCommand { id: CommandId(2), kind: CommandKind::JointPath(path_of(1, q, -0.3, 2.0)) });
    run(&mut sim, 2.5);
    let moved = (sim.world.prims[0].pose.translation.vector - target.pose.translation.vector).norm();
    assert!(moved > 0.05, "the held primitive moves with the flange: {moved}");
    sim.command(RobotCommand { id: CommandId(3), kind: CommandKind::Gripper { width_m: 0.05, force_n: 20.0 } });
    let events = run(&mut sim, 1.0);
    assert_eq!(events, [Event::Hand(HandEvent::Dropped(target.id))]);
    assert!(!sim.state().gripper.holding);
    // Grasp the next one where it lies and let go at once: it stays placed on the table.
    let next = sim.world.prims[1].clone();
    let q2 = fingertips_in(&next, &home);
    let mut sim = Sim::new(Arm::UR5, settings(Faults::default()), q2, sim.world.clone());
    sim.command(RobotCommand { id: CommandId(4), kind: CommandKind::Gripper { width_m: 0.03, force_n: 20.0 } });
    run(&mut sim, 1.0);
    sim.command(RobotCommand { id: CommandId(5), kind: CommandKind::Gripper { width_m: 0.05, force_n: 20.0 } });
    assert_eq!(run(&mut sim, 1.0), [Event::Hand(HandEvent::Placed(next.id))]);
    // Closing where nothing is: the gripper holds nothing.
    let mut empty = Sim::new(Arm::UR5, settings(Faults::default()), home, World::default());
    empty.command(RobotCommand { id: CommandId(6), kind: CommandKind::Gripper { width_m: 0.03, force_n: 20.0 } });
    assert_eq!(run(&mut empty, 1.0), [Event::Hand(HandEvent::ClosedOnNothing)]);
    assert!(!empty.state().gripper.holding);
}

#[test]
fn a_protective_stop_fails_the_command_and_refuses_motion_until_recovered() {
    let home = Joints::from(HOME);
    let faults = Faults { protective_stop_at_s: Some(0.3) };
    let mut sim = Sim::new(Arm::UR5, settings(faults), home, empty_world());
    sim.command(RobotCommand { id: CommandId(1), kind: CommandKind::JointPath(path(home, 0.5, 2.0)) });
    let events = run(&mut sim, 0.5);
    assert!(events.contains(&Event::ProtectiveStop));
    let s = sim.state();
    assert_eq!((s.safety_mode, s.command_state), (SafetyMode::ProtectiveStop, CommandState::Failed));
    let stopped_at = s.q;
    run(&mut sim, 1.0);
    assert_eq!(sim.state().q, stopped_at, "the arm stays where it stopped");
    sim.command(RobotCommand { id: CommandId(2), kind: CommandKind::JointPath(path(stopped_at, 0.1, 1.0)) });
    assert_eq!(sim.state().command_state, CommandState::Rejected);
    assert!(sim.recover().is_ok());
    assert!(sim.recover().is_err(), "nothing left to recover");
    sim.command(RobotCommand { id: CommandId(3), kind: CommandKind::JointPath(path(stopped_at, 0.1, 1.0)) });
    run(&mut sim, 1.5);
    assert_eq!(sim.state().command_state, CommandState::Done);
}

#[test]
fn the_world_file_reads_back_and_a_primitive_held_at_a_crash_counts_as_dropped() {
    let a = suite::paper_structures().swap_remove(0);
    let mut world = World::laid_out(&a.synth.scene);
    world.prims[1].at = Where::Held;
    let path = std::env::temp_dir().join(format!("copycell-mock-world-{}.json", std::process::id()));
    world.save(&path).unwrap();
    let back = World::load(&path).unwrap();
    assert_eq!(back.prims.len(), world.prims.len());
    assert_eq!(back.prims[0], world.prims[0]);
    assert_eq!(back.prims[1].at, Where::Dropped);
    std::fs::remove_file(&path).unwrap();
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig { cases: 128, ..Default::default() })]

    /// A world file of random bytes, or a real one cut short, is read or refused, never a panic.
    #[test]
    fn a_damaged_world_file_is_read_or_refused(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..400), cut in 0usize..4000) {
        let path = std::env::temp_dir().join(format!("copycell-mock-world-fuzz-{}.json", std::process::id()));
        std::fs::write(&path, &bytes).unwrap();
        let _ = World::load(&path);
        let a = suite::paper_structures().swap_remove(0);
        let world = World::laid_out(&a.synth.scene);
        let text = serde_json::to_string(&world.to_json()).unwrap();
        std::fs::write(&path, &text.as_bytes()[..cut.min(text.len())]).unwrap();
        let read = World::read(&path);
        let _ = std::fs::remove_file(&path);
        if cut >= text.len() {
            let back = read.unwrap();
            proptest::prop_assert_eq!((back.scene, back.prims.len()), (world.scene, world.prims.len()));
        } else {
            // Cut short, it is refused, naming the file.
            proptest::prop_assert!(matches!(&read, Err(WorldError::Invalid { .. })), "{:?}", read.map(|w| w.prims.len()));
        }
    }
}

#[test]
fn state_faults_drop_an_even_share_and_hold_the_rest_back() {
    use copycell_mock_robot::state_faults::StateFaults;
    use std::time::{Duration, Instant};
    let home = Joints::from(HOME);
    let state = Sim::new(Arm::UR5, settings(Faults::default()), home, empty_world()).state();
    let t0 = Instant::now();
    let mut faults = StateFaults::new(0.25, Duration::from_millis(100));
    for i in 0..8u64 {
        faults.push(t0 + Duration::from_millis(i), state.clone());
    }
    assert!(faults.due(t0 + Duration::from_millis(50)).is_empty(), "held back for the delay");
    assert_eq!(faults.due(t0 + Duration::from_millis(200)).len(), 6, "one in four dropped");
    let mut clean = StateFaults::new(0.0, Duration::ZERO);
    clean.push(t0, state);
    assert_eq!(clean.due(t0).len(), 1);
}
