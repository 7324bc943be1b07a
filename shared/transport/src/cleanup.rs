//! An instance's shared-memory files: find them, and remove them once nobody uses them.
//!
//! iceoryx2 keeps data in `/dev/shm/<prefix>…` and static service and node records under
//! its root path (`/tmp/iceoryx2/` by default). A clean shutdown removes almost all of them;
//! tests and the supervisor check that nothing of their prefix is left, and tests remove
//! what a killed process left behind.

use std::path::{Path, PathBuf};

use iceoryx2::config::Config;

/// The folders iceoryx2 writes an instance's files to.
pub fn roots(config: &Config) -> Vec<PathBuf> {
    let root = PathBuf::from(config.global.root_path().to_string());
    vec![PathBuf::from("/dev/shm"), root]
}

fn prefix_of(config: &Config) -> String {
    config.global.prefix.to_string()
}

/// Every file and folder (recursively) under the iceoryx2 folders whose name starts with
/// the instance's prefix.
pub fn files(config: &Config) -> Vec<PathBuf> {
    let prefix = prefix_of(config);
    let mut found = Vec::new();
    for root in roots(config) {
        collect(&root, &prefix, &mut found, 0);
    }
    found.sort();
    found
}

fn collect(dir: &Path, prefix: &str, found: &mut Vec<PathBuf>, depth: usize) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        let path = entry.path();
        let name = entry.file_name();
        if name.to_string_lossy().starts_with(prefix) {
            found.push(path);
        } else if depth < 3 && entry.file_type().is_ok_and(|t| t.is_dir()) {
            collect(&path, prefix, found, depth + 1);
        }
    }
}

/// Removes every file of the instance. Only call it when no process of the instance runs.
/// Returns what was removed.
pub fn remove_all(config: &Config) -> Vec<PathBuf> {
    let found = files(config);
    for path in &found {
        let _ = if path.is_dir() { std::fs::remove_dir_all(path) } else { std::fs::remove_file(path) };
        // A node's folder (`nodes/<id>/`) is named by its id, not the prefix: remove it
        // once empty.
        if let Some(parent) = path.parent()
            && parent.parent().is_some_and(|g| g.ends_with("nodes"))
        {
            let _ = std::fs::remove_dir(parent);
        }
    }
    found
}

/// The processes with a live node under the instance's prefix: (node name, pid).
pub fn alive_nodes(config: &Config) -> Vec<(String, i32)> {
    use iceoryx2::node::NodeView;
    use iceoryx2::prelude::{CallbackProgression, Node, NodeState};
    let mut alive = Vec::new();
    let _ = Node::<crate::Ipc>::list(config, |state| {
        if let NodeState::Alive(view) = &state
            && let Some(details) = view.details()
        {
            alive.push((details.name().to_string(), details.process_id().value()));
        }
        CallbackProgression::Continue
    });
    alive
}

/// Removes the instance's files if no node of the instance is alive (dead nodes are
/// cleaned up first). Returns the files removed, or `None` if a node is still alive.
/// A node created between the check and the removal would lose its files: call this
/// only when the instance is meant to be down (the supervisor, after its last child).
pub fn remove_if_unused(config: &Config) -> Option<Vec<PathBuf>> {
    use iceoryx2::prelude::{CallbackProgression, Node, NodeState};
    let mut alive = 0;
    let listed = Node::<crate::Ipc>::list(config, |state| {
        match state {
            NodeState::Alive(_) => alive += 1,
            NodeState::Dead(dead) => {
                let _ = dead.try_remove_stale_resources();
            }
            NodeState::Inaccessible(_) | NodeState::Undefined(_) => alive += 1,
        }
        CallbackProgression::Continue
    });
    if listed.is_err() || alive > 0 {
        return None;
    }
    Some(remove_all(config))
}
