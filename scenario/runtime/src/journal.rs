//! An agent's journal: what it has taken, in the order it took it, written before it
//! acknowledges any of it. A process started again reads it back and hands its agent the
//! same inputs in the same order; the agent is deterministic, so it ends where the old
//! process was, bit for bit, and regenerates what it had sent (its peers take each frame
//! once). One file per agent under the run's state folder; records are length-prefixed
//! postcard; a record cut short by the kill is dropped, and the file cut back to the last
//! whole one.

use std::io::{BufWriter, Read, Seek, Write};
use std::path::{Path, PathBuf};

use driftfleet_bus::Blob;
use driftfleet_mission::agent::Phase;
use driftfleet_mission::msg::Envelope;
use driftfleet_wire::AgentId;
use serde::{Deserialize, Serialize};

use crate::RuntimeError;

/// One thing an agent took.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Record {
    /// The first record: whose journal, for which run and settings.
    Opened { agent: AgentId, run: String, digest: u64 },
    /// Frame `seq` from `from`, taken in order.
    Taken { from: AgentId, seq: u64, payload: Blob },
    /// A real drifter's fix (or its refusal), placed by the device gate.
    External(Envelope),
    /// A realtime step the agent took on its own deadline.
    Local { t_s: f64, phase: Phase },
}

pub struct Journal {
    path: PathBuf,
    file: BufWriter<std::fs::File>,
}

fn err(path: &Path, e: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Journal {
        path: path.display().to_string(),
        reason: e.to_string(),
    }
}

/// The journal file of `agent` under `dir`.
pub fn path_of(dir: &Path, agent: AgentId) -> PathBuf {
    dir.join(format!("{}.journal", agent.key().replace('/', "-")))
}

impl Journal {
    /// Opens `agent`'s journal under `dir` (creating both if need be) and returns what it
    /// holds after its `Opened` record: nothing for a new one. One written for another
    /// run or other settings is an error that names it.
    pub fn open(dir: &Path, agent: AgentId, run: &str, digest: u64) -> Result<(Journal, Vec<Record>), RuntimeError> {
        std::fs::create_dir_all(dir).map_err(|e| err(dir, e))?;
        let path = path_of(dir, agent);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&path)
            .map_err(|e| err(&path, e))?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(|e| err(&path, e))?;
        let mut records = Vec::new();
        let mut at = 0usize;
        while at + 4 <= bytes.len() {
            let len = u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes")) as usize;
            let Some(body) = bytes.get(at + 4..at + 4 + len) else {
                break;
            };
            let r: Record = Blob(body.into())
                .decode()
                .map_err(|e| err(&path, format!("record at byte {at}: {e}")))?;
            records.push(r);
            at += 4 + len;
        }
        if at < bytes.len() {
            // The kill came mid-record: what is whole stays.
            file.set_len(at as u64).map_err(|e| err(&path, e))?;
            file.seek(std::io::SeekFrom::End(0)).map_err(|e| err(&path, e))?;
        }
        let mut j = Journal {
            path: path.clone(),
            file: BufWriter::with_capacity(1 << 16, file),
        };
        let opened = Record::Opened {
            agent,
            run: run.to_string(),
            digest,
        };
        match records.first() {
            None => {
                j.append(&opened)?;
                j.flush()?;
                Ok((j, Vec::new()))
            }
            Some(first) if *first == opened => {
                records.remove(0);
                Ok((j, records))
            }
            Some(first) => Err(err(
                &path,
                format!(
                    "written by another run or other settings ({first:?}; this process: {opened:?}); remove it to start afresh"
                ),
            )),
        }
    }

    pub fn append(&mut self, r: &Record) -> Result<(), RuntimeError> {
        let body = Blob::encode(r).map_err(|e| err(&self.path, e))?;
        self.file
            .write_all(&(body.len() as u32).to_le_bytes())
            .and_then(|()| self.file.write_all(&body.0))
            .map_err(|e| err(&self.path, e))
    }

    /// Hands what was appended to the operating system: a killed process loses none of it
    /// (the runtime flushes before any frame, and so any acknowledgement, goes out).
    pub fn flush(&mut self) -> Result<(), RuntimeError> {
        self.file.flush().map_err(|e| err(&self.path, e))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_journal_reads_back_what_was_written_and_drops_a_torn_last_record() {
        let dir = tempfile::tempdir().unwrap();
        let me = AgentId::Drifter(3);
        let (mut j, old) = Journal::open(dir.path(), me, "r", 7).unwrap();
        assert!(old.is_empty());
        let a = Record::Local {
            t_s: 0.0,
            phase: Phase::Start,
        };
        let b = Record::Local {
            t_s: 1.5,
            phase: Phase::Settle,
        };
        j.append(&a).unwrap();
        j.append(&b).unwrap();
        j.flush().unwrap();
        drop(j);
        // A kill in the middle of a record.
        let path = path_of(dir.path(), me);
        let mut f = std::fs::OpenOptions::new().append(true).open(&path).unwrap();
        f.write_all(&[9, 0, 0, 0, 1, 2]).unwrap();
        drop(f);
        let (mut j, back) = Journal::open(dir.path(), me, "r", 7).unwrap();
        assert_eq!(back, vec![a.clone(), b.clone()]);
        j.append(&a).unwrap();
        j.flush().unwrap();
        drop(j);
        let (_, again) = Journal::open(dir.path(), me, "r", 7).unwrap();
        assert_eq!(again, vec![a.clone(), b, a]);
        // Another run's journal is refused, by its path.
        let e = Journal::open(dir.path(), me, "other", 7).err().unwrap().to_string();
        assert!(e.contains("drifter-3.journal") && e.contains("another run"), "{e}");
    }
}
