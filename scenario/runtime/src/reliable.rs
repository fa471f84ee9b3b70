//! The reliability layer's state for one pair of agents, both directions: sequence
//! numbers, cumulative acknowledgements, what is kept until the peer has it, what goes
//! again, and duplicate suppression. Pure: no I/O, no clock of its own (the caller passes
//! `now`), no knowledge of what the payloads mean. [`crate::endpoint`] runs one [`Link`]
//! per peer over the bus.
//!
//! Retransmission is driven by what the peer says it has, not by guesses: whenever the
//! way to the peer may have lost something (its token came back, this process started
//! again, nothing was acknowledged for [`RTO_MIN`] or longer), the link stops sending and
//! *probes*: one small frame asking for the peer's acknowledgement. Only the frames after
//! the one the answer names go again, and they go under a window that starts at
//! [`INITIAL_WINDOW`] bytes and grows by what is acknowledged (the ack clock), so a slow
//! link is fed at its own pace after an outage rather than flooded with everything at
//! once.

use std::collections::{BTreeMap, VecDeque};
use std::time::{Duration, Instant};

use crate::timers::{ACK_DELAY, QUEUE_TARGET, RATE_SPAN, RTO_MAX, RTO_MIN};

/// Bytes a link may have in flight after a (re)start; the window grows from here by what
/// the peer acknowledges. A frame larger than the window still goes alone.
pub const INITIAL_WINDOW: usize = 32 * 1024;
/// The largest window (bytes in flight, unacknowledged).
pub const MAX_WINDOW: usize = 64 * 1024 * 1024;

/// Frames taken before an acknowledgement goes without waiting for [`ACK_DELAY`].
pub const ACK_EVERY: u64 = 64;
/// Frames held ahead of a gap (a retransmission brings the gap); more are dropped and
/// come again.
pub const HELD_MAX: usize = 4096;

/// A frame's header as the link sees it: its number on the sender's stream (0 for a frame
/// that carries no payload), the sender's cumulative acknowledgement of the other stream,
/// and whether the sender asks for an acknowledgement at once (a probe).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Header {
    pub seq: u64,
    pub ack: u64,
    pub ask: bool,
    /// Every frame up to this one has been acknowledged and is no longer kept: a receiver
    /// that has not taken them (a process started again without its journal) never will.
    pub base: u64,
}

/// Counters of one link's outgoing stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LinkStats {
    pub frames: u64,
    pub bytes: u64,
    /// Frames and bytes put again (after a probe's answer showed them missing).
    pub frames_again: u64,
    pub bytes_again: u64,
    pub probes: u64,
    pub acks: u64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Sending {
    /// Putting frames after `sent_upto`, within the window.
    Streaming,
    /// Waiting for the peer's acknowledgement before anything more goes; the probe went at
    /// this instant (None: not yet: the peer is not known to be up).
    Probing(Option<Instant>),
}

struct Pending<P> {
    seq: u64,
    payload: P,
    bytes: usize,
}

/// One peer: the stream to it and the stream from it.
pub struct Link<P> {
    // Outgoing.
    next_seq: u64,
    /// The peer has every frame up to this one.
    acked: u64,
    /// Frames after `acked`, oldest first.
    unacked: VecDeque<Pending<P>>,
    /// Frames up to this one have been put since the last (re)start of sending.
    sent_upto: u64,
    in_flight: usize,
    window: usize,
    sending: Sending,
    /// When the oldest frame in flight went, or the last acknowledgement came.
    progress_at: Option<Instant>,
    rto: Duration,
    peer_up: bool,
    /// The highest frame ever put (what is put again at or below it counts as again).
    max_put: u64,
    /// Bytes acknowledged since `rate_since`, and the delivery rate last measured (B/s).
    rate_bytes: usize,
    rate_since: Option<Instant>,
    rate_bps: Option<f64>,
    stats: LinkStats,
    // Incoming.
    delivered: u64,
    held: BTreeMap<u64, P>,
    /// The acknowledgement last told the peer.
    ack_told: u64,
    ack_owed_since: Option<Instant>,
    ack_now: bool,
}

