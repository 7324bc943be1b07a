//! Which processes make up a cell, and how each is started.
//!
//! Every cell process binary is started as `<binary> run --config <cell.toml>`, with
//! `COPYCELL_PREFIX` set to the instance's prefix. Binaries are looked up beside the
//! `copycell` executable; a process whose binary is not built yet is reported as such
//! and the cell runs without it.

use std::path::{Path, PathBuf};

use copycell_config::Backend;

/// One process the supervisor runs.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ProcessSpec {
    /// The name in logs, the process table and `var/<prefix>/log/<name>.log`.
    pub name: &'static str,
    pub binary: &'static str,
    /// The issue that brings the process, for the "not built yet" message.
    pub arrives_with: &'static str,
    /// Arguments after `run --config <cell.toml>`.
    pub args: Vec<&'static str>,
}

/// The processes of a cell with `backend`, in start order (stopped in reverse, so the
/// robot side goes last and the executive can still stop the arm).
pub fn cell_processes(backend: Backend) -> Vec<ProcessSpec> {
    let p = |name, binary, arrives_with| ProcessSpec { name, binary, arrives_with, args: Vec::new() };
    let mut specs = vec![
        p("perception", "perception", "issue 2"),
        p("planner", "planner", "issue 3"),
        p("motion", "motion", "issue 4"),
    ];
    match backend {
        Backend::Mock => specs.push(p("mock-robot", "mock-robot", "issue 5")),
        Backend::Ur => specs.push(p("ur-bridge", "ur-bridge", "issue 5")),
        Backend::UrSim => {
            // mock-ur simulates the primitives on its table, as mock-robot does.
            specs.push(ProcessSpec { args: vec!["--primitives"], ..p("mock-ur", "mock-ur", "issue 5") });
            specs.push(p("ur-bridge", "ur-bridge", "issue 5"));
        }
    }
    specs
}

/// The folder holding the cell's binaries: the one of the running executable.
pub fn binary_dir() -> PathBuf {
    std::env::current_exe().ok().and_then(|p| p.parent().map(Path::to_path_buf)).unwrap_or_else(|| PathBuf::from("."))
}

/// The cell's processes as they can run from the binaries in `dir`: without a robot side
/// built, motion runs `--dry-run` (it plans and checks every motion, and commands nothing).
pub fn runnable(mut specs: Vec<ProcessSpec>, dir: &Path) -> Vec<ProcessSpec> {
    let robot_side = |s: &ProcessSpec| matches!(s.name, "mock-robot" | "ur-bridge" | "mock-ur");
    let robot_built = specs.iter().filter(|s| robot_side(s)).all(|s| find_binary(dir, s).is_some());
    if !robot_built {
        for s in specs.iter_mut().filter(|s| s.name == "motion") {
            s.args.push("--dry-run");
        }
    }
    specs
}

/// The binary of `spec` in `dir`, if it has been built.
pub fn find_binary(dir: &Path, spec: &ProcessSpec) -> Option<PathBuf> {
    let path = dir.join(spec.binary);
    path.is_file().then_some(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_backend_picks_the_robot_side() {
        let names = |b| cell_processes(b).iter().map(|s| s.name).collect::<Vec<_>>();
        assert_eq!(names(Backend::Mock), ["perception", "planner", "motion", "mock-robot"]);
        assert_eq!(names(Backend::Ur), ["perception", "planner", "motion", "ur-bridge"]);
        assert_eq!(names(Backend::UrSim), ["perception", "planner", "motion", "mock-ur", "ur-bridge"]);
    }
}
