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