impl<P> Default for Link<P> {
    fn default() -> Self {
        Self {
            next_seq: 0,
            acked: 0,
            unacked: VecDeque::new(),
            sent_upto: 0,
            in_flight: 0,
            window: INITIAL_WINDOW,
            sending: Sending::Probing(None),
            progress_at: None,
            rto: RTO_MIN,
            peer_up: false,
            max_put: 0,
            rate_bytes: 0,
            rate_since: None,
            rate_bps: None,
            stats: LinkStats::default(),
            delivered: 0,
            held: BTreeMap::new(),
            ack_told: 0,
            ack_owed_since: None,
            ack_now: false,
        }
    }
}

/// What a checkpoint keeps of a link: the numbering both ways and the frames the peer
/// has not acknowledged (the rest is timing, which starts afresh). A link taken up from
/// it probes first, like any link whose process started again.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LinkState<P> {
    next_seq: u64,
    acked: u64,
    /// (number, payload, bytes), oldest first.
    unacked: Vec<(u64, P, usize)>,
    delivered: u64,
}

/// What a frame that came brings.
#[derive(Debug, PartialEq)]
pub struct Taken<P> {
    /// Payloads now in order, with their numbers.
    pub deliver: Vec<(u64, P)>,
    /// It was one already taken (a retransmission): dropped.
    pub duplicate: bool,
    /// Frames this side never took and the peer no longer keeps: `(first, last)`. Only a
    /// process that lost what it had taken (started again without its journal) sees it.
    pub lost: Option<(u64, u64)>,
}

impl<P: Clone> Link<P> {
    /// Queues a payload for the peer; it goes when [`Link::to_put`] says so.
    pub fn queue(&mut self, payload: P, bytes: usize) -> u64 {
        self.next_seq += 1;
        self.unacked.push_back(Pending {
            seq: self.next_seq,
            payload,
            bytes,
        });
        self.next_seq
    }

    /// Queues a payload regenerated by a replay: the peer may have it already; the probe
    /// the restarted link sends first says.
    pub fn requeue(&mut self, seq: u64, payload: P, bytes: usize) {
        debug_assert_eq!(seq, self.next_seq + 1);
        self.next_seq = seq;
        self.max_put = seq;
        self.unacked.push_back(Pending { seq, payload, bytes });
    }

    /// Frames to put now: (number, payload), oldest first, within the window. Empty while
    /// probing or while the peer is not known to be up.
    pub fn to_put(&mut self, now: Instant) -> Vec<(u64, P)> {
        if self.sending != Sending::Streaming {
            return Vec::new();
        }
        let mut out = Vec::new();
        let first = self.unacked.partition_point(|p| p.seq <= self.sent_upto);
        for p in self.unacked.iter().skip(first) {
            if self.in_flight > 0 && self.in_flight + p.bytes > self.window {
                break;
            }
            self.in_flight += p.bytes;
            self.sent_upto = p.seq;
            if p.seq <= self.max_put {
                self.stats.frames_again += 1;
                self.stats.bytes_again += p.bytes as u64;
            } else {
                self.stats.frames += 1;
                self.stats.bytes += p.bytes as u64;
            }
            out.push((p.seq, p.payload.clone()));
        }
        self.max_put = self.max_put.max(self.sent_upto);
        if !out.is_empty() && self.progress_at.is_none() {
            self.progress_at = Some(now);
        }
        out
    }

    /// A probe to put now (an empty frame asking for the peer's acknowledgement), if one is
    /// due: when sending (re)starts and the peer is up, and again every retransmission
    /// timeout while it goes unanswered.
    pub fn probe_due(&mut self, now: Instant) -> bool {
        match self.sending {
            Sending::Probing(None) if self.peer_up && self.unacked.is_empty() => {
                // Nothing to learn: stream what comes.
                self.sending = Sending::Streaming;
                self.sent_upto = self.next_seq;
                false
            }
            Sending::Probing(None) if self.peer_up => {
                self.sending = Sending::Probing(Some(now));
                self.stats.probes += 1;
                true
            }
            Sending::Probing(Some(at)) if self.peer_up && now.duration_since(at) >= self.rto => {
                self.rto = (self.rto * 2).min(RTO_MAX);
                self.sending = Sending::Probing(Some(now));
                self.stats.probes += 1;
                true
            }
            _ => false,
        }
    }

