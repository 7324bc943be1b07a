//! The inbox folder: scene files and scene folders dropped in by operators or upstream
//! tools.
//!
//! Only complete entries are taken: names starting with `.` or ending in `.tmp`, `.part`,
//! `.partial` or `~` are left alone (write there, then rename), and an entry must keep its
//! size and time stamps unchanged for the settle time. A taken entry moves to `accepted/`;
//! a bad one moves to `rejected/` with a `.error` file beside it that says why.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// What an entry looked like at the last scan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Signature {
    bytes: u64,
    files: u64,
    modified: Option<SystemTime>,
}

pub struct Inbox {
    dir: PathBuf,
    accepted: PathBuf,
    rejected: PathBuf,
    settle: Duration,
    seen: HashMap<PathBuf, (Signature, Instant)>,
    /// Entries taken but not movable out of the inbox: not taken again until they change.
    stuck: HashMap<PathBuf, Signature>,
}

impl Inbox {
    pub fn new(dir: PathBuf, accepted: PathBuf, rejected: PathBuf, settle: Duration) -> std::io::Result<Inbox> {
        for d in [&dir, &accepted, &rejected] {
            std::fs::create_dir_all(d)?;
        }
        Ok(Inbox { dir, accepted, rejected, settle, seen: HashMap::new(), stuck: HashMap::new() })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The entries that are complete now, oldest first (by time stamp, then name), so that
    /// of several scenes taken at once the newest is published last.
    pub fn ready(&mut self, now: Instant) -> Vec<PathBuf> {
        let Ok(entries) = std::fs::read_dir(&self.dir) else {
            return Vec::new();
        };
        let mut present = Vec::new();
        let mut ready: Vec<(Option<SystemTime>, PathBuf)> = Vec::new();
        for entry in entries.flatten() {
            let path = entry.path();
            if !is_candidate(&path) {
                continue;
            }
            let Some(sig) = signature(&path) else { continue };
            present.push(path.clone());
            if self.stuck.get(&path) == Some(&sig) {
                continue;
            }
            match self.seen.get(&path) {
                Some((old, since)) if *old == sig => {
                    if now.duration_since(*since) >= self.settle {
                        ready.push((sig.modified, path));
                    }
                }
                _ => {
                    self.seen.insert(path, (sig, now));
                }
            }
        }
        self.seen.retain(|p, _| present.contains(p));
        self.stuck.retain(|p, _| present.contains(p));
        ready.sort();
        ready.into_iter().map(|(_, path)| path).collect()
    }

    /// Moves a taken entry to `accepted/`.
    pub fn accept(&mut self, entry: &Path) -> std::io::Result<PathBuf> {
        let accepted = self.accepted.clone();
        self.move_out(entry, &accepted)
    }

    /// Moves a bad entry to `rejected/` and writes `<name>.error` beside it.
    pub fn reject(&mut self, entry: &Path, reason: &str) -> std::io::Result<PathBuf> {
        let rejected = self.rejected.clone();
        let dest = self.move_out(entry, &rejected)?;
        let mut error = dest.clone().into_os_string();
        error.push(".error");
        copycell_config::durable::write_atomic(Path::new(&error), format!("{reason}\n").as_bytes())?;
        Ok(dest)
    }
}

impl Inbox {
    /// Moves `entry` into `dir` (re-created if someone removed it). If it cannot be moved,
    /// it is remembered so that it is not taken again while it stays as it is.
    fn move_out(&mut self, entry: &Path, dir: &Path) -> std::io::Result<PathBuf> {
        self.seen.remove(entry);
        let dest = unique_destination(dir, entry);
        let moved = std::fs::create_dir_all(dir).and_then(|()| std::fs::rename(entry, &dest));
        if let Err(e) = moved {
            if let Some(sig) = signature(entry) {
                self.stuck.insert(entry.to_path_buf(), sig);
            }
            return Err(e);
        }
        Ok(dest)
    }
}

fn is_candidate(path: &Path) -> bool {
    let Some(name) = path.file_name().and_then(|n| n.to_str()) else {
        return false;
    };
    !(name.starts_with('.')
        || name.ends_with('~')
        || [".tmp", ".part", ".partial", ".swp"].iter().any(|s| name.ends_with(s)))
}

fn signature(path: &Path) -> Option<Signature> {
    let meta = std::fs::metadata(path).ok()?;
    if meta.is_file() {
        return Some(Signature { bytes: meta.len(), files: 1, modified: meta.modified().ok() });
    }
    if !meta.is_dir() {
        return None;
    }
    let mut sig = Signature { bytes: 0, files: 0, modified: meta.modified().ok() };
    for entry in std::fs::read_dir(path).ok()?.flatten() {
        let m = entry.metadata().ok()?;
        sig.bytes += m.len();
        sig.files += 1;
        sig.modified = sig.modified.max(m.modified().ok());
    }
    Some(sig)
}

/// `dir/name`, or `dir/name.1`, `dir/name.2`, … if taken (a file may be dropped twice).
fn unique_destination(dir: &Path, entry: &Path) -> PathBuf {
    let name = entry.file_name().map(|n| n.to_os_string()).unwrap_or_default();
    let mut dest = dir.join(&name);
    let mut n = 1;
    while dest.exists() || Path::new(&format!("{}.error", dest.display())).exists() {
        let mut next = name.clone();
        next.push(format!(".{n}"));
        dest = dir.join(next);
        n += 1;
    }
    dest
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh folder for one test, removed when the test ends, pass or fail.
    struct TempRoot(PathBuf);

    impl std::ops::Deref for TempRoot {
        type Target = Path;
        fn deref(&self) -> &Path {
            &self.0
        }
    }

    impl Drop for TempRoot {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn temp() -> TempRoot {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let d = std::env::temp_dir().join(format!(
            "copycell-inbox-{}-{}",
            std::process::id(),
            N.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
        ));
        let _ = std::fs::remove_dir_all(&d);
        TempRoot(d)
    }

    #[test]
    fn the_oldest_entry_comes_first_whatever_its_name() {
        let root = temp();
        let mut inbox =
            Inbox::new(root.join("inbox"), root.join("accepted"), root.join("rejected"), Duration::from_millis(10))
                .unwrap();
        let (old, new) = (inbox.dir().join("scene-b.json"), inbox.dir().join("scene-a.json"));
        std::fs::write(&old, "{}").unwrap();
        std::fs::write(&new, "{}").unwrap();
        let an_hour_ago = SystemTime::now() - Duration::from_secs(3600);
        std::fs::File::options().write(true).open(&old).unwrap().set_modified(an_hour_ago).unwrap();
        let t0 = Instant::now();
        assert!(inbox.ready(t0).is_empty());
        assert_eq!(inbox.ready(t0 + Duration::from_millis(20)), vec![old, new]);
    }

    #[test]
    fn takes_only_settled_complete_entries() {
        let root = temp();
        let mut inbox =
            Inbox::new(root.join("inbox"), root.join("accepted"), root.join("rejected"), Duration::from_millis(100))
                .unwrap();
        let t0 = Instant::now();
        std::fs::write(inbox.dir().join("a.json"), "{}").unwrap();
        std::fs::write(inbox.dir().join(".hidden.json"), "{}").unwrap();
        std::fs::write(inbox.dir().join("b.json.tmp"), "{}").unwrap();
        assert!(inbox.ready(t0).is_empty(), "first sight only starts the clock");
        assert!(inbox.ready(t0 + Duration::from_millis(50)).is_empty(), "not settled yet");
        let ready = inbox.ready(t0 + Duration::from_millis(150));
        assert_eq!(ready, vec![inbox.dir().join("a.json")]);

        // A file still growing restarts its clock.
        std::fs::write(inbox.dir().join("c.csv"), "1").unwrap();
        inbox.ready(t0 + Duration::from_millis(200));
        std::fs::write(inbox.dir().join("c.csv"), "12").unwrap();
        assert!(!inbox.ready(t0 + Duration::from_millis(400)).contains(&inbox.dir().join("c.csv")));
        assert!(inbox.ready(t0 + Duration::from_millis(600)).contains(&inbox.dir().join("c.csv")));
    }

    #[test]
    fn an_entry_that_cannot_be_moved_is_not_taken_again_until_it_changes() {
        let root = temp();
        let mut inbox =
            Inbox::new(root.join("inbox"), root.join("accepted"), root.join("rejected"), Duration::ZERO).unwrap();
        let entry = inbox.dir().join("stuck.json");
        std::fs::write(&entry, "{}").unwrap();
        // A file where the folder should be: the move fails.
        std::fs::remove_dir_all(root.join("accepted")).unwrap();
        std::fs::write(root.join("accepted"), "not a folder").unwrap();
        let t0 = Instant::now();
        inbox.ready(t0);
        assert_eq!(inbox.ready(t0), vec![entry.clone()]);
        assert!(inbox.accept(&entry).is_err());
        inbox.ready(t0);
        assert!(inbox.ready(t0).is_empty(), "not taken again as it is");
        std::fs::write(&entry, "{\"changed\": 1}").unwrap();
        inbox.ready(t0);
        assert_eq!(inbox.ready(t0), vec![entry], "taken again once it changed");
    }

    #[test]
    fn rejects_with_an_error_file_and_never_overwrites() {
        let root = temp();
        let mut inbox =
            Inbox::new(root.join("inbox"), root.join("accepted"), root.join("rejected"), Duration::ZERO).unwrap();
        for round in 0..2 {
            let f = inbox.dir().join("bad.csv");
            std::fs::write(&f, format!("garbage {round}")).unwrap();
            let dest = inbox.reject(&f, "line 1: truncated").unwrap();
            assert!(!f.exists());
            let err = std::fs::read_to_string(format!("{}.error", dest.display())).unwrap();
            assert_eq!(err, "line 1: truncated\n");
        }
        assert!(root.join("rejected/bad.csv").exists() && root.join("rejected/bad.csv.1").exists());
        std::fs::write(inbox.dir().join("ok.json"), "{}").unwrap();
        std::fs::remove_dir_all(root.join("accepted")).unwrap();
        inbox.accept(&inbox.dir().join("ok.json")).unwrap();
        assert!(root.join("accepted/ok.json").exists(), "accepted/ is re-created");
    }
}
