//! `--once`: follow one scene through the part of the pipeline that exists, and decide
//! how the run ends: 0 built (or the last existing stage done), 1 failed, 2 bad input.

use std::path::PathBuf;
use std::time::Instant;

use copycell_model::{ContentId, Execution, Outcome, Plan, PlanStatus};
use copycell_process::exit;

/// The last stage of the pipeline that is built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LastStage {
    /// Only perception exists: done when the scene is published.
    Scene,
    /// The planner exists but not motion: done when the plan for the scene arrives.
    Plan,
    /// Motion exists but no robot side: motion runs `--dry-run`, and the run is done when it
    /// has planned and checked every motion of the plan.
    Check,
    /// Motion and a robot side exist: done when the build finishes.
    Build,
}

/// How a `--once` run ends.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Finish {
    pub code: u8,
    pub message: String,
}

pub struct OnceWatch {
    scene_id: ContentId,
    last: LastStage,
    plan_id: Option<ContentId>,
    /// The `.error` file perception writes if it rejects the scene's inbox file.
    rejected: PathBuf,
    deadline: Instant,
}

impl OnceWatch {
    pub fn new(scene_id: ContentId, last: LastStage, rejected: PathBuf, deadline: Instant) -> OnceWatch {
        OnceWatch { scene_id, last, plan_id: None, rejected, deadline }
    }

    /// Ends the run if perception rejected the scene, or if time is up.
    pub fn check(&self, now: Instant) -> Option<Finish> {
        if let Ok(error) = std::fs::read_to_string(&self.rejected) {
            return Some(self.on_rejected(&error));
        }
        (now >= self.deadline).then(|| Finish {
            code: exit::FAILED,
            message: "gave up waiting: --once-timeout-s passed before the build ended".into(),
        })
    }

    pub fn on_scene(&mut self, id: ContentId, name: &str) -> Option<Finish> {
        (id == self.scene_id && self.last == LastStage::Scene).then(|| Finish {
            code: exit::OK,
            message: format!("perception published scene `{name}` ({id}); the planner is not built yet, so this is as far as the cell goes"),
        })
    }

    pub fn on_plan(&mut self, plan_id: ContentId, plan: &Plan) -> Option<Finish> {
        if plan.scene_id != Some(self.scene_id) {
            return None;
        }
        self.plan_id = Some(plan_id);
        if plan.status != PlanStatus::Solved {
            return Some(Finish {
                code: exit::FAILED,
                message: format!(
                    "the plan for scene {} is {:?}, not solved (reward {:.3})",
                    self.scene_id, plan.status, plan.reward
                ),
            });
        }
        (self.last == LastStage::Plan).then(|| Finish {
            code: exit::OK,
            message: format!(
                "planned scene {} in {} steps ({plan_id}); motion is not built yet, so this is as far as the cell goes",
                self.scene_id,
                plan.steps.len()
            ),
        })
    }

    pub fn on_execution(&mut self, e: &Execution) -> Option<Finish> {
        if !matches!(self.last, LastStage::Build | LastStage::Check) || Some(e.plan_id) != self.plan_id {
            return None;
        }
        match e.outcome {
            Outcome::BuildDone if self.last == LastStage::Check => Some(Finish {
                code: exit::OK,
                message: format!(
                    "planned scene {} in {} steps ({}), and motion {}; the robot side is not built yet, so this is as far as the cell goes",
                    self.scene_id, e.step_count, e.plan_id, e.detail
                ),
            }),
            Outcome::BuildDone => Some(Finish {
                code: exit::OK,
                message: format!(
                    "planned scene {} in {} steps ({}), and built it: {}",
                    self.scene_id, e.step_count, e.plan_id, e.detail
                ),
            }),
            Outcome::Failed | Outcome::Rejected | Outcome::Cancelled => Some(Finish {
                code: exit::FAILED,
                message: format!(
                    "the build of plan {} ended at step {}/{}: {:?}: {}",
                    e.plan_id,
                    e.step_index + 1,
                    e.step_count,
                    e.outcome,
                    e.detail
                ),
            }),
            Outcome::Started | Outcome::Completed | Outcome::Paused => None,
        }
    }