    /// The header fields for a frame going out now: the acknowledgement it carries (every
    /// frame carries one, so the peer's debt is paid).
    pub fn ack_to_carry(&mut self) -> u64 {
        self.ack_told = self.delivered;
        self.ack_owed_since = None;
        self.ack_now = false;
        self.delivered
    }

    /// An acknowledgement-only frame is due now (nothing else went the peer's way to carry
    /// it): after [`ACK_DELAY`], after [`ACK_EVERY`] frames, or at once for a probe or a
    /// duplicate.
    pub fn ack_due(&self, now: Instant) -> bool {
        if self.delivered == self.ack_told && !self.ack_now {
            return false;
        }
        self.ack_now
            || self.delivered - self.ack_told >= ACK_EVERY
            || self
                .ack_owed_since
                .is_some_and(|since| now.duration_since(since) >= ACK_DELAY)
    }

    /// Acknowledge at the next chance, without waiting (the peer waits for it).
    pub fn ack_at_once(&mut self) {
        self.ack_now = true;
    }

    pub fn note_ack_only_sent(&mut self) {
        self.stats.acks += 1;
    }

    /// A frame came from the peer.
    pub fn take(&mut self, h: Header, payload: Option<P>, now: Instant) -> Taken<P> {
        self.acknowledged(h.ack, now);
        if h.ask {
            self.ack_now = true;
        }
        let mut taken = Taken {
            deliver: Vec::new(),
            duplicate: false,
            lost: (h.base > self.delivered).then_some((self.delivered + 1, h.base)),
        };
        if taken.lost.is_some() {
            return taken;
        }
        let Some(payload) = payload.filter(|_| h.seq > 0) else {
            return taken;
        };
        if h.seq <= self.delivered || self.held.contains_key(&h.seq) {
            // The peer did not hear our acknowledgement: tell it again at once.
            self.ack_now = true;
            taken.duplicate = true;
            return taken;
        }
        if h.seq == self.delivered + 1 {
            self.delivered = h.seq;
            taken.deliver.push((h.seq, payload));
            while let Some(p) = self.held.remove(&(self.delivered + 1)) {
                self.delivered += 1;
                taken.deliver.push((self.delivered, p));
            }
        } else if self.held.len() < HELD_MAX {
            self.held.insert(h.seq, payload);
            // A gap: the peer learns where it is from our acknowledgement.
            self.ack_now = true;
        }
        if !taken.deliver.is_empty() {
            self.ack_owed_since.get_or_insert(now);
        }
        taken
    }

    /// The peer's cumulative acknowledgement.
    fn acknowledged(&mut self, ack: u64, now: Instant) {
        if let Sending::Probing(Some(_)) = self.sending {
            // The answer: send again from what it has, at the initial window.
            self.sending = Sending::Streaming;
            self.sent_upto = ack.max(self.acked);
            self.in_flight = 0;
            self.window = INITIAL_WINDOW;
            self.progress_at = None;
        }
        if ack <= self.acked {
            return;
        }
        let ack = ack.min(self.next_seq);
        let mut freed = 0;
        while self.unacked.front().is_some_and(|p| p.seq <= ack) {
            let p = self.unacked.pop_front().expect("front exists");
            if p.seq <= self.sent_upto {
                freed += p.bytes;
            }
        }
        self.acked = ack;
        self.sent_upto = self.sent_upto.max(ack);
        self.in_flight = self.in_flight.saturating_sub(freed);
        self.measure(freed, now);
        self.window = (self.window + freed).min(self.window_cap());
        self.rto = RTO_MIN;
        self.progress_at = if self.sent_upto > self.acked { Some(now) } else { None };
    }

    /// Takes `freed` acknowledged bytes into the delivery rate.
    fn measure(&mut self, freed: usize, now: Instant) {
        let since = *self.rate_since.get_or_insert(now);
        self.rate_bytes += freed;
        let span = now.duration_since(since);
        if span >= RATE_SPAN {
            self.rate_bps = Some(self.rate_bytes as f64 / span.as_secs_f64());
            self.rate_bytes = 0;
            self.rate_since = Some(now);
        }
    }

