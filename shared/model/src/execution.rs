//! Build progress (`cell/execution`): which step of which plan, which phase, and how it went.

use crate::content_id::ContentId;

/// The phases of one pick-and-place step, in order (spec/cell.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[repr(u8)]
pub enum Phase {
    ApproachPick = 0,
    DescendPick = 1,
    Grasp = 2,
    Lift = 3,
    Transfer = 4,
    DescendPlace = 5,
    Release = 6,
    Retreat = 7,
}

impl Phase {
    pub const ALL: [Phase; 8] = [
        Phase::ApproachPick,
        Phase::DescendPick,
        Phase::Grasp,
        Phase::Lift,
        Phase::Transfer,
        Phase::DescendPlace,
        Phase::Release,
        Phase::Retreat,
    ];

    pub fn from_u8(v: u8) -> Option<Phase> {
        Phase::ALL.get(usize::from(v)).copied()
    }

    /// The name used in logs, journals and tools (`approach-pick`, …).
    pub fn name(self) -> &'static str {
        match self {
            Phase::ApproachPick => "approach-pick",
            Phase::DescendPick => "descend-pick",
            Phase::Grasp => "grasp",
            Phase::Lift => "lift",
            Phase::Transfer => "transfer",
            Phase::DescendPlace => "descend-place",
            Phase::Release => "release",
            Phase::Retreat => "retreat",
        }
    }
}

/// What happened to the build at this point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u8)]
pub enum Outcome {
    /// The phase has started.
    Started = 0,
    /// The phase completed (and is journalled).
    Completed = 1,
    /// The phase failed; `detail` says why.
    Failed = 2,
    /// Execution is paused (operator or robot fault).
    Paused = 3,
    /// The build was cancelled.
    Cancelled = 4,
    /// Every step of the plan is done.
    BuildDone = 5,
    /// The plan was rejected before any motion (unreachable, no clearance, …).
    Rejected = 6,
}

impl Outcome {
    pub fn from_u8(v: u8) -> Option<Outcome> {
        use Outcome::*;
        [Started, Completed, Failed, Paused, Cancelled, BuildDone, Rejected].into_iter().find(|o| *o as u8 == v)
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Execution {
    pub plan_id: ContentId,
    /// 0-based step index into the plan.
    pub step_index: u32,
    pub step_count: u32,
    pub phase: Phase,
    pub outcome: Outcome,
    /// A short human-readable note (why it failed, what paused it).
    pub detail: String,
}

impl std::fmt::Display for Execution {
    /// `step 3/11 grasp: Completed`, with `: <detail>` when there is one.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "step {}/{} {}: {:?}", self.step_index + 1, self.step_count, self.phase.name(), self.outcome)?;
        if !self.detail.is_empty() {
            write!(f, ": {}", self.detail)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for p in Phase::ALL {
            assert_eq!(Phase::from_u8(p as u8), Some(p));
        }
        assert_eq!(Phase::from_u8(8), None);
        for v in 0..=6 {
            assert_eq!(Outcome::from_u8(v).unwrap() as u8, v);
        }
        assert_eq!(Outcome::from_u8(7), None);
    }
}
