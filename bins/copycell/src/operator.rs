//! Operator commands (`copycell pause|resume|cancel|recover|stop`): send one on
//! `cell/control`, and report every process's answer, and which processes did not answer.

use copycell_model::{ControlCommand, ControlOutcome, ControlReply, ProcessTable};
use copycell_process::exit;

/// What to print and the exit code, from the replies and the supervisor's process table.
pub fn report(command: ControlCommand, replies: &[ControlReply], table: Option<&ProcessTable>) -> (String, u8) {
    let mut lines = Vec::new();
    for r in replies {
        let outcome = match r.outcome {
            ControlOutcome::Done => "done",
            ControlOutcome::Refused => "refused",
            ControlOutcome::NotHandled => "not handled",
        };
        lines.push(format!("{}: {outcome}: {}", r.responder, r.detail));
    }
    if let Some(table) = table {
        for p in &table.processes {
            if replies.iter().any(|r| r.responder == p.name) {
                continue;
            }
            let why = if p.alive {
                "running, but did not answer in time".to_owned()
            } else if p.last_error.is_empty() {
                "not running".to_owned()
            } else {
                format!("not running ({})", p.last_error)
            };
            lines.push(format!("{}: {why}", p.name));
        }
    }
    let code = if replies.is_empty() && table.is_none() {
        lines.push(format!("no cell is running (nobody answered `{command}`, and there is no supervisor)"));
        exit::NOT_RUNNING
    } else if replies.iter().any(|r| r.outcome == ControlOutcome::Done) {
        exit::OK
    } else {
        lines.push(format!("no process carried out `{command}`"));
        exit::FAILED
    };
    (lines.join("\n"), code)
}

#[cfg(test)]
mod tests {
    use super::*;
    use copycell_model::ProcessStatus;

    #[test]
    fn reports_answers_and_silence() {
        let replies = vec![ControlReply {
            responder: "perception".into(),
            command: ControlCommand::Pause,
            outcome: ControlOutcome::NotHandled,
            detail: "no build to pause".into(),
        }];
        let status = |name: &str, alive, err: &str| ProcessStatus {
            name: name.into(),
            alive,
            pid: None,
            started_unix_ms: 0,
            restarts: 0,
            last_exit: None,
            last_error: err.into(),
        };
        let table =
            ProcessTable { processes: vec![status("perception", true, ""), status("planner", false, "not built yet")] };
        let (text, code) = report(ControlCommand::Pause, &replies, Some(&table));
        assert_eq!(code, exit::FAILED);
        assert!(text.contains("perception: not handled: no build to pause"), "{text}");
        assert!(text.contains("planner: not running (not built yet)"), "{text}");
        assert_eq!(report(ControlCommand::Stop, &[], None).1, exit::NOT_RUNNING);
        let done = vec![ControlReply { outcome: ControlOutcome::Done, ..replies[0].clone() }];
        assert_eq!(report(ControlCommand::Pause, &done, None).1, exit::OK);
    }
}
