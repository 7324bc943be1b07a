//! The robot's readers against random and mutated input: they may reject, never panic. The
//! URDF reader gets random bytes and the shipped URDF cut short or with bytes replaced; the
//! `motion ik` / `fk` argument parsers get random text; the journal reader gets random bytes.
//! `fuzz/` runs the same for longer.
#![allow(clippy::unwrap_used)] // a test that cannot unwrap has failed

use std::path::Path;

use copycell_kinematics::{Arm, UrdfArm, inverse};
use copycell_motion::kinematics_cli::{parse_joints, parse_pose, robot};
use proptest::prelude::*;

fn urdf() -> String {
    std::fs::read_to_string(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../config/ur5.urdf")).unwrap()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn a_journal_of_random_bytes_is_read_or_refused(bytes in proptest::collection::vec(any::<u8>(), 0..300)) {
        let dir = std::env::temp_dir().join(format!("copycell-fuzz-journal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("journal");
        std::fs::write(&path, &bytes).unwrap();
        if let Ok(j) = copycell_motion::journal::Journal::open(&path) {
            for e in j.entries() {
                let _ = j.progress(e.plan()).next(64);
            }
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn random_text_never_panics(text in ".{0,400}") {
        let _ = UrdfArm::parse(&text, Path::new("fuzz.urdf"));
        let _ = robot(&text);
        if let Ok(pose) = parse_pose(&text) {
            let _ = inverse(&Arm::UR5, &pose);
        }
        let _ = parse_joints(&text);
    }

    #[test]
    fn a_mutated_urdf_is_read_or_refused(cut in 0usize..6000, at in 0usize..6000, byte in 32u8..127) {
        let text = urdf();
        let cut = cut.min(text.len());
        let _ = UrdfArm::parse(&text[..text.floor_char_boundary(cut)], Path::new("cut.urdf"));
        let mut bytes = text.into_bytes();
        let at = at % bytes.len();
        bytes[at] = byte;
        let _ = UrdfArm::parse(&String::from_utf8_lossy(&bytes), Path::new("mutated.urdf"));
    }

    #[test]
    fn any_numbers_give_a_pose_answer_or_a_clear_refusal(v in proptest::collection::vec(-1e3f64..1e3, 7)) {
        let text = v.iter().map(f64::to_string).collect::<Vec<_>>().join(" ");
        match parse_pose(&text) {
            Ok(pose) => {
                for q in inverse(&Arm::UR5, &pose) {
                    prop_assert!(q.iter().all(|a| a.is_finite()));
                }
            }
            Err(e) => prop_assert!(e.to_string().contains("--pose")),
        }
    }
}
