//! `cell/plan`: plan id, scene id, status and the steps of the build.

use bytemuck::{NoUninit, Zeroable};
use copycell_model::{ContentId, Operator, Plan, PlanStatus, Step, Supports};
use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::fixed_str::FixedStr;
use crate::header::Header;
use crate::pose_msg::PoseMsg;
use crate::scene_msg::MAX_DETECTIONS;
use crate::{MessageError, check_count, stored_count};

pub const MAX_STEPS: usize = 64;
const NO_DETECTION: i32 = -1;
const NO_VISIBILITY: f64 = -1.0;

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema, NoUninit)]
#[repr(C)]
pub struct StepMsg {
    pub object: FixedStr<32>,
    pub type_name: FixedStr<32>,
    pub supports: [FixedStr<32>; 2],
    pub support_count: u8,
    /// 0 PutOnTable, 1 PutOn, 2 PutOnAlongX, 3 PutOnAlongY.
    pub operator: u8,
    pub rotated: u8,
    pub reserved: u8,
    /// Index into the scene's target, or -1 for an inferred object.
    pub detection: i32,
    /// The fraction the scene's camera would see, in [0, 1], or -1 if not given.
    pub visible_fraction: f64,
    pub pick: PoseMsg,
    pub place: PoseMsg,
}

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
#[type_name("copycell::PlanMsg")]
pub struct PlanMsg {
    pub header: Header,
    /// [`Plan::id`]: the content hash, without the elapsed time.
    pub plan_id: u64,
    /// The scene planned for, 0 if unknown.
    pub scene_id: u64,
    /// 0 solved, 1 partial, 2 failed.
    pub status: u32,
    pub step_count: u32,
    pub reward: f64,
    pub rollouts: u64,
    pub elapsed_ms: f64,
    pub seed: u64,
    pub unmatched_count: u32,
    pub reserved: u32,
    /// Unused slots (all zero) are left out of the JSON form.
    #[serde(with = "crate::json::trimmed")]
    #[schemars(with = "Vec<u32>", length(max = MAX_DETECTIONS))]
    pub unmatched_detections: [u32; MAX_DETECTIONS],
    /// Unused slots (all zero) are left out of the JSON form.
    #[serde(with = "crate::json::trimmed")]
    #[schemars(with = "Vec<StepMsg>", length(max = MAX_STEPS))]
    pub steps: [StepMsg; MAX_STEPS],
}

message!(PlanMsg, version 2, "plan");

const OPERATORS: [Operator; 4] = [Operator::PutOnTable, Operator::PutOn, Operator::PutOnAlongX, Operator::PutOnAlongY];
const STATUSES: [PlanStatus; 3] = [PlanStatus::Solved, PlanStatus::Partial, PlanStatus::Failed];

impl PlanMsg {
    /// Writes `plan` and its id ([`Plan::id`], computed once by the caller: hashing is
    /// far slower than the copy) into a zeroed message.
    pub fn fill(&mut self, plan: &Plan, id: ContentId) -> Result<(), MessageError> {
        check_count("steps", plan.steps.len(), MAX_STEPS)?;
        check_count("unmatched_detections", plan.unmatched_detections.len(), MAX_DETECTIONS)?;
        self.plan_id = id.0;
        self.scene_id = plan.scene_id.map_or(0, |id| id.0);
        self.status = STATUSES.iter().position(|s| *s == plan.status).unwrap_or(2) as u32;
        self.reward = plan.reward;
        self.rollouts = plan.rollouts;
        self.elapsed_ms = plan.elapsed_ms;
        self.seed = plan.seed;
        self.unmatched_count = plan.unmatched_detections.len() as u32;
        for (slot, d) in self.unmatched_detections.iter_mut().zip(&plan.unmatched_detections) {
            *slot = u32::try_from(*d)
                .map_err(|_| MessageError::invalid("unmatched_detections", format!("index {d} too large")))?;
        }
        self.step_count = plan.steps.len() as u32;
        for (i, (slot, s)) in self.steps.iter_mut().zip(&plan.steps).enumerate() {
            // Field names are only formatted when something is wrong.
            let what = |f: &'static str| move || format!("steps[{i}].{f}");
            slot.object.set_name(&s.object);
            slot.type_name.set_name(&s.type_name);
            for (dst, id) in slot.supports.iter_mut().zip(&s.supports) {
                dst.set_name(id);
            }
            slot.support_count = s.supports.len() as u8;
            slot.operator = OPERATORS.iter().position(|o| *o == s.operator).unwrap_or(0) as u8;
            slot.rotated = u8::from(s.rotated);
            slot.detection = match s.detection {
                None => NO_DETECTION,
                Some(d) => {
                    i32::try_from(d).map_err(|_| MessageError::invalid(what("detection")(), "index too large"))?
                }
            };
            slot.visible_fraction = match s.visible_fraction {
                None => NO_VISIBILITY,
                Some(v) if v.is_finite() && (0.0..=1.0).contains(&v) => v,
                Some(v) => {
                    return Err(MessageError::invalid(what("visible_fraction")(), format!("{v} is not in [0, 1]")));
                }
            };
            slot.pick = PoseMsg::from_pose(&s.pick);
            slot.place = PoseMsg::from_pose(&s.place);
        }
        Ok(())
    }

