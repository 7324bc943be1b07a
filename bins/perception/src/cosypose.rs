//! CosyPose `predicted_scene.json`: `objects[]` with a `label` (`obj_000007`), a `score`
//! and `TWO`, the object's 4×4 pose (m) in CosyPose's world, which is the camera frame of
//! its first view.

use copycell_model::InputError;
use copycell_model::pose::{isometry_from_rows, to_quaternion_form};
use nalgebra::Isometry3;
use serde::Deserialize;

#[derive(Deserialize)]
struct PredictedScene {
    objects: Vec<PredictedObject>,
}

#[derive(Deserialize)]
struct PredictedObject {
    label: String,
    /// Missing scores count as 1 (CosyPose's multi-view output may omit them).
    score: Option<f64>,
    #[serde(rename = "TWO")]
    two: [[f64; 4]; 4],
}

#[derive(Clone, Debug, PartialEq)]
pub struct CosyEstimate {
    /// Index in `objects`, for messages.
    pub index: usize,
    pub label: String,
    pub score: f64,
    /// Object pose in the first view's camera frame.
    pub t_camera_object: Isometry3<f64>,
}

pub fn parse(text: &str) -> Result<Vec<CosyEstimate>, InputError> {
    let scene: PredictedScene = InputError::from_json(text)?;
    scene
        .objects
        .into_iter()
        .enumerate()
        .map(|(index, o)| {
            let at = |f: &str| format!("objects[{index}].{f}");
            let score = o.score.unwrap_or(1.0);
            if !score.is_finite() || score < 0.0 {
                return Err(InputError::field(at("score"), format!("{score} must be a number ≥ 0")));
            }
            let t_camera_object =
                to_quaternion_form(&isometry_from_rows(&o.two).map_err(|r| InputError::field(at("TWO"), r))?);
            Ok(CosyEstimate { index, label: o.label, score, t_camera_object })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_objects() {
        let text = r#"{"objects": [{"label": "obj_000004", "score": 0.98,
            "TWO": [[1, 0, 0, 0.1], [0, 1, 0, -0.05], [0, 0, 1, 0.6], [0, 0, 0, 1]]}],
            "cameras": [{"TWC": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}]}"#;
        let est = parse(text).unwrap();
        assert_eq!(est[0].label, "obj_000004");
        assert!((est[0].t_camera_object.translation.z - 0.6).abs() < 1e-15);
    }

    #[test]
    fn rejects_bad_objects() {
        let bad_rot = r#"{"objects": [{"label": "obj_000004", "score": 0.9, "TWO": [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 0], [0, 0, 0, 1]]}]}"#;
        let e = parse(bad_rot).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("objects[0].TWO"));
        assert!(e.reason.contains("reflection"), "{e}");
        let neg = bad_rot.replace("0.9", "-0.9");
        assert_eq!(parse(&neg).unwrap_err().field.as_deref(), Some("objects[0].score"));
        let e = parse(r#"{"objects": [{"label": "obj_000004"}]}"#).unwrap_err();
        assert!(e.reason.contains("TWO"), "{e}");
    }
}
