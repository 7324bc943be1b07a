//! `cell/supervisor`: the process table.

use bytemuck::{NoUninit, Zeroable};
use copycell_model::{ExitInfo, ProcessStatus, ProcessTable};
use iceoryx2::prelude::ZeroCopySend;
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};

use crate::fixed_str::FixedStr;
use crate::header::Header;
use crate::{MessageError, check_count, stored_count};

pub const MAX_PROCESSES: usize = 16;

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema, NoUninit)]
#[repr(C)]
pub struct ProcessMsg {
    pub name: FixedStr<32>,
    pub alive: u8,
    pub has_pid: u8,
    pub has_exit_code: u8,
    pub has_exit_signal: u8,
    pub pid: u32,
    pub started_unix_ms: u64,
    pub restarts: u32,
    pub exit_code: i32,
    pub exit_signal: i32,
    pub has_exit: u32,
    pub last_error: FixedStr<160>,
}

#[derive(Clone, Copy, Debug, ZeroCopySend, Zeroable, Serialize, Deserialize, JsonSchema)]
#[repr(C)]
#[type_name("copycell::SupervisorMsg")]
pub struct SupervisorMsg {
    pub header: Header,
    pub process_count: u32,
    pub reserved: u32,
    /// Unused slots (all zero) are left out of the JSON form.
    #[serde(with = "crate::json::trimmed")]
    #[schemars(with = "Vec<ProcessMsg>", length(max = MAX_PROCESSES))]
    pub processes: [ProcessMsg; MAX_PROCESSES],
}

message!(SupervisorMsg, version 1, "supervisor");

impl SupervisorMsg {
    /// Writes the table; a last error longer than 160 bytes is cut.
    pub fn fill(&mut self, table: &ProcessTable) -> Result<(), MessageError> {
        check_count("processes", table.processes.len(), MAX_PROCESSES)?;
        self.process_count = table.processes.len() as u32;
        for (slot, p) in self.processes.iter_mut().zip(&table.processes) {
            slot.name.set(&p.name, || "process name".into())?;
            slot.alive = u8::from(p.alive);
            slot.has_pid = u8::from(p.pid.is_some());
            slot.pid = p.pid.unwrap_or(0);
            slot.started_unix_ms = p.started_unix_ms;
            slot.restarts = p.restarts;
            slot.has_exit = u32::from(p.last_exit.is_some());
            let exit = p.last_exit.unwrap_or(ExitInfo { code: None, signal: None });
            slot.has_exit_code = u8::from(exit.code.is_some());
            slot.exit_code = exit.code.unwrap_or(0);
            slot.has_exit_signal = u8::from(exit.signal.is_some());
            slot.exit_signal = exit.signal.unwrap_or(0);
            slot.last_error.set_truncated(&p.last_error);
        }
        Ok(())
    }

    pub fn to_domain(&self) -> Result<ProcessTable, MessageError> {
        let processes = self.processes[..stored_count("processes", self.process_count, MAX_PROCESSES)?]
            .iter()
            .map(|p| {
                Ok(ProcessStatus {
                    name: p.name.to_string(|| "process name".into())?,
                    alive: p.alive != 0,
                    pid: (p.has_pid != 0).then_some(p.pid),
                    started_unix_ms: p.started_unix_ms,
                    restarts: p.restarts,
                    last_exit: (p.has_exit != 0).then_some(ExitInfo {
                        code: (p.has_exit_code != 0).then_some(p.exit_code),
                        signal: (p.has_exit_signal != 0).then_some(p.exit_signal),
                    }),
                    last_error: p.last_error.to_string(|| "last error".into())?,
                })
            })
            .collect::<Result<Vec<_>, MessageError>>()?;
        Ok(ProcessTable { processes })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testing::zeroed;

    #[test]
    fn round_trip_is_exact() {
        let table = ProcessTable {
            processes: vec![
                ProcessStatus {
                    name: "perception".into(),
                    alive: true,
                    pid: Some(4242),
                    started_unix_ms: 1_797_000_000_123,
                    restarts: 2,
                    last_exit: Some(ExitInfo { code: None, signal: Some(9) }),
                    last_error: String::new(),
                },
                ProcessStatus {
                    name: "planner".into(),
                    alive: false,
                    pid: None,
                    started_unix_ms: 0,
                    restarts: 0,
                    last_exit: None,
                    last_error: "not built yet".into(),
                },
                ProcessStatus {
                    name: "motion".into(),
                    alive: false,
                    pid: Some(17),
                    started_unix_ms: 5,
                    restarts: 10,
                    last_exit: Some(ExitInfo { code: Some(101), signal: None }),
                    last_error: "gave up after 10 restarts".into(),
                },
            ],
        };
        let mut msg = zeroed::<SupervisorMsg>();
        msg.fill(&table).unwrap();
        assert_eq!(msg.to_domain().unwrap(), table);
        let too_many = ProcessTable { processes: vec![table.processes[0].clone(); MAX_PROCESSES + 1] };
        assert!(zeroed::<SupervisorMsg>().fill(&too_many).is_err());
    }
}
