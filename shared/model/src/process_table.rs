//! The supervisor's process table (`cell/supervisor`): who runs, since when, how often it
//! was restarted and how it last ended.

/// How a process last ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ExitInfo {
    /// The exit code, if it exited.
    pub code: Option<i32>,
    /// The signal that killed it, if one did.
    pub signal: Option<i32>,
}

impl std::fmt::Display for ExitInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match (self.code, self.signal) {
            (Some(c), _) => write!(f, "exit code {c}"),
            (None, Some(s)) => write!(f, "killed by signal {s}"),
            (None, None) => f.write_str("ended"),
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct ProcessStatus {
    pub name: String,
    pub alive: bool,
    pub pid: Option<u32>,
    /// When the current (or last) run started, in ms since the Unix epoch.
    pub started_unix_ms: u64,
    pub restarts: u32,
    pub last_exit: Option<ExitInfo>,
    /// The last error the supervisor knows of (a failed spawn, the restart limit, …).
    pub last_error: String,
}

#[derive(Clone, Debug, PartialEq, Default)]
pub struct ProcessTable {
    pub processes: Vec<ProcessStatus>,
}
