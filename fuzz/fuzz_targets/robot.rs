//! The robot's inputs: a URDF file, and the `motion ik` / `motion fk` arguments.
#![no_main]
use std::path::Path;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = copycell_kinematics::UrdfArm::parse(&text, Path::new("fuzz.urdf"));
    let _ = copycell_motion::kinematics_cli::parse_pose(&text);
    let _ = copycell_motion::kinematics_cli::parse_joints(&text);
    let _ = copycell_motion::kinematics_cli::robot(&text);
});