    /// The most the window may grow to: [`QUEUE_TARGET`] of the measured rate (never
    /// below the initial window).
    fn window_cap(&self) -> usize {
        match self.rate_bps {
            Some(r) => ((r * QUEUE_TARGET.as_secs_f64()) as usize).clamp(INITIAL_WINDOW, MAX_WINDOW),
            None => MAX_WINDOW,
        }
    }

    /// Nothing was acknowledged for a retransmission timeout while frames were in flight:
    /// probe before anything goes again. Returns whether it did.
    pub fn check_timeout(&mut self, now: Instant) -> bool {
        if self.sending == Sending::Streaming
            && self.sent_upto > self.acked
            && self.progress_at.is_some_and(|at| now.duration_since(at) >= self.rto)
        {
            self.rto = (self.rto * 2).min(RTO_MAX);
            self.restart();
            return true;
        }
        false
    }

    fn restart(&mut self) {
        self.sending = Sending::Probing(None);
        self.in_flight = 0;
        self.progress_at = None;
    }

    /// The peer's token is here (first seen, or back after it went): probe, then send
    /// from what it says it has.
    pub fn peer_up(&mut self) {
        self.peer_up = true;
        self.rto = RTO_MIN;
        self.restart();
    }

    /// The peer's token went: nothing is put until it is back.
    pub fn peer_gone(&mut self) {
        self.peer_up = false;
        self.restart();
    }

    pub fn is_peer_up(&self) -> bool {
        self.peer_up
    }

    /// A journal replay says every frame up to `seq` from the peer was taken before.
    pub fn restore_delivered(&mut self, seq: u64) {
        self.delivered = self.delivered.max(seq);
        self.ack_told = self.delivered;
    }

    /// What a checkpoint keeps of this link.
    pub fn save(&self) -> LinkState<P> {
        LinkState {
            next_seq: self.next_seq,
            acked: self.acked,
            unacked: self
                .unacked
                .iter()
                .map(|p| (p.seq, p.payload.clone(), p.bytes))
                .collect(),
            delivered: self.delivered,
        }
    }

    /// A link taken up from a checkpoint: what it had sent counts as put (what goes again
    /// counts as again), what it had taken as acknowledged.
    pub fn restored(s: LinkState<P>) -> Self {
        Self {
            next_seq: s.next_seq,
            acked: s.acked,
            max_put: s.next_seq,
            sent_upto: s.acked,
            unacked: s
                .unacked
                .into_iter()
                .map(|(seq, payload, bytes)| Pending { seq, payload, bytes })
                .collect(),
            delivered: s.delivered,
            ack_told: s.delivered,
            ..Self::default()
        }
    }

    /// The next instant this link has something to do without any message: a probe to
    /// repeat, a timeout, an acknowledgement to send.
    pub fn next_deadline(&self) -> Option<Instant> {
        let probe = match self.sending {
            Sending::Probing(Some(at)) if self.peer_up => Some(at + self.rto),
            _ => None,
        };
        let timeout = (self.sending == Sending::Streaming && self.sent_upto > self.acked)
            .then_some(self.progress_at.map(|at| at + self.rto))
            .flatten();
        let ack = (self.delivered > self.ack_told)
            .then_some(self.ack_owed_since.map(|at| at + ACK_DELAY))
            .flatten();
        [probe, timeout, ack].into_iter().flatten().min()
    }

    /// Frames not yet acknowledged (nothing is lost while any is kept).
    pub fn unacked(&self) -> usize {
        self.unacked.len()
    }

    /// Frames taken from the peer, in order.
    pub fn delivered(&self) -> u64 {
        self.delivered
    }

    /// Every frame up to this one is acknowledged (and no longer kept).
    pub fn base(&self) -> u64 {
        self.acked
    }

    /// The last frame number assigned on the stream to the peer.
    pub fn sent_seq(&self) -> u64 {
        self.next_seq
    }

