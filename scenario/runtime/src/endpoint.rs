//! The reliability layer on the bus: one [`Endpoint`] per agent (and one for the clock)
//! owns the agent's Zenoh subscriptions, its liveliness token and a [`Link`] per peer.
//! Everything an agent hears comes out of [`Endpoint::handle`] as one ordered stream of
//! [`Event`]s: each peer's payloads in the order they were sent, exactly once, and the
//! peers' tokens coming and going, so nothing above this module needs a timer to know
//! whether a message was lost. Every frame goes on `…/{to}/inbox/{from}`.
//!
//! The loop above calls [`Endpoint::wait`] (cancel-safe: it only receives) inside its
//! `select!`, hands what it got to [`Endpoint::handle`], and calls [`Endpoint::pump`]
//! (which puts) outside it.

use std::collections::BTreeMap;
use std::time::Instant;

use driftfleet_bus::{Blob, Format, Incoming, Node, Presence, TooLarge, decode, encode_postcard};
use driftfleet_wire::AgentId;
use driftfleet_wire::{Key, KeySpace};

use crate::journal::{Journal, Record};
use crate::protocol::{Frame, Payload};
use crate::reliable::{Header, Link, LinkState};
use crate::{BadMessages, BusStats, RuntimeError};

/// What an agent hears, in order.
#[derive(Debug)]
pub enum Event {
    /// The next payload from `from`.
    Payload { from: AgentId, payload: Payload },
    /// `agent`'s token is here (first seen, or back).
    Up(AgentId),
    /// `agent`'s token went.
    Gone(AgentId),
}

/// What [`Endpoint::wait`] received, for [`Endpoint::handle`].
pub enum Raw {
    Frame(Result<Incoming, TooLarge>),
    Presence(Presence),
    /// A link has something to do (a probe, a timeout, an acknowledgement).
    Tick,
}

pub struct Endpoint<'n> {
    node: &'n Node,
    keys: KeySpace,
    me: AgentId,
    name: String,
    inbox: tokio::sync::mpsc::UnboundedReceiver<Result<Incoming, TooLarge>>,
    presence: tokio::sync::mpsc::UnboundedReceiver<Presence>,
    links: BTreeMap<AgentId, Link<Blob>>,
    pub bad: BadMessages,
    pub stats: BusStats,
    journal: Option<Journal>,
    /// While a journal is read back, what it says was taken is not written again.
    replaying: bool,
}

impl<'n> Endpoint<'n> {
    /// Subscribes to `me`'s inbox (frames above `max_frame_bytes` refused unread, see
    /// [`crate::limits`]) and to every token, then announces `me`'s own (whoever sees the
    /// token can reach the inbox: declarations travel in order).
    pub async fn open(
        node: &'n Node,
        keys: &KeySpace,
        me: AgentId,
        journal: Option<Journal>,
        max_frame_bytes: usize,
    ) -> Result<Self, RuntimeError> {
        let name = me.key();
        let inbox = node.subscribe(&keys.inbox_all(me), max_frame_bytes).await?;
        let presence = node.presence(&keys.alive_all()).await?;
        node.announce(&keys.alive(me)).await?;
        Ok(Self {
            node,
            keys: keys.clone(),
            me,
            bad: BadMessages::new(&name),
            name,
            inbox,
            presence,
            links: BTreeMap::new(),
            stats: BusStats::default(),
            journal,
            replaying: false,
        })
    }

