//! What every process of the cell does the same way: exit codes, logging to stderr, and
//! reading `cell.toml` with a clear message and exit code 2 when it is wrong; and, for the
//! robot's control loops, real-time scheduling ([`realtime`]); and memory freed after a burst
//! handed back to the system ([`memory`]); and children that stop with their parent
//! ([`child`]).

pub mod child;
pub mod memory;
pub mod realtime;

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use copycell_config::CellConfig;

/// Exit codes of every binary (and of `launch.sh --once`).
pub mod exit {
    /// Done (for `--once`: the scene was built).
    pub const OK: u8 = 0;
    /// A failure at run time: a build failed, a plan was not `solved`, a resource broke.
    pub const FAILED: u8 = 1;
    /// Bad input or configuration: a file-level problem the user must fix.
    pub const BAD_INPUT: u8 = 2;
    /// Asked about a cell that is not running (`copycell status`, operator commands).
    pub const NOT_RUNNING: u8 = 3;
}

/// The configuration file used when none is given: `config/cell.toml` under the current
/// folder (the supervisor always passes one explicitly).
pub fn default_config_path() -> PathBuf {
    PathBuf::from("config/cell.toml")
}

/// Logs to stderr as `<time> <level> <process>: message`; `RUST_LOG` overrides `level`.
pub fn init_logging(process: &'static str, level: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(format!("{level},iceoryx2=warn")));
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(false)
        .try_init();
    tracing::debug!(process, "logging started");
}

/// Loads `cell.toml`; on failure prints the error (file, key, reason) to stderr.
pub fn load_config(path: &Path) -> Result<CellConfig, ExitCode> {
    CellConfig::load(path).map_err(|e| {
        eprintln!("error: {e}");
        ExitCode::from(exit::BAD_INPUT)
    })
}