    pub fn stats(&self) -> LinkStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn h(seq: u64, ack: u64) -> Header {
        Header {
            seq,
            ack,
            ask: false,
            base: 0,
        }
    }

    /// A link whose peer is up and has answered the first probe.
    fn streaming(now: Instant) -> Link<u32> {
        let mut l = Link::default();
        l.peer_up();
        assert!(!l.probe_due(now), "nothing queued: nothing to probe for");
        l
    }

    #[test]
    fn frames_are_delivered_once_and_in_order_whatever_order_they_come_in() {
        let now = Instant::now();
        let mut rx: Link<u32> = Link::default();
        assert_eq!(rx.take(h(2, 0), Some(20), now).deliver, vec![]);
        assert_eq!(rx.take(h(1, 0), Some(10), now).deliver, vec![(1, 10), (2, 20)]);
        let again = rx.take(h(2, 0), Some(20), now);
        assert!(again.duplicate && again.deliver.is_empty());
        assert!(rx.ack_due(now), "a duplicate is answered at once");
        assert_eq!(rx.ack_to_carry(), 2);
        assert!(!rx.ack_due(now + ACK_DELAY * 10));
    }

    #[test]
    fn nothing_goes_before_the_peer_is_up_and_has_answered_a_probe() {
        let now = Instant::now();
        let mut l: Link<u32> = Link::default();
        l.queue(1, 10);
        assert!(l.to_put(now).is_empty());
        assert!(!l.probe_due(now), "no probe to a peer not seen");
        l.peer_up();
        assert!(l.probe_due(now));
        assert!(l.to_put(now).is_empty(), "waits for the answer");
        l.take(h(0, 0), None, now);
        assert_eq!(l.to_put(now), vec![(1, 1)]);
    }

    #[test]
    fn after_an_outage_only_what_the_peer_lacks_goes_again() {
        let now = Instant::now();
        let mut l = streaming(now);
        for i in 1..=5 {
            l.queue(i, 100);
        }
        assert_eq!(l.to_put(now).len(), 5);
        // The router goes and comes back; the peer had taken 3.
        l.peer_gone();
        l.peer_up();
        assert!(l.to_put(now).is_empty());
        assert!(l.probe_due(now));
        l.take(h(0, 3), None, now);
        assert_eq!(l.to_put(now), vec![(4, 4), (5, 5)]);
        assert_eq!(l.stats().frames, 5);
        assert_eq!((l.stats().frames_again, l.stats().bytes_again), (2, 200));
        l.take(h(0, 5), None, now);
        assert_eq!(l.unacked(), 0);
    }

    #[test]
    fn what_goes_again_is_paced_by_the_acknowledgements() {
        let now = Instant::now();
        let mut l = streaming(now);
        let frame = 8 * 1024;
        for i in 0..64 {
            l.queue(i, frame);
        }
        // The first window: INITIAL_WINDOW bytes.
        let first = l.to_put(now);
        assert_eq!(first.len(), INITIAL_WINDOW / frame);
        assert!(l.to_put(now).is_empty(), "nothing more until something is acknowledged");
        // Each acknowledgement lets out what it freed and as much again (the window grows).
        l.take(h(0, 2), None, now);
        assert_eq!(l.to_put(now).len(), 4);
    }

    #[test]
    fn the_window_stays_near_what_the_link_delivers_in_the_queue_target() {
        // A link that delivers 8 kB/s (64 kbit/s): 4 kB acknowledged every half second.
        let t0 = Instant::now();
        let mut l = streaming(t0);
        let frame = 4 * 1024;
        for i in 0..400 {
            l.queue(i, frame);
        }
        let mut acked = 0;
        l.to_put(t0);
        for k in 1..=100u32 {
            let now = t0 + RATE_SPAN * k;
            acked += 1;
            l.take(h(0, acked), None, now);
            l.to_put(now);
        }
        // 2 s of 8 kB/s is 16 kB, below the initial window: the window is the initial one.
        assert_eq!(l.window, INITIAL_WINDOW);
        assert!(l.in_flight <= INITIAL_WINDOW, "{}", l.in_flight);
    }

