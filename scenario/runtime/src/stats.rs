//! What went over the bus: traffic counters, and messages refused (counted by sender and
//! kind, logged once per sender so a flood of garbage does not flood the log).

use std::collections::BTreeMap;

use driftfleet_bus::CodecError;

/// Traffic an agent put on the bus.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BusStats {
    pub envelopes: u64,
    /// Every put, and its bytes: frames, probes and acknowledgements, first and again.
    pub puts: u64,
    pub bytes: u64,
    /// Frames the reliability layer put again (a probe's answer showed them missing), and
    /// their payloads' bytes.
    pub frames_again: u64,
    pub bytes_again: u64,
    /// Probes and acknowledgement-only frames among the puts.
    pub probes: u64,
    pub acks: u64,
    /// The largest put's bytes (against the frame cap every receiver holds puts to).
    pub largest_put_bytes: u64,
    /// Realtime: how far behind its due time (wall × speed) each local step ran, summed
    /// and at most (µs of mission time), over `late_steps` steps.
    pub lateness_sum_us: u64,
    pub lateness_max_us: u64,
    pub late_steps: u64,
}

impl BusStats {
    pub fn add(&mut self, o: &BusStats) {
        self.envelopes += o.envelopes;
        self.puts += o.puts;
        self.bytes += o.bytes;
        self.frames_again += o.frames_again;
        self.bytes_again += o.bytes_again;
        self.probes += o.probes;
        self.acks += o.acks;
        self.largest_put_bytes = self.largest_put_bytes.max(o.largest_put_bytes);
        self.lateness_sum_us += o.lateness_sum_us;
        self.lateness_max_us = self.lateness_max_us.max(o.lateness_max_us);
        self.late_steps += o.late_steps;
    }

    /// A put of `bytes`.
    pub fn put(&mut self, bytes: usize) {
        self.puts += 1;
        self.bytes += bytes as u64;
        self.largest_put_bytes = self.largest_put_bytes.max(bytes as u64);
    }

    /// A realtime step run `late_s` mission seconds after it was due.
    pub fn late(&mut self, late_s: f64) {
        let us = (late_s.max(0.0) * 1e6).round() as u64;
        self.lateness_sum_us += us;
        self.lateness_max_us = self.lateness_max_us.max(us);
        self.late_steps += 1;
    }

    /// Mean and largest lateness of realtime steps (s), if any ran.
    pub fn lateness_s(&self) -> Option<(f64, f64)> {
        (self.late_steps > 0).then(|| {
            (
                self.lateness_sum_us as f64 / self.late_steps as f64 / 1e6,
                self.lateness_max_us as f64 / 1e6,
            )
        })
    }
}

/// Messages an agent refused, by (sender, kind).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct BadMessages {
    pub receiver: String,
    pub counts: BTreeMap<(String, String), u64>,
    /// The lines logged (one per sender).
    pub logged: Vec<String>,
}

impl BadMessages {
    pub fn new(receiver: &str) -> Self {
        Self {
            receiver: receiver.to_string(),
            counts: BTreeMap::new(),
            logged: Vec::new(),
        }
    }

    pub fn note(&mut self, sender: &str, e: &CodecError) {
        self.note_other(sender, e.kind(), &e.to_string());
    }

    pub fn note_other(&mut self, sender: &str, kind: &str, detail: &str) {
        let first_from_sender = !self.counts.keys().any(|(s, _)| s == sender);
        *self.counts.entry((sender.to_string(), kind.to_string())).or_default() += 1;
        if first_from_sender {
            let line = format!(
                "driftfleet: {} refused a message from `{sender}` ({kind}: {detail}); further ones from it are counted, not logged",
                self.receiver
            );
            eprintln!("{line}");
            self.logged.push(line);
        }
    }

    pub fn total(&self) -> u64 {
        self.counts.values().sum()
    }
}
