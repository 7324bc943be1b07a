//! `cell/execution`: build progress for operators and tools.

use bytemuck::Zeroable;
use copycell_model::{ContentId, Execution, Outcome, Phase};
use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::MessageError;
use crate::fixed_str::FixedStr;
use crate::header::Header;

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
#[type_name("copycell::ExecutionMsg")]
pub struct ExecutionMsg {
    pub header: Header,
    pub plan_id: u64,
    pub step_index: u32,
    pub step_count: u32,
    pub phase: u8,
    pub outcome: u8,
    pub reserved: [u8; 6],
    pub detail: FixedStr<160>,
}

message!(ExecutionMsg, version 1, "execution");

impl ExecutionMsg {
    /// Writes `e`; a detail longer than 160 bytes is cut.
    pub fn fill(&mut self, e: &Execution) {
        self.plan_id = e.plan_id.0;
        self.step_index = e.step_index;
        self.step_count = e.step_count;
        self.phase = e.phase as u8;
        self.outcome = e.outcome as u8;
        self.detail.set_truncated(&e.detail);
    }

    pub fn to_domain(&self) -> Result<Execution, MessageError> {
        Ok(Execution {
            plan_id: ContentId(self.plan_id),
            step_index: self.step_index,
            step_count: self.step_count,
            phase: Phase::from_u8(self.phase)
                .ok_or_else(|| MessageError::invalid("phase", format!("unknown code {}", self.phase)))?,
            outcome: Outcome::from_u8(self.outcome)
                .ok_or_else(|| MessageError::invalid("outcome", format!("unknown code {}", self.outcome)))?,
            detail: self.detail.to_string(|| "detail".into())?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::zeroed;

    #[test]
    fn round_trip_is_exact() {
        let e = Execution {
            plan_id: ContentId(99),
            step_index: 3,
            step_count: 11,
            phase: Phase::DescendPlace,
            outcome: Outcome::Completed,
            detail: "placed L3 on L1, L2 — 0.4 mm off".into(),
        };
        let mut msg = zeroed::<ExecutionMsg>();
        msg.fill(&e);
        assert_eq!(msg.to_domain().unwrap(), e);
        msg.phase = 8;
        assert!(msg.to_domain().is_err());
    }
}
