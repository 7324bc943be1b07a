//! The primitives around the emulated controller, without a socket: the first closing move of
//! a build lays its primitives out, the fingers stall on the primitive between them and the
//! gripper says holding, it moves with the flange, and opening places it (on the table) or
//! drops it (in the air); the world to save says so. Fingers closing on nothing close fully.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use copycell_kinematics::{Arm, Joints, closest_within_limits, inverse};
use copycell_mock_ur::controller::ControllerState;
use copycell_mock_ur::gripper_emulation::Gripper;
use copycell_mock_ur::workcell::Workcell;
use copycell_planner::suite;
use copycell_sim_world::{HandEvent, SimPrimitive, Where, World};

use copycell_ur_text::robotiq::{Request, Var, pos_of};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

const TCP: f64 = 0.15;
const DT: f64 = 0.002;

/// The arm, tool down and fingers across the primitive's y, the fingertips 1 cm under its top.
fn over(p: &SimPrimitive, near: &Joints) -> [f64; 6] {
    let top = p.pose.translation.vector + Vector3::new(0.0, 0.0, p.size.z / 2.0 - 0.01);
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let flange =
        Isometry3::from_parts(Translation3::from(top), p.pose.rotation * down) * Translation3::new(0.0, 0.0, -TCP);
    let limit = Joints::repeat(6.0);
    closest_within_limits(&inverse(&Arm::UR5, &flange), near, &-limit, &limit).unwrap().into()
}

fn run(cell: &mut Workcell, c: &ControllerState, g: &mut Gripper, seconds: f64) -> Vec<HandEvent> {
    let mut events = Vec::new();
    for _ in 0..(seconds / DT) as usize {
        g.tick(DT);
        events.extend(cell.tick(c, g));
    }
    events
}

fn request(g: &mut Gripper, width: f64) {
    g.answer(&Request::Set(vec![(Var::Pos, pos_of(width)), (Var::Spe, 255), (Var::Gto, 1)]));
}

#[test]
fn the_fingers_hold_the_primitive_between_them_carry_it_and_let_go() {
    let dir = std::env::temp_dir().join(format!("copycell-workcell-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scene = suite::paper_structures().swap_remove(0).synth.scene;
    let (plan, _) = copycell_planner::solve(&scene, &copycell_planner::Settings::default(), &mut || false).unwrap();
    std::fs::write(dir.join("build-scene.json"), scene.to_json_string()).unwrap();
    std::fs::write(dir.join("build-plan.json"), plan.to_json_string()).unwrap();
    let layout = World::laid_out(&scene);
    let home = Joints::from([0.0, -1.57, 1.57, -1.57, -1.57, 0.0]);
    let mut c = ControllerState::running_at(over(&layout.prims[0], &home)).on_arm(Arm::UR5);
    let mut g = Gripper::new(None).unwrap();
    g.answer(&Request::Set(vec![(Var::Act, 1)]));
    let mut cell = Workcell::new(&dir, TCP);
    run(&mut cell, &c, &mut g, 1.0);
    assert_eq!(cell.world().scene, None, "nothing laid out before the build's first grasp");

    // Closing: the build's primitives are laid out, and the fingers stall on the first one.
    request(&mut g, 0.0);
    let events = run(&mut cell, &c, &mut g, 1.0);
    assert_eq!(events, [HandEvent::Grasped(layout.prims[0].id)]);
    assert_eq!((cell.world().scene, cell.world().build), (Some(scene.id()), Some(plan.id())));
    assert!(g.stalled_on_object());
    let width = layout.prims[0].extent_along(&(c.arm.forward(&Joints::from(c.q)).rotation * Vector3::y()));
    assert!((g.width() - width).abs() < 1e-6, "the fingers stop at its width: {} against {width}", g.width());

    // Lifted 10 cm (the shoulder turned) and opened in the air: it moved along, and dropped.
    let before = cell.world().prims[0].pose.translation.vector;
    c.q[1] -= 0.15;
    run(&mut cell, &c, &mut g, 0.1);
    let moved = (cell.world().prims[0].pose.translation.vector - before).norm();
    assert!(moved > 0.05, "the held primitive moves with the flange: {moved}");
    request(&mut g, 0.085);
    assert_eq!(run(&mut cell, &c, &mut g, 1.0), [HandEvent::Dropped(layout.prims[0].id)]);

    // The next one grasped where it lies and let go at once: placed on the table.
    c.q = over(&layout.prims[1], &home);
    request(&mut g, 0.0);
    assert_eq!(run(&mut cell, &c, &mut g, 1.0), [HandEvent::Grasped(layout.prims[1].id)]);
    request(&mut g, 0.085);
    assert_eq!(run(&mut cell, &c, &mut g, 1.0), [HandEvent::Placed(layout.prims[1].id)]);

    // The world to save says so (once), and a closing move over nothing closes fully.
    let (path, saved) = cell.take_unsaved().unwrap();
    assert_eq!(path, dir.join("mock-world.json"));
    assert!(cell.take_unsaved().is_none(), "taken once");
    assert_eq!((saved.prims[0].at, saved.prims[0].picks), (Where::Dropped, 1));
    assert_eq!((saved.prims[1].at, saved.prims[1].picks), (Where::Placed, 1));
    c.q = home.into();
    request(&mut g, 0.0);
    assert!(run(&mut cell, &c, &mut g, 1.0).is_empty());
    assert!(!g.stalled_on_object() && g.width() < 1e-9);
    std::fs::remove_dir_all(&dir).unwrap();
}