    #[test]
    fn a_silent_peer_is_probed_after_the_timeout_and_less_often_after() {
        let t0 = Instant::now();
        let mut l = streaming(t0);
        l.queue(7, 10);
        assert_eq!(l.to_put(t0).len(), 1);
        assert!(!l.check_timeout(t0 + RTO_MIN / 2));
        assert!(l.check_timeout(t0 + RTO_MIN));
        let t1 = t0 + RTO_MIN;
        assert!(l.probe_due(t1));
        // Unanswered: again after a doubled timeout, not before.
        assert!(!l.probe_due(t1 + RTO_MIN * 3 / 2));
        assert!(l.probe_due(t1 + RTO_MIN * 2));
        l.take(h(0, 0), None, t1);
        assert_eq!(l.to_put(t1), vec![(1, 7)]);
    }

    #[test]
    fn acknowledgements_are_delayed_to_ride_on_data_but_not_for_long() {
        let now = Instant::now();
        let mut rx: Link<u32> = Link::default();
        rx.take(h(1, 0), Some(1), now);
        assert!(!rx.ack_due(now));
        assert_eq!(rx.next_deadline(), Some(now + ACK_DELAY));
        assert!(rx.ack_due(now + ACK_DELAY));
        for s in 2..=ACK_EVERY + 1 {
            rx.take(h(s, 0), Some(1), now);
        }
        assert!(rx.ack_due(now), "after ACK_EVERY frames at once");
    }

    #[test]
    fn a_replayed_stream_resumes_where_the_peer_is() {
        let now = Instant::now();
        // The process started again: its replay regenerated frames 1..=4; the peer had 3.
        let mut l: Link<u32> = Link::default();
        for s in 1..=4 {
            l.requeue(s, s as u32, 10);
        }
        l.restore_delivered(9);
        l.peer_up();
        assert!(l.probe_due(now));
        l.take(h(0, 3), None, now);
        assert_eq!(l.to_put(now), vec![(4, 4)]);
        // And what it had taken from the peer is not taken again.
        assert!(l.take(h(9, 3), Some(0), now).duplicate);
        assert_eq!(l.take(h(10, 3), Some(1), now).deliver, vec![(10, 1)]);
    }

    #[test]
    fn a_link_taken_up_from_a_checkpoint_sends_what_the_peer_lacks_and_numbers_on() {
        let now = Instant::now();
        let mut l = streaming(now);
        for p in 1..=5 {
            l.queue(p, 10);
        }
        assert_eq!(l.to_put(now).len(), 5);
        // The peer has acknowledged two; this side has taken three of the peer's.
        l.take(h(1, 2), Some(100), now);
        l.take(h(2, 2), Some(101), now);
        l.take(h(3, 2), Some(102), now);
        let saved = l.save();
        let mut back: Link<u32> = Link::restored(saved.clone());
        assert_eq!(back.save(), saved, "what is restored saves the same");
        assert_eq!((back.unacked(), back.delivered(), back.sent_seq()), (3, 3, 5));
        // It probes first; the answer says the peer has four: only the fifth goes again.
        back.peer_up();
        assert!(back.probe_due(now));
        back.take(h(0, 4), None, now);
        assert_eq!(back.to_put(now), vec![(5, 5)]);
        assert_eq!(back.stats().frames_again, 1);
        // New frames are numbered on from the old stream; the peer's are taken once.
        assert_eq!(back.queue(6, 10), 6);
        assert!(back.take(h(3, 4), Some(102), now).duplicate);
        assert_eq!(back.take(h(4, 4), Some(103), now).deliver, vec![(4, 103)]);
    }

    #[test]
    fn a_receiver_that_lost_what_it_had_taken_is_told_so_not_left_waiting() {
        let now = Instant::now();
        let mut fresh: Link<u32> = Link::default();
        let from_old_peer = Header {
            seq: 8,
            ack: 0,
            ask: false,
            base: 7,
        };
        let t = fresh.take(from_old_peer, Some(8), now);
        assert_eq!(t.lost, Some((1, 7)));
        assert!(t.deliver.is_empty());
    }
}
