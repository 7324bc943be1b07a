//! Process logs: each child's output goes to `var/<prefix>/log/<name>.log`, rotated by
//! size, and to the terminal as `[name] line`.

use std::fs::{File, OpenOptions};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

/// A log file that rotates to `<name>.log.1`, `.2`, … when it reaches `max_bytes`.
pub struct RotatingLog {
    path: PathBuf,
    file: Option<File>,
    size: u64,
    max_bytes: u64,
    keep: u32,
}

impl RotatingLog {
    pub fn open(path: PathBuf, max_bytes: u64, keep: u32) -> std::io::Result<RotatingLog> {
        if let Some(dir) = path.parent() {
            std::fs::create_dir_all(dir)?;
        }
        let file = OpenOptions::new().create(true).append(true).open(&path)?;
        let size = file.metadata()?.len();
        Ok(RotatingLog { path, file: Some(file), size, max_bytes, keep })
    }

    pub fn write_line(&mut self, line: &str) -> std::io::Result<()> {
        let len = line.len() as u64 + 1;
        if self.size > 0 && self.size + len > self.max_bytes {
            self.rotate()?;
        }
        if let Some(f) = self.file.as_mut() {
            f.write_all(line.as_bytes())?;
            f.write_all(b"\n")?;
            self.size += len;
        }
        Ok(())
    }

    fn rotated(&self, n: u32) -> PathBuf {
        let mut p = self.path.clone().into_os_string();
        p.push(format!(".{n}"));
        p.into()
    }

    fn rotate(&mut self) -> std::io::Result<()> {
        self.file = None;
        if self.keep == 0 {
            std::fs::remove_file(&self.path)?;
        } else {
            let _ = std::fs::remove_file(self.rotated(self.keep));
            for n in (1..self.keep).rev() {
                let _ = std::fs::rename(self.rotated(n), self.rotated(n + 1));
            }
            std::fs::rename(&self.path, self.rotated(1))?;
        }
        self.file = Some(OpenOptions::new().create(true).append(true).open(&self.path)?);
        self.size = 0;
        Ok(())
    }

    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Where the lines of one process go.
#[derive(Clone)]
pub struct LogSink {
    name: &'static str,
    log: Arc<Mutex<RotatingLog>>,
    echo: bool,
}

impl LogSink {
    pub fn new(name: &'static str, log: RotatingLog, echo: bool) -> LogSink {
        LogSink { name, log: Arc::new(Mutex::new(log)), echo }
    }

    /// Writes one line to the log (and the terminal).
    pub fn line(&self, line: &str) {
        if let Ok(mut log) = self.log.lock()
            && let Err(e) = log.write_line(line)
        {
            eprintln!("[{}] (cannot write {}: {e})", self.name, log.path().display());
        }
        if self.echo {
            let stdout = std::io::stdout();
            let mut out = stdout.lock();
            let _ = writeln!(out, "[{}] {line}", self.name);
        }
    }

    /// Copies `stream` line by line into the sink until it closes, on its own thread.
    pub fn pump(&self, stream: impl Read + Send + 'static) -> std::thread::JoinHandle<()> {
        let sink = self.clone();
        std::thread::spawn(move || {
            let mut reader = BufReader::new(stream);
            let mut buf = Vec::new();
            loop {
                buf.clear();
                match reader.read_until(b'\n', &mut buf) {
                    Ok(0) | Err(_) => break,
                    Ok(_) => {
                        let text = String::from_utf8_lossy(&buf);
                        sink.line(text.trim_end_matches(['\n', '\r']));
                    }
                }
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rotates_by_size_and_keeps_n() {
        let dir = std::env::temp_dir().join(format!("copycell-log-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut log = RotatingLog::open(dir.join("planner.log"), 100, 2).unwrap();
        for i in 0..40 {
            log.write_line(&format!("line {i:02} ......")).unwrap();
        }
        let size = |p: &str| std::fs::metadata(dir.join(p)).map(|m| m.len()).ok();
        assert!(size("planner.log").unwrap() <= 100);
        assert!(size("planner.log.1").unwrap() <= 100);
        assert!(size("planner.log.2").is_some());
        assert!(size("planner.log.3").is_none(), "only `keep` rotated files stay");
        let last = std::fs::read_to_string(dir.join("planner.log")).unwrap();
        assert!(last.ends_with("line 39 ......\n"));
        std::fs::remove_dir_all(dir).unwrap();
    }
}
