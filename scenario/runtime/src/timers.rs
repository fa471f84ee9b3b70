//! Every timer the runtime keeps, each with the one failure it bounds. Anything a message
//! can say (an order arrived, a report came, a peer has a frame, the run is over) is said
//! by a message; these are what no message can tell. ARCHITECTURE.md lists them.

use std::time::Duration;

/// How long an acknowledgement waits for a frame going the peer's way to ride on. Bounds
/// how long a sender keeps (and counts as in flight) what its peer already has when the
/// reverse direction is silent.
pub const ACK_DELAY: Duration = Duration::from_millis(20);

/// The first retransmission timeout: frames in flight with no acknowledgement for this
/// long, or a probe unanswered, make the link probe (again). Bounds the wait after a put
/// that Zenoh dropped without any token going (a router that has a peer's token again but
/// not yet its subscriber). Doubled on each timeout, up to [`RTO_MAX`].
pub const RTO_MIN: Duration = Duration::from_secs(1);

/// The longest retransmission timeout: how often a peer that answers nothing (a cut link)
/// is probed.
pub const RTO_MAX: Duration = Duration::from_secs(8);

/// Not a wait but a bound on a queue: a link's window grows by what is acknowledged, but
/// never past this much of its measured delivery rate, so on a slow link what waits is
/// kept in the sender, not queued in front of Zenoh's own keep-alives (a session whose
/// lease ran out under a backlog is what a flood looks like).
pub const QUEUE_TARGET: Duration = Duration::from_secs(2);

/// The shortest span a link's delivery rate is measured over.
pub const RATE_SPAN: Duration = Duration::from_millis(500);

/// How long a token may be gone before its agent counts as lost, under either clock, and
/// for every agent's view of the clock. Longer than Zenoh's session lease (10 s) and a
/// client's reconnection, so that a link down for a while or a process being started
/// again is not taken for a dead process. Nothing but time can tell a process that is not
/// coming back from one that is. (`ClockOptions::lost_after` can shorten it.)
pub const LOST_AFTER: Duration = Duration::from_secs(30);

/// How long a realtime agent waits, after asking to settle, for what is still on its way
/// at that instant. Realtime has no barrier to say an instant is quiet: this stands in for
/// one (many loopback or LAN round trips; at speed 1 a tenth of a simulated second).
pub const REALTIME_QUIET: Duration = Duration::from_millis(100);

/// How often a joining peer asks a realtime clock for its epoch (a query answered by
/// nobody until the clock is up), and how long one query waits.
pub const EPOCH_POLL: Duration = Duration::from_millis(200);
pub const EPOCH_QUERY: Duration = Duration::from_secs(2);

/// How long the clock waits for every agent's token before the run starts (`ClockOptions`).
pub const START_TIMEOUT: Duration = Duration::from_secs(120);

/// How often a lockstep step that waits says for whom (a log line, nothing more).
pub const WARN_EVERY: Duration = Duration::from_secs(10);

/// Not a timer but the realtime clock itself: the instant simulated time reaches the wall
/// time `unix_s` (now, when that has passed).
pub fn instant_at_unix_s(unix_s: f64) -> tokio::time::Instant {
    tokio::time::Instant::now() + Duration::from_secs_f64((unix_s - crate::unix_now_s()).max(0.0))
}
