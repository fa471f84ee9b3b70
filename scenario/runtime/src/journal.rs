//! An agent's journal: what it has taken, in the order it took it, written before it
//! acknowledges any of it, and its checkpoints. A process started again loads the latest
//! checkpoint (the agent's state at a step: [`crate::agent`] makes it) and reads back what
//! the journal holds after it, handing its agent the same inputs in the same order; the
//! agent is deterministic, so it ends where the old process was, bit for bit, and
//! regenerates what it had sent (its peers take each frame once).
//!
//! Bounded: a checkpoint is taken every `checkpoint_every` records (the caller says when,
//! between loop turns, so one turn's frames may go over), and the journal then starts a
//! new segment, so a process started again replays about that many records at most.
//! Loading a checkpoint is not free: the planner's GP is
//! built again from its batches. Files, per agent under
//! the run's state folder: `ROLE.journal` (length-prefixed postcard records; a record cut
//! short by the kill is dropped, and the file cut back to the last whole one) and
//! `ROLE.checkpoint` (replaced whole, by rename: a kill leaves the old one or the new).
//! A kill between the two steps of a checkpoint leaves a journal of the segment the new
//! checkpoint already holds: its number says so, and it is dropped.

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
    /// The first record: whose journal, for which run and settings, and which segment
    /// (0 before the first checkpoint; the checkpoint numbered k is followed by segment k).
    Opened {
        agent: AgentId,
        run: String,
        digest: u64,
        segment: u64,
    },
    /// Frame `seq` from `from`, taken in order.
    Taken { from: AgentId, seq: u64, payload: Blob },
    /// A real drifter's fix (or its refusal), placed by the device gate.
    External(Envelope),
    /// A realtime step the agent took on its own deadline.
    Local { t_s: f64, phase: Phase },
}

/// A checkpoint file: whose, and the agent's state after everything before `segment`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Checkpoint {
    agent: AgentId,
    run: String,
    digest: u64,
    segment: u64,
    state: Blob,
}

/// What a process started again takes the run up from.
#[derive(Debug, Default)]
pub struct Resume {
    /// The latest checkpoint's state, if one was taken.
    pub state: Option<Blob>,
    /// What the journal holds after it.
    pub records: Vec<Record>,
}

