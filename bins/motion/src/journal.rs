//! The build journal (`var/<prefix>/state/journal`): each completed phase of each step, and
//! how each build ended, appended and fsynced before the arm does anything further, so a
//! restarted `motion` knows exactly what is done. It never repeats a completed release and
//! never skips a step.
//!
//! One entry per line, so the file reads as a log:
//!
//! ```text
//! 72a5e9fd9e104316 3 release
//! 72a5e9fd9e104316 3 retreat
//! 72a5e9fd9e104316 done
//! ```
//!
//! A process killed while appending leaves at most one partial last line; reading drops it
//! (that phase is then not done, and is redone). Any other line that does not parse is an
//! error naming the file and the line: the journal is never guessed at.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};

use copycell_model::ContentId;
use copycell_model::execution::Phase;

/// How a build ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ending {
    /// Every step placed, the arm home.
    Done,
    /// An operator cancelled it.
    Cancelled,
}

impl Ending {
    fn word(self) -> &'static str {
        match self {
            Ending::Done => "done",
            Ending::Cancelled => "cancelled",
        }
    }
}

/// One line of the journal.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Entry {
    /// A phase of step `step` (0-based) completed.
    Phase {
        plan: ContentId,
        step: u32,
        phase: Phase,
    },
    Ended {
        plan: ContentId,
        ending: Ending,
    },
}

impl Entry {
    pub fn plan(&self) -> ContentId {
        match self {
            Entry::Phase { plan, .. } | Entry::Ended { plan, .. } => *plan,
        }
    }

    fn line(&self) -> String {
        match self {
            Entry::Phase { plan, step, phase } => format!("{plan} {step} {}\n", phase.name()),
            Entry::Ended { plan, ending } => format!("{plan} {}\n", ending.word()),
        }
    }

    fn parse(line: &str) -> Result<Entry, String> {
        let words: Vec<&str> = line.split(' ').collect();
        let plan = words
            .first()
            .and_then(|w| ContentId::parse(w))
            .ok_or_else(|| "does not start with a 16-hex-digit plan id".to_string())?;
        match words[1..] {
            ["done"] => Ok(Entry::Ended { plan, ending: Ending::Done }),
            ["cancelled"] => Ok(Entry::Ended { plan, ending: Ending::Cancelled }),
            [step, phase] => {
                let step = step.parse().map_err(|_| format!("step `{step}` is not a step index"))?;
                let phase = Phase::ALL
                    .into_iter()
                    .find(|p| p.name() == phase)
                    .ok_or_else(|| format!("`{phase}` is not a phase"))?;
                Ok(Entry::Phase { plan, step, phase })
            }
            _ => Err("is neither `<plan> <step> <phase>` nor `<plan> done|cancelled`".into()),
        }
    }
}

/// Where a build stands: the phases done, in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct Progress {
    /// The last completed (step, phase), if any.
    pub last: Option<(u32, Phase)>,
    pub ended: Option<Ending>,
}

impl Progress {
    /// The next (step, phase) to carry out, or `None` once the last phase of the last of
    /// `step_count` steps is done (only the way home is left).
    pub fn next(&self, step_count: u32) -> Option<(u32, Phase)> {
        let (step, phase) = match self.last {
            None => (0, Phase::ApproachPick),
            Some((step, Phase::Retreat)) => (step + 1, Phase::ApproachPick),
            Some((step, phase)) => (step, Phase::ALL[phase as usize + 1]),
        };
        (step < step_count).then_some((step, phase))
    }
}

#[derive(Debug, thiserror::Error)]
pub enum JournalError {
    #[error("{path}: {source}")]
    Io { path: PathBuf, source: std::io::Error },
    #[error("{path}, line {line}: {reason}")]
    Corrupt { path: PathBuf, line: usize, reason: String },
}

/// The journal file, open for appending.
pub struct Journal {
    path: PathBuf,
    file: File,
    entries: Vec<Entry>,
}