    /// The scene file was rejected by perception.
    fn on_rejected(&self, error: &str) -> Finish {
        Finish { code: exit::BAD_INPUT, message: format!("the scene was rejected: {}", error.trim()) }
    }

    /// A process was given up by the supervisor.
    pub fn on_gave_up(&self, name: &str, reason: &str, exit_code: Option<i32>) -> Finish {
        let code = if exit_code == Some(i32::from(exit::BAD_INPUT)) { exit::BAD_INPUT } else { exit::FAILED };
        Finish { code, message: format!("{name}: {reason}") }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use copycell_model::Phase;

    fn watch(last: LastStage) -> OnceWatch {
        OnceWatch::new(
            ContentId(5),
            last,
            PathBuf::from("/nonexistent/x.error"),
            Instant::now() + std::time::Duration::from_secs(60),
        )
    }

    #[test]
    fn time_runs_out_and_rejections_end_the_run() {
        let w = OnceWatch::new(ContentId(5), LastStage::Scene, PathBuf::from("/nonexistent"), Instant::now());
        assert_eq!(w.check(Instant::now()).unwrap().code, exit::FAILED);
        let file = std::env::temp_dir().join(format!("copycell-once-{}.error", std::process::id()));
        std::fs::write(&file, "target.csv: line 3: truncated\n").unwrap();
        let w = OnceWatch::new(
            ContentId(5),
            LastStage::Scene,
            file.clone(),
            Instant::now() + std::time::Duration::from_secs(60),
        );
        let f = w.check(Instant::now()).unwrap();
        assert_eq!(f.code, exit::BAD_INPUT);
        assert!(f.message.contains("line 3"));
        std::fs::remove_file(file).unwrap();
        assert!(watch(LastStage::Scene).check(Instant::now()).is_none());
    }

    fn plan(scene: u64, status: PlanStatus) -> Plan {
        Plan {
            scene_id: Some(ContentId(scene)),
            status,
            reward: 1.0,
            rollouts: 1,
            elapsed_ms: 1.0,
            seed: 0,
            steps: vec![],
            unmatched_detections: vec![],
        }
    }

    #[test]
    fn ends_at_the_last_stage_that_exists() {
        let mut w = watch(LastStage::Scene);
        assert_eq!(w.on_scene(ContentId(4), "old"), None, "another scene is not ours");
        assert_eq!(w.on_scene(ContentId(5), "demo").unwrap().code, exit::OK);

        let mut w = watch(LastStage::Plan);
        assert_eq!(w.on_scene(ContentId(5), "demo"), None);
        assert_eq!(w.on_plan(ContentId(9), &plan(4, PlanStatus::Solved)), None);
        assert_eq!(w.on_plan(ContentId(9), &plan(5, PlanStatus::Solved)).unwrap().code, exit::OK);
        let mut w = watch(LastStage::Plan);
        assert_eq!(w.on_plan(ContentId(9), &plan(5, PlanStatus::Partial)).unwrap().code, exit::FAILED);
    }

    #[test]
    fn follows_the_build_of_its_plan() {
        let mut w = watch(LastStage::Build);
        let e = |plan, outcome| Execution {
            plan_id: ContentId(plan),
            step_index: 2,
            step_count: 3,
            phase: Phase::Retreat,
            outcome,
            detail: String::new(),
        };
        assert_eq!(w.on_execution(&e(9, Outcome::BuildDone)), None, "no plan yet");
        assert_eq!(w.on_plan(ContentId(9), &plan(5, PlanStatus::Solved)), None);
        assert_eq!(w.on_execution(&e(8, Outcome::BuildDone)), None, "another plan's build");
        assert_eq!(w.on_execution(&e(9, Outcome::Completed)), None);
        assert_eq!(w.on_execution(&e(9, Outcome::BuildDone)).unwrap().code, exit::OK);
        assert_eq!(w.on_execution(&e(9, Outcome::Failed)).unwrap().code, exit::FAILED);
        assert_eq!(w.on_gave_up("planner", "x", Some(2)).code, exit::BAD_INPUT);
        assert_eq!(w.on_rejected("bad").code, exit::BAD_INPUT);
    }
}
