//! Fully populated sample values, for the tests and benchmarks of every crate.
//!
//! Not used by the cell itself. The values are realistic rather than round (odd scores,
//! tilted quaternions, tiny offsets) so that exactness checks mean something.

use nalgebra::{IsometryMatrix3, Matrix3, UnitQuaternion, Vector3};

use crate::{
    Camera, ContentId, Detection, LayoutPrimitive, Library, Name, Operator, Plan, PlanStatus, Pose, PrimitiveType,
    Scene, Step,
};

fn name(text: &str) -> Name {
    Name::new(text).unwrap_or_else(|e| panic!("sample name {text}: {e}"))
}

fn pose(i: usize) -> Pose {
    Pose::new(
        Vector3::new(0.1 * i as f64, -0.3, 0.015 + 1e-17 * i as f64),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1 * i as f64 + 1e-3),
    )
}

/// A scene with `n` layout primitives and `n` detections of two types, with or without
/// a camera.
pub fn scene(n: usize, with_camera: bool) -> Scene {
    let library = Library::new(vec![
        PrimitiveType {
            name: name("brick-80"),
            size: Vector3::new(0.08, 0.04, 0.03),
            mass_kg: 0.05,
            bop_obj_id: Some(7),
            model_center: Vector3::zeros(),
        },
        PrimitiveType {
            name: name("cube"),
            size: Vector3::new(0.04, 0.04, 0.04),
            mass_kg: 0.04,
            bop_obj_id: None,
            model_center: Vector3::new(0.001, -0.002, 0.003),
        },
    ])
    .unwrap_or_default();
    Scene {
        name: format!("sample-{n}"),
        table_z: 0.0125,
        epsilon_m: 0.01,
        library,
        layout: (0..n)
            .map(|i| LayoutPrimitive {
                id: name(&format!("L{i}")),
                type_name: name(if i % 2 == 0 { "brick-80" } else { "cube" }),
                pose: pose(i),
            })
            .collect(),
        target: (0..n)
            .map(|i| Detection { type_name: name("cube"), score: 0.95 + i as f64 * 1e-4, pose: pose(i + 100) })
            .collect(),
        camera: with_camera.then(|| Camera {
            t_world_camera: IsometryMatrix3::new(Vector3::new(1.0, 0.2, 0.4), Vector3::new(0.3, -1.2, 0.7)),
            k: Matrix3::new(600.0, 0.0, 360.0, 0.0, 601.5, 270.0, 0.0, 0.0, 1.0),
            width: 720,
            height: 540,
        }),
        foreground: None,
    }
}

/// A partial plan of `n` steps using every operator in turn.
pub fn plan(n: usize) -> Plan {
    const OPS: [Operator; 4] = [Operator::PutOnTable, Operator::PutOn, Operator::PutOnAlongX, Operator::PutOnAlongY];
    Plan {
        scene_id: Some(ContentId(0xfeed_beef)),
        status: PlanStatus::Partial,
        reward: 0.875,
        rollouts: 159,
        elapsed_ms: 12.345678,
        seed: 42,
        steps: (0..n)
            .map(|i| {
                let op = OPS[i % 4];
                Step {
                    object: name(&format!("L{i}")),
                    type_name: name("brick-80"),
                    operator: op,
                    supports: (0..op.support_count()).map(|k| name(&format!("L{k}"))).collect(),
                    rotated: i % 3 == 0,
                    detection: (i % 2 == 0).then_some(i / 2),
                    pick: Pose::new(Vector3::new(0.4, -0.3 + 0.01 * i as f64, 0.015), UnitQuaternion::identity()),
                    place: Pose::new(
                        Vector3::new(0.5, 0.2, 0.015 + 0.03 * i as f64),
                        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
                    ),
                    visible_fraction: (i % 2 == 1).then_some(0.125 * (i % 8) as f64),
                }
            })
            .collect(),
        unmatched_detections: vec![4, 9],
    }
}