pub struct Journal {
    dir: PathBuf,
    agent: AgentId,
    run: String,
    digest: u64,
    path: PathBuf,
    file: BufWriter<std::fs::File>,
    segment: u64,
    /// Records in this segment (the `Opened` record not counted).
    records: u64,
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

/// The checkpoint file of `agent` under `dir`.
pub fn checkpoint_path_of(dir: &Path, agent: AgentId) -> PathBuf {
    checkpoint_beside(&path_of(dir, agent))
}

/// The checkpoint that goes with a journal file.
pub fn checkpoint_beside(journal: &Path) -> PathBuf {
    journal.with_extension("checkpoint")
}

/// Length-prefixed records, as many as are whole, and where the whole ones end.
fn read_records(path: &Path, bytes: &[u8]) -> Result<(Vec<Record>, usize), RuntimeError> {
    let mut records = Vec::new();
    let mut at = 0usize;
    while at + 4 <= bytes.len() {
        let len = u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes")) as usize;
        let Some(body) = bytes.get(at + 4..at + 4 + len) else {
            break;
        };
        let r: Record = Blob(body.into())
            .decode()
            .map_err(|e| err(path, format!("record at byte {at}: {e}")))?;
        records.push(r);
        at += 4 + len;
    }
    Ok((records, at))
}

fn framed(path: &Path, r: &Record) -> Result<Vec<u8>, RuntimeError> {
    let body = Blob::encode(r).map_err(|e| err(path, e))?;
    let mut out = Vec::with_capacity(body.len() + 4);
    out.extend_from_slice(&(body.len() as u32).to_le_bytes());
    out.extend_from_slice(&body.0);
    Ok(out)
}

/// Writes `bytes` to `path` whole or not at all: a temporary file, on the disk before it
/// is renamed over the old one, and the rename on the disk before this returns (a kill
/// needs neither; a power loss on the vessel would otherwise leave an empty checkpoint
/// beside a journal already started afresh). Once a checkpoint: cheap.
fn replace_file(path: &Path, bytes: &[u8]) -> Result<(), RuntimeError> {
    let tmp = PathBuf::from(format!("{}.tmp", path.display()));
    let mut f = std::fs::File::create(&tmp).map_err(|e| err(&tmp, e))?;
    f.write_all(bytes)
        .and_then(|()| f.sync_all())
        .map_err(|e| err(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| err(path, e))?;
    if let Some(dir) = path.parent() {
        std::fs::File::open(dir)
            .and_then(|d| d.sync_all())
            .map_err(|e| err(dir, e))?;
    }
    Ok(())
}

/// How many records a journal file holds (its `Opened` record not counted): what a process
/// started now would replay after its checkpoint.
pub fn records_in(path: &Path) -> Result<usize, RuntimeError> {
    let bytes = std::fs::read(path).map_err(|e| err(path, e))?;
    let (records, _) = read_records(path, &bytes)?;
    Ok(records.len().saturating_sub(1))
}

impl Journal {
    /// Opens `agent`'s journal under `dir` (creating both if need be) and returns what a
    /// process takes the run up from: nothing for a new one. One written for another run
    /// or other settings is an error that names it.
    pub fn open(dir: &Path, agent: AgentId, run: &str, digest: u64) -> Result<(Journal, Resume), RuntimeError> {
        std::fs::create_dir_all(dir).map_err(|e| err(dir, e))?;
        let refuse = |path: &Path, found: String| {
            err(
                path,
                format!(
                    "written by another run or other settings ({found}; this process: {agent} of run {run}, digest {digest:016x}); remove it to start afresh"
                ),
            )
        };
        let cp_path = checkpoint_path_of(dir, agent);
        let checkpoint = match std::fs::read(&cp_path) {
            Ok(bytes) => {
                let cp: Checkpoint = Blob(bytes.into()).decode().map_err(|e| err(&cp_path, e))?;
                if cp.agent != agent || cp.run != run || cp.digest != digest {
                    return Err(refuse(
                        &cp_path,
                        format!("{} of run {}, digest {:016x}", cp.agent, cp.run, cp.digest),
                    ));
                }
                Some(cp)
            }
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
            Err(e) => return Err(err(&cp_path, e)),
        };
        let segment = checkpoint.as_ref().map_or(0, |c| c.segment);
        let path = path_of(dir, agent);
        let mut file = std::fs::OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&path)
            .map_err(|e| err(&path, e))?;
        let mut bytes = Vec::new();
        file.read_to_end(&mut bytes).map_err(|e| err(&path, e))?;
        let (mut records, whole) = read_records(&path, &bytes)?;
        if whole < bytes.len() {
            // The kill came mid-record: what is whole stays.
            file.set_len(whole as u64).map_err(|e| err(&path, e))?;
            file.seek(std::io::SeekFrom::End(0)).map_err(|e| err(&path, e))?;
        }
        let mut j = Journal {
            dir: dir.to_path_buf(),
            agent,
            run: run.to_string(),
            digest,
            path: path.clone(),
            file: BufWriter::with_capacity(1 << 16, file),
            segment,
            records: 0,
        };
        let fresh = match records.first() {
            None => true,
            Some(Record::Opened {
                agent: a,
                run: r,
                digest: d,
                segment: s,
            }) if *a == agent && r == run && *d == digest => {
                if *s > segment {
                    return Err(err(
                        &path,
                        format!(
                            "segment {s} follows a checkpoint that is not there (the checkpoint file says segment {segment}); remove the state folder to start afresh"
                        ),
                    ));
                }
                // A journal of a segment the checkpoint already holds: dropped.
                *s < segment
            }
            Some(first) => return Err(refuse(&path, format!("{first:?}"))),
        };
        if fresh {
            records.clear();
            j.start_segment()?;
        } else {
            records.remove(0);
            j.records = records.len() as u64;
        }
        Ok((
            j,
            Resume {
                state: checkpoint.map(|c| c.state),
                records,
            },
        ))
    }

    /// Replaces the journal with an empty segment `self.segment`.
    fn start_segment(&mut self) -> Result<(), RuntimeError> {
        let opened = Record::Opened {
            agent: self.agent,
            run: self.run.clone(),
            digest: self.digest,
            segment: self.segment,
        };
        replace_file(&self.path, &framed(&self.path, &opened)?)?;
        let file = std::fs::OpenOptions::new()
            .append(true)
            .open(&self.path)
            .map_err(|e| err(&self.path, e))?;
        self.file = BufWriter::with_capacity(1 << 16, file);
        self.records = 0;
        Ok(())
    }

    pub fn append(&mut self, r: &Record) -> Result<(), RuntimeError> {
        let bytes = framed(&self.path, r)?;
        self.records += 1;
        self.file.write_all(&bytes).map_err(|e| err(&self.path, e))
    }

    /// Records in the journal since the last checkpoint.
    pub fn records(&self) -> u64 {
        self.records
    }

    /// Keeps `state` (the agent's, after every record so far) as the latest checkpoint and
    /// starts the journal afresh after it.
    pub fn checkpoint(&mut self, state: Blob) -> Result<(), RuntimeError> {
        self.flush()?;
        let cp = Checkpoint {
            agent: self.agent,
            run: self.run.clone(),
            digest: self.digest,
            segment: self.segment + 1,
            state,
        };
        let path = checkpoint_path_of(&self.dir, self.agent);
        let bytes = Blob::encode(&cp).map_err(|e| err(&path, e))?;
        replace_file(&path, &bytes.0)?;
        self.segment += 1;
        self.start_segment()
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

    fn local(t_s: f64) -> Record {
        Record::Local {
            t_s,
            phase: Phase::Round,
        }
    }

    #[test]
    fn a_journal_reads_back_what_was_written_and_drops_a_torn_last_record() {
        let dir = tempfile::tempdir().unwrap();
        let me = AgentId::Drifter(3);
        let (mut j, old) = Journal::open(dir.path(), me, "r", 7).unwrap();
        assert!(old.records.is_empty() && old.state.is_none());
        let (a, b) = (local(0.0), local(1.5));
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
        assert_eq!(back.records, vec![a.clone(), b.clone()]);
        assert_eq!(j.records(), 2);
        j.append(&a).unwrap();
        j.flush().unwrap();
        drop(j);
        let (_, again) = Journal::open(dir.path(), me, "r", 7).unwrap();
        assert_eq!(again.records, vec![a.clone(), b, a]);
        // Another run's journal is refused, by its path.
        let e = Journal::open(dir.path(), me, "other", 7).err().unwrap().to_string();
        assert!(e.contains("drifter-3.journal") && e.contains("another run"), "{e}");
    }

    #[test]
    fn a_checkpoint_bounds_the_journal_and_survives_a_kill_between_its_two_steps() {
        let dir = tempfile::tempdir().unwrap();
        let me = AgentId::Planner(0);
        let (mut j, _) = Journal::open(dir.path(), me, "r", 7).unwrap();
        for k in 0..5 {
            j.append(&local(k as f64)).unwrap();
        }
        j.checkpoint(Blob(vec![1, 2, 3].into())).unwrap();
        assert_eq!(j.records(), 0);
        j.append(&local(9.0)).unwrap();
        j.flush().unwrap();
        drop(j);
        // Only what came after the checkpoint is read back, with the checkpoint.
        let (j, back) = Journal::open(dir.path(), me, "r", 7).unwrap();
        assert_eq!(back.state, Some(Blob(vec![1, 2, 3].into())));
        assert_eq!(back.records, vec![local(9.0)]);
        drop(j);
        // A kill after the new checkpoint was renamed in but before the journal started
        // its new segment: the old segment's records are in the checkpoint, and dropped.
        let stale = std::fs::read(path_of(dir.path(), me)).unwrap();
        let (mut j, _) = Journal::open(dir.path(), me, "r", 7).unwrap();
        j.checkpoint(Blob(vec![4].into())).unwrap();
        drop(j);
        std::fs::write(path_of(dir.path(), me), &stale).unwrap();
        let (mut j, back) = Journal::open(dir.path(), me, "r", 7).unwrap();
        assert_eq!(back.state, Some(Blob(vec![4].into())));
        assert!(back.records.is_empty(), "{:?}", back.records);
        // And the journal goes on from the checkpoint's segment.
        j.append(&local(10.0)).unwrap();
        j.flush().unwrap();
        drop(j);
        let (_, back) = Journal::open(dir.path(), me, "r", 7).unwrap();
        assert_eq!(back.records, vec![local(10.0)]);
        // Another run's checkpoint is refused, by its path.
        let e = Journal::open(dir.path(), me, "other", 7).err().unwrap().to_string();
        assert!(e.contains("planner.checkpoint") && e.contains("another run"), "{e}");
    }
}