impl Journal {
    /// Opens (or creates) the journal at `path` and reads what it holds.
    pub fn open(path: &Path) -> Result<Journal, JournalError> {
        let io = |source| JournalError::Io { path: path.to_path_buf(), source };
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(io)?;
        }
        let bytes = match std::fs::read(path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Vec::new(),
            Err(e) => return Err(io(e)),
        };
        let complete = bytes.iter().rposition(|&b| b == b'\n').map_or(0, |i| i + 1);
        if complete < bytes.len() {
            tracing::warn!(
                "{}: dropping a partial last line ({} bytes), written when the process was killed",
                path.display(),
                bytes.len() - complete
            );
        }
        let text = std::str::from_utf8(&bytes[..complete]).map_err(|e| JournalError::Corrupt {
            path: path.to_path_buf(),
            line: 0,
            reason: format!("not UTF-8: {e}"),
        })?;
        let entries = text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.is_empty())
            .map(|(i, l)| {
                Entry::parse(l).map_err(|reason| JournalError::Corrupt {
                    path: path.to_path_buf(),
                    line: i + 1,
                    reason: format!("`{l}` {reason}"),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        // Cut a partial line off, so the next entry starts on a line of its own.
        let file = OpenOptions::new().create(true).append(true).open(path).map_err(io)?;
        file.set_len(complete as u64).map_err(io)?;
        Ok(Journal { path: path.to_path_buf(), file, entries })
    }

    /// Appends `entry` and waits until it is on disk.
    pub fn append(&mut self, entry: Entry) -> Result<(), JournalError> {
        let io = |source| JournalError::Io { path: self.path.clone(), source };
        self.file.write_all(entry.line().as_bytes()).map_err(io)?;
        self.file.sync_data().map_err(io)?;
        self.entries.push(entry);
        Ok(())
    }

    pub fn entries(&self) -> &[Entry] {
        &self.entries
    }

    /// Where the build of `plan` stands.
    pub fn progress(&self, plan: ContentId) -> Progress {
        let mut progress = Progress::default();
        for e in self.entries.iter().filter(|e| e.plan() == plan) {
            match *e {
                Entry::Phase { step, phase, .. } => progress.last = Some((step, phase)),
                Entry::Ended { ending, .. } => progress.ended = Some(ending),
            }
        }
        progress
    }

    /// The completed phases of `plan`, in the order they were journalled.
    pub fn phases_of(&self, plan: ContentId) -> Vec<(u32, Phase)> {
        self.entries
            .iter()
            .filter_map(|e| match *e {
                Entry::Phase { plan: p, step, phase } if p == plan => Some((step, phase)),
                _ => None,
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn temp(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("copycell-journal-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        dir.join("state/journal")
    }

    #[test]
    fn entries_survive_a_reopen_and_a_partial_last_line_is_dropped() {
        let path = temp("reopen");
        let plan = ContentId(0x72a5e9fd9e104316);
        let mut j = Journal::open(&path).unwrap();
        j.append(Entry::Phase { plan, step: 0, phase: Phase::ApproachPick }).unwrap();
        j.append(Entry::Phase { plan, step: 0, phase: Phase::DescendPick }).unwrap();
        drop(j);
        // Killed while appending the grasp.
        let mut f = OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(b"72a5e9fd9e104316 0 gra").unwrap();
        drop(f);
        let mut j = Journal::open(&path).unwrap();
        assert_eq!(j.progress(plan).last, Some((0, Phase::DescendPick)));
        assert_eq!(j.progress(plan).next(3), Some((0, Phase::Grasp)));
        j.append(Entry::Phase { plan, step: 0, phase: Phase::Grasp }).unwrap();
        j.append(Entry::Ended { plan, ending: Ending::Done }).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert_eq!(
            text,
            "72a5e9fd9e104316 0 approach-pick\n72a5e9fd9e104316 0 descend-pick\n72a5e9fd9e104316 0 grasp\n72a5e9fd9e104316 done\n"
        );
        assert_eq!(Journal::open(&path).unwrap().progress(plan).ended, Some(Ending::Done));
        let _ = std::fs::remove_dir_all(path.parent().unwrap().parent().unwrap());
    }

    #[test]
    fn progress_runs_through_the_phases_and_steps() {
        let p = |last| Progress { last, ended: None };
        assert_eq!(p(None).next(2), Some((0, Phase::ApproachPick)));
        assert_eq!(p(Some((0, Phase::Release))).next(2), Some((0, Phase::Retreat)));
        assert_eq!(p(Some((0, Phase::Retreat))).next(2), Some((1, Phase::ApproachPick)));
        assert_eq!(p(Some((1, Phase::Retreat))).next(2), None, "only the way home is left");
    }

    #[test]
    fn a_corrupt_line_is_an_error_naming_the_file_and_the_line() {
        let path = temp("corrupt");
        std::fs::create_dir_all(path.parent().unwrap()).unwrap();
        std::fs::write(&path, "72a5e9fd9e104316 0 approach-pick\n72a5e9fd9e104316 0 jump\n").unwrap();
        let e = Journal::open(&path).err().unwrap().to_string();
        assert!(e.contains("journal, line 2") && e.contains("`jump` is not a phase"), "{e}");
        std::fs::write(&path, "hello\n").unwrap();
        let e = Journal::open(&path).err().unwrap().to_string();
        assert!(e.contains("line 1") && e.contains("plan id"), "{e}");
        let _ = std::fs::remove_dir_all(path.parent().unwrap().parent().unwrap());
    }
}