    pub fn plan_id(&self) -> ContentId {
        ContentId(self.plan_id)
    }

    pub fn to_domain(&self) -> Result<Plan, MessageError> {
        let status = *STATUSES
            .get(self.status as usize)
            .ok_or_else(|| MessageError::invalid("status", format!("unknown status code {}", self.status)))?;
        // A plain loop: steps are built in place, not moved through iterator adapters.
        let stored = &self.steps[..stored_count("steps", self.step_count, MAX_STEPS)?];
        let mut steps = Vec::with_capacity(stored.len());
        for (i, s) in stored.iter().enumerate() {
            let what = |f: &'static str| move || format!("steps[{i}].{f}");
            let operator = *OPERATORS.get(usize::from(s.operator)).ok_or_else(|| {
                MessageError::invalid(what("operator")(), format!("unknown operator code {}", s.operator))
            })?;
            let mut supports = Supports::new();
            for id in &s.supports[..stored_count("supports", u32::from(s.support_count), 2)?] {
                supports.push(id.name(what("supports"))?);
            }
            let detection = match s.detection {
                NO_DETECTION => None,
                d => Some(usize::try_from(d).map_err(|_| MessageError::invalid(what("detection")(), format!("{d}")))?),
            };
            steps.push(Step {
                object: s.object.name(what("object"))?,
                type_name: s.type_name.name(what("type"))?,
                operator,
                supports,
                rotated: s.rotated != 0,
                detection,
                pick: s.pick.to_pose(what("pick"))?,
                place: s.place.to_pose(what("place"))?,
                visible_fraction: match s.visible_fraction {
                    NO_VISIBILITY => None,
                    v if v.is_finite() && (0.0..=1.0).contains(&v) => Some(v),
                    v => {
                        return Err(MessageError::invalid(what("visible_fraction")(), format!("{v} is not in [0, 1]")));
                    }
                },
            });
        }
        let unmatched = self.unmatched_detections
            [..stored_count("unmatched_detections", self.unmatched_count, MAX_DETECTIONS)?]
            .iter()
            .map(|d| *d as usize)
            .collect();
        Ok(Plan {
            scene_id: (self.scene_id != 0).then_some(ContentId(self.scene_id)),
            status,
            reward: self.reward,
            rollouts: self.rollouts,
            elapsed_ms: self.elapsed_ms,
            seed: self.seed,
            steps,
            unmatched_detections: unmatched,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::zeroed;
    use copycell_model::samples::plan;

    #[test]
    fn round_trip_is_exact() {
        for n in [0, 5, MAX_STEPS] {
            let p = plan(n);
            let mut msg = zeroed::<PlanMsg>();
            msg.fill(&p, p.id()).unwrap();
            assert_eq!(msg.to_domain().unwrap(), p);
            assert_eq!(msg.plan_id(), p.id());
        }
    }

    #[test]
    fn refuses_too_many_steps_and_bad_codes() {
        let mut msg = zeroed::<PlanMsg>();
        let long = plan(MAX_STEPS + 1);
        assert!(msg.fill(&long, long.id()).is_err());
        msg.fill(&plan(2), ContentId(1)).unwrap();
        msg.steps[1].operator = 9;
        assert!(msg.to_domain().is_err());
        msg.steps[1].operator = 0;
        msg.status = 7;
        assert!(msg.to_domain().is_err());
    }
}
