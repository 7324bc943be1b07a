//! The plan (`assembly-plan/1`): a build order, and for each step what to pick and where
//! to place it, in the target structure's own (world) frame.

use serde::{Deserialize, Serialize};

use crate::content_id::ContentId;
use crate::input_error::{InputError, finite};
use crate::name::Name;
use crate::pose::{Pose, PoseJson};

pub const PLAN_FORMAT: &str = "assembly-plan/1";

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlanStatus {
    /// Every kept detection matched, all constraints hold.
    Solved,
    /// Physically valid, but some detections are unmatched.
    Partial,
    /// No physically valid plan was found in the budget.
    Failed,
}

/// The STRIPS operator that placed a step's object (the paper's Rotate is `Step::rotated`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Operator {
    PutOnTable,
    PutOn,
    PutOnAlongX,
    PutOnAlongY,
}

impl Operator {
    /// How many supports the operator rests its object on.
    pub fn support_count(self) -> usize {
        match self {
            Operator::PutOnTable => 0,
            Operator::PutOn => 1,
            Operator::PutOnAlongX | Operator::PutOnAlongY => 2,
        }
    }
}

/// The ids a placed object rests on: at most two, kept inline.
pub type Supports = arrayvec::ArrayVec<Name, 2>;

/// One pick-and-place of the build.
#[derive(Clone, Debug, PartialEq)]
pub struct Step {
    /// The layout id of the object moved.
    pub object: Name,
    pub type_name: Name,
    pub operator: Operator,
    /// What it rests on: nothing (the table), one primitive, or two (a bridge).
    pub supports: Supports,
    /// The object's own x axis lies along world y (yaw 90°).
    pub rotated: bool,
    /// The index into `scene.target` this object matches, `None` if inferred.
    pub detection: Option<usize>,
    pub pick: Pose,
    pub place: Pose,
    /// Added here: the fraction of the object's projected area the scene's camera would see
    /// in the planned structure, in [0, 1]. Written for inferred objects when the scene has
    /// a camera: an inferred object the camera would see much of is one it should have seen.
    pub visible_fraction: Option<f64>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    /// The scene this plan was made for (not part of the paper's file, added here).
    pub scene_id: Option<ContentId>,
    pub status: PlanStatus,
    pub reward: f64,
    pub rollouts: u64,
    pub elapsed_ms: f64,
    pub seed: u64,
    pub steps: Vec<Step>,
    pub unmatched_detections: Vec<usize>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlanJson {
    pub format: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scene_id: Option<String>,
    pub status: PlanStatus,
    pub reward: f64,
    pub rollouts: u64,
    pub elapsed_ms: f64,
    pub seed: u64,
    pub steps: Vec<StepJson>,
    pub unmatched_detections: Vec<usize>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepJson {
    pub object: String,
    #[serde(rename = "type")]
    pub type_name: String,
    pub operator: Operator,
    pub supports: Vec<String>,
    pub rotated: bool,
    pub detection: Option<usize>,
    pub pick: PoseJson,
    pub place: PoseJson,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub visible_fraction: Option<f64>,
}

impl Plan {
    pub fn from_json_str(text: &str) -> Result<Plan, InputError> {
        let json: PlanJson = InputError::from_json(text)?;
        Plan::from_json(&json)
    }

    pub fn from_json(json: &PlanJson) -> Result<Plan, InputError> {
        if json.format != PLAN_FORMAT {
            return Err(InputError::field("format", format!("is `{}`, expected `{PLAN_FORMAT}`", json.format)));
        }
        let scene_id = match &json.scene_id {
            None => None,
            Some(s) => Some(
                ContentId::parse(s)
                    .ok_or_else(|| InputError::field("scene_id", format!("`{s}` is not a 16-digit hex id")))?,
            ),
        };
        finite("reward", json.reward)?;
        finite("elapsed_ms", json.elapsed_ms)?;
        let steps = json
            .steps
            .iter()
            .enumerate()
            .map(|(i, s)| {
                let at = format!("steps[{i}]");
                if s.supports.len() != s.operator.support_count() || s.supports.len() > 2 {
                    return Err(InputError::field(
                        format!("{at}.supports"),
                        format!(
                            "{:?} rests on {} supports, not {}",
                            s.operator,
                            s.operator.support_count(),
                            s.supports.len()
                        ),
                    ));
                }
                let name = |field: String, text: &str| Name::new(text).map_err(|r| InputError::field(field, r));
                if let Some(v) = s.visible_fraction
                    && !(v.is_finite() && (0.0..=1.0).contains(&v))
                {
                    return Err(InputError::field(format!("{at}.visible_fraction"), format!("{v} must lie in [0, 1]")));
                }
                Ok(Step {
                    object: name(format!("{at}.object"), &s.object)?,
                    type_name: name(format!("{at}.type"), &s.type_name)?,
                    operator: s.operator,
                    supports: s
                        .supports
                        .iter()
                        .enumerate()
                        .map(|(k, id)| name(format!("{at}.supports[{k}]"), id))
                        .collect::<Result<Supports, _>>()?,
                    rotated: s.rotated,
                    detection: s.detection,
                    pick: Pose::from_json(&s.pick).map_err(|e| e.within(&format!("{at}.pick")))?,
                    place: Pose::from_json(&s.place).map_err(|e| e.within(&format!("{at}.place")))?,
                    visible_fraction: s.visible_fraction,
                })
            })
            .collect::<Result<Vec<_>, InputError>>()?;
        Ok(Plan {
            scene_id,
            status: json.status,
            reward: json.reward,
            rollouts: json.rollouts,
            elapsed_ms: json.elapsed_ms,
            seed: json.seed,
            steps,
            unmatched_detections: json.unmatched_detections.clone(),
        })
    }

    pub fn to_json(&self) -> PlanJson {
        PlanJson {
            format: PLAN_FORMAT.into(),
            scene_id: self.scene_id.map(|id| id.to_string()),
            status: self.status,
            reward: self.reward,
            rollouts: self.rollouts,
            elapsed_ms: self.elapsed_ms,
            seed: self.seed,
            steps: self
                .steps
                .iter()
                .map(|s| StepJson {
                    object: s.object.to_string(),
                    type_name: s.type_name.to_string(),
                    operator: s.operator,
                    supports: s.supports.iter().map(Name::to_string).collect(),
                    rotated: s.rotated,
                    detection: s.detection,
                    pick: s.pick.to_json(),
                    place: s.place.to_json(),
                    visible_fraction: s.visible_fraction,
                })
                .collect(),
            unmatched_detections: self.unmatched_detections.clone(),
        }
    }

    pub fn to_json_string(&self) -> String {
        serde_json::to_string_pretty(&self.to_json()).unwrap_or_default()
    }

    /// The plan's content hash. `elapsed_ms` is left out: it is the one field that may
    /// differ between two runs that made the same plan.
    pub fn id(&self) -> ContentId {
        let mut json = self.to_json();
        json.elapsed_ms = 0.0;
        ContentId::of(&json)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PLAN: &str = r#"{
      "format": "assembly-plan/1", "status": "solved", "reward": 1.0, "rollouts": 159,
      "elapsed_ms": 12.5, "seed": 0,
      "steps": [
        {"object": "L0", "type": "pillar", "operator": "PutOnTable", "supports": [], "rotated": false,
         "detection": null, "pick": {"position": [0.4, -0.3, 0.03], "quat_xyzw": [0, 0, 0, 1]},
         "place": {"position": [0.5, 0.17, 0.03], "quat_xyzw": [0, 0, 0, 1]}},
        {"object": "L2", "type": "brick-80", "operator": "PutOnAlongX", "supports": ["L0", "L1"], "rotated": true,
         "detection": 0, "pick": {"position": [0.5, -0.3, 0.015], "quat_xyzw": [0, 0, 0, 1]},
         "place": {"position": [0.5, 0.2, 0.075], "quat_xyzw": [0, 0, 0.7071068, 0.7071068]}}
      ],
      "unmatched_detections": [4]
    }"#;

    #[test]
    fn reads_and_round_trips() {
        let plan = Plan::from_json_str(PLAN).unwrap();
        assert_eq!(plan.steps[1].operator, Operator::PutOnAlongX);
        assert_eq!(plan.steps[0].detection, None);
        let again = Plan::from_json_str(&plan.to_json_string()).unwrap();
        assert_eq!(again, plan);
    }

    #[test]
    fn id_ignores_elapsed_time_only() {
        let plan = Plan::from_json_str(PLAN).unwrap();
        let mut slower = plan.clone();
        slower.elapsed_ms = 99.0;
        assert_eq!(plan.id(), slower.id());
        let mut other = plan.clone();
        other.seed = 1;
        assert_ne!(plan.id(), other.id());
    }

    #[test]
    fn a_visible_fraction_round_trips_and_one_out_of_range_is_named() {
        let with = PLAN.replacen(r#""detection": null,"#, r#""detection": null, "visible_fraction": 0.25,"#, 1);
        let plan = Plan::from_json_str(&with).unwrap();
        assert_eq!(plan.steps[0].visible_fraction, Some(0.25));
        assert_eq!(Plan::from_json_str(&plan.to_json_string()).unwrap(), plan);
        let e = Plan::from_json_str(&with.replace("0.25", "1.5")).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("steps[0].visible_fraction"));
    }

    #[test]
    fn rejects_wrong_support_counts() {
        let e = Plan::from_json_str(&PLAN.replace("[\"L0\", \"L1\"]", "[\"L0\"]")).unwrap_err();
        assert_eq!(e.field.as_deref(), Some("steps[1].supports"));
    }
}