    pub fn node(&self) -> &'n Node {
        self.node
    }

    pub fn keys(&self) -> &KeySpace {
        &self.keys
    }

    /// Queues `payload` for `to`; it goes at the next [`Endpoint::pump`], or later within
    /// the link's window.
    pub fn send(&mut self, to: AgentId, payload: &Payload) -> Result<(), RuntimeError> {
        let blob = Blob::encode(payload)?;
        let bytes = blob.len();
        self.links.entry(to).or_default().queue(blob, bytes);
        Ok(())
    }

    /// Puts whatever is due on every link: frames within the window, probes, and
    /// acknowledgements with nothing to ride on. The journal is flushed first: nothing
    /// taken is acknowledged before it is written down.
    pub async fn pump(&mut self) -> Result<(), RuntimeError> {
        if let Some(j) = self.journal.as_mut() {
            j.flush()?;
        }
        let now = Instant::now();
        let mut puts: Vec<(AgentId, Frame)> = Vec::new();
        let me = self.me;
        // Every frame carries the link's acknowledgement and how far it still keeps frames.
        let frame = |link: &mut Link<Blob>, peer: AgentId, seq: u64, ask: bool, payload: Blob| {
            let ack = link.ack_to_carry();
            let base = link.base();
            (
                peer,
                Frame {
                    from: me,
                    to: peer,
                    seq,
                    ack,
                    ask,
                    base,
                    payload,
                },
            )
        };
        for (&peer, link) in &mut self.links {
            link.check_timeout(now);
            if link.probe_due(now) {
                puts.push(frame(link, peer, 0, true, Blob::default()));
            }
            for (seq, payload) in link.to_put(now) {
                puts.push(frame(link, peer, seq, false, payload));
            }
            if link.ack_due(now) {
                link.note_ack_only_sent();
                puts.push(frame(link, peer, 0, false, Blob::default()));
            }
        }
        for (peer, frame) in puts {
            let bytes = encode_postcard(self.keys.run(), &frame)?;
            self.stats.put(bytes.len());
            self.node
                .put(&self.keys.inbox(peer, self.me), bytes, Format::Postcard)
                .await?;
        }
        Ok(())
    }

    /// Waits for a frame, a token event or a link's deadline. Cancel-safe.
    pub async fn wait(&mut self) -> Result<Raw, RuntimeError> {
        let deadline = self.links.values().filter_map(|l| l.next_deadline()).min();
        tokio::select! {
            biased;
            m = self.inbox.recv() => m.map(Raw::Frame).ok_or_else(|| RuntimeError::Closed(self.name.clone())),
            p = self.presence.recv() => p.map(Raw::Presence).ok_or_else(|| RuntimeError::Closed(self.name.clone())),
            _ = async { tokio::time::sleep_until(tokio::time::Instant::from_std(deadline.unwrap_or_else(Instant::now))).await }, if deadline.is_some() => Ok(Raw::Tick),
        }
    }

    /// What a received thing means, in order.
    pub fn handle(&mut self, raw: Raw) -> Result<Vec<Event>, RuntimeError> {
        match raw {
            Raw::Frame(Ok(m)) => self.frame(&m),
            Raw::Frame(Err(big)) => {
                let sender = match self.keys.parse(&big.key) {
                    Some(Key::Inbox { from, .. }) => from,
                    _ => "?",
                };
                self.bad.note_other(sender, "too-large", &big.to_string());
                Ok(Vec::new())
            }
            Raw::Presence(p) => {
                let Some(Key::Alive(a)) = self.keys.parse(&p.key) else {
                    return Ok(Vec::new());
                };
                if a == self.me {
                    return Ok(Vec::new());
                }
                let link = self.links.entry(a).or_default();
                Ok(vec![if p.alive {
                    link.peer_up();
                    Event::Up(a)
                } else {
                    link.peer_gone();
                    Event::Gone(a)
                }])
            }
            Raw::Tick => Ok(Vec::new()),
        }
    }

    fn frame(&mut self, m: &Incoming) -> Result<Vec<Event>, RuntimeError> {
        // The sender as its key names it (anyone may put on a key): no allocation per frame.
        let sender = match self.keys.parse(&m.key) {
            Some(Key::Inbox { from, .. }) => from,
            _ => "?",
        };
        let f = match decode::<Frame>(self.keys.run(), m.format, &m.payload) {
            Ok(f) => f,
            Err(e) => {
                self.bad.note(sender, &e);
                return Ok(Vec::new());
            }
        };
        if f.to != self.me || AgentId::parse(sender) != Some(f.from) {
            self.bad.note_other(
                sender,
                "misaddressed",
                &format!("from {} to {} on {}", f.from, f.to, m.key),
            );
            return Ok(Vec::new());
        }
        let h = Header {
            seq: f.seq,
            ack: f.ack,
            ask: f.ask,
            base: f.base,
        };
        let link = self.links.entry(f.from).or_default();
        let taken = link.take(h, (f.seq > 0).then_some(f.payload), Instant::now());
        if let Some((first, last)) = taken.lost {
            return Err(RuntimeError::Task(format!(
                "{}: {} no longer keeps its frames {first}..={last}, which an earlier process of {} took: this process started again without that one's journal (start it with the same --state folder)",
                self.me, f.from, self.me
            )));
        }
        let mut events = Vec::with_capacity(taken.deliver.len());
        for (seq, blob) in taken.deliver {
            if let Some(j) = self.journal.as_mut().filter(|_| !self.replaying) {
                j.append(&Record::Taken {
                    from: f.from,
                    seq,
                    payload: blob.clone(),
                })?;
            }
            match blob.decode::<Payload>() {
                Ok(payload) => events.push(Event::Payload { from: f.from, payload }),
                Err(e) => self.bad.note(sender, &e),
            }
        }
        Ok(events)
    }

    /// A journal's record of frame `seq` from `from`: taken again as it was then.
    pub fn replay_taken(&mut self, from: AgentId, seq: u64, payload: &Blob) -> Result<Payload, RuntimeError> {
        self.links.entry(from).or_default().restore_delivered(seq);
        Ok(payload.decode::<Payload>()?)
    }

    /// Writes a record that is not a frame (a realtime step, an outside fix) into the
    /// journal, if there is one.
    pub fn note(&mut self, r: &Record) -> Result<(), RuntimeError> {
        match self.journal.as_mut() {
            Some(j) if !self.replaying => j.append(r),
            _ => Ok(()),
        }
    }

    /// A checkpoint is due: the journal holds `every` records or more since the last
    /// (never without a journal, or with `every` 0).
    pub fn checkpoint_due(&self, every: u64) -> bool {
        every > 0 && self.journal.as_ref().is_some_and(|j| j.records() >= every)
    }

    /// Every link's state, for a checkpoint.
    pub fn save_links(&self) -> Vec<(AgentId, LinkState<Blob>)> {
        self.links.iter().map(|(&peer, l)| (peer, l.save())).collect()
    }

    /// Takes the links up from a checkpoint (before anything is taken or sent).
    pub fn restore_links(&mut self, links: Vec<(AgentId, LinkState<Blob>)>) {
        self.links = links.into_iter().map(|(peer, s)| (peer, Link::restored(s))).collect();
    }

    /// Keeps `state` as the agent's checkpoint; the journal starts afresh after it.
    pub fn checkpoint(&mut self, state: Blob) -> Result<(), RuntimeError> {
        match self.journal.as_mut() {
            Some(j) => j.checkpoint(state),
            None => Ok(()),
        }
    }

    pub fn set_replaying(&mut self, on: bool) {
        self.replaying = on;
    }

    /// Acknowledges what came from `peer` at the next pump, without delay.
    pub fn ack_now(&mut self, peer: AgentId) {
        self.links.entry(peer).or_default().ack_at_once();
    }

    /// Frames queued for `to` that it has not acknowledged.
    pub fn unacked(&self, to: AgentId) -> usize {
        self.links.get(&to).map_or(0, |l| l.unacked())
    }

    /// Every peer that is up has every frame sent to it.
    pub fn all_acked(&self) -> bool {
        self.links.values().all(|l| l.unacked() == 0 || !l.is_peer_up())
    }

    pub fn is_up(&self, a: AgentId) -> bool {
        self.links.get(&a).is_some_and(|l| l.is_peer_up())
    }

    /// The traffic counters, with the links' retransmissions.
    pub fn totals(&self) -> BusStats {
        let mut s = self.stats;
        for l in self.links.values() {
            let ls = l.stats();
            s.frames_again += ls.frames_again;
            s.bytes_again += ls.bytes_again;
            s.probes += ls.probes;
            s.acks += ls.acks;
        }
        s
    }

    /// Closes the subscriptions' side: what is still queued is not waited for.
    pub fn into_parts(self) -> (BadMessages, BusStats) {
        let totals = self.totals();
        (self.bad, totals)
    }
}
