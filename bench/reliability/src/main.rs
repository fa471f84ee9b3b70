//! Our reliability layer (driftfleet-runtime's `Endpoint`: sequence numbers, cumulative
//! acknowledgements, probes, a window) against zenoh-ext's `AdvancedPublisher` /
//! `AdvancedSubscriber` (publisher cache, sample-miss detection with heartbeat, recovery,
//! history), measured side by side in one run, on 127.0.0.1 through one router:
//!
//! 1. a steady stream of N messages of ~200 B, A → router → B (flooded, then paced);
//! 2. the router closed after N/3 messages and a new one opened on the same port 1.5 s
//!    later, the sender going on throughout;
//! 3. the receiver's session closed after N/3 messages and a new receiver started 1 s later.
//!
//! Run: `cargo run --release --manifest-path bench/reliability/Cargo.toml` (about 5 min;
//! `BENCH_ONLY=1|2|3` runs one scenario, `BENCH_DEBUG=1` prints zenoh-ext's queries,
//! `RUST_LOG=zenoh_ext=trace` its own log). Every figure printed is measured in that run;
//! zenoh-ext's replies are counted from the queries its subscriber sends (see `replies_for`).
//!
//! The columns: *wall* first send → B has every message; *lat* one-way, send stamp in
//! the message to delivery to the application, over each message's first delivery;
//! *exact once* every message delivered, none twice, in order, across receiver
//! incarnations; *A puts / A kB* what the sender handed zenoh (ours: every frame, probe
//! and acknowledgement, encoded; zenoh-ext: samples × 200 B plus cache replies, without
//! heartbeats or zenoh's own per-sample headers); *B kB* our receiver's acknowledgements;
//! *1st back* the new router (or receiver) up → B's first message; *all back* → the
//! receivers have every message sent before that instant; *again* frames (samples) put a
//! second time; *kept* what the sender holds to send again.

use std::collections::HashSet;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex, OnceLock};
use std::time::{Duration, Instant};

use anyhow::{Result, anyhow};
use driftfleet_bus::{KeySpace, Node, NodeConfig};
use driftfleet_mission::msg::{AgentId, Body, Envelope};
use driftfleet_runtime::endpoint::{Endpoint, Event};
use driftfleet_runtime::journal::{Journal, Record};
use driftfleet_runtime::{Payload, free_port};
use zenoh::Wait;
use zenoh::qos::CongestionControl;
use zenoh_ext::{
    AdvancedPublisherBuilderExt, AdvancedSubscriberBuilderExt, CacheConfig, HistoryConfig, MissDetectionConfig,
    RecoveryConfig,
};

/// Messages per run.
const N: u64 = 20_000;
/// Bytes of application payload per message.
const SIZE: usize = 200;
/// The paced runs' rate: N messages take 8 s, so a fault after N/3 (2.7 s) lands
/// mid-stream and the clients are back (zenoh's reconnection backoff puts that ~3 s after
/// the router went) with the stream still going.
const RATE: f64 = 2_500.0;
/// Flooding, our sender keeps at most this many frames unacknowledged (it is how a caller
/// of `Endpoint` applies back-pressure; zenoh-ext's put blocks in zenoh's queue instead).
const FLOOD_QUEUE: usize = 1_000;
const ROUTER_OUTAGE: Duration = Duration::from_millis(1_500);
const RECEIVER_DOWN: Duration = Duration::from_millis(1_000);
/// zenoh-ext's heartbeat period (its example uses 500 ms; shorter favours its recovery).
const HEARTBEAT: Duration = Duration::from_millis(100);
/// How long after the stream's last message a run waits for the receiver to have it all
/// (zenoh-ext's queries time out after 10 s by default).
const SETTLE: Duration = Duration::from_secs(10);
/// zenoh-ext's bounded cache.
const SMALL_CACHE: usize = 1_000;
/// How many times zenoh-ext's fault runs are repeated.
const REPEAT: usize = 3;
/// How often the loops look at their quit flags.
const TICK: Duration = Duration::from_millis(20);

const RUN: &str = "reliability-bench";
const A: AgentId = AgentId::Env;
const B: AgentId = AgentId::Planner(0);
const EXT_KEY: &str = "reliability-bench/stream";

/// One clock for send and receive stamps: both ends live in this process.
fn now_ns() -> u64 {
    static T0: OnceLock<Instant> = OnceLock::new();
    T0.get_or_init(Instant::now).elapsed().as_nanos() as u64
}

fn z<T, E: std::fmt::Display>(r: std::result::Result<T, E>) -> Result<T> {
    r.map_err(|e| anyhow!("zenoh: {e}"))
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Side {
    Ours,
    /// zenoh-ext with a publisher cache of this many samples; whether the subscriber's
    /// history also detects late publishers (`HistoryConfig::detect_late_publishers`, as
    /// zenoh-ext's example does).
    Ext(usize, bool),
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Fault {
    None,
    Router,
    /// The receiver's session closed and a new receiver started (ours: with or without
    /// its journal; zenoh-ext has no such thing, `journal` is ignored there).
    Receiver {
        journal: bool,
    },
}

/// One message as a receiver delivered it to the application.
#[derive(Clone, Copy)]
struct Got {
    idx: u64,
    sent_ns: u64,
    recv_ns: u64,
}

type Log = Arc<Mutex<Vec<Got>>>;

/// What the sender shows the driver while the stream goes.
#[derive(Default)]
struct Progress {
    sent: AtomicU64,
    start_ns: AtomicU64,
    last_send_ns: AtomicU64,
    quit: AtomicBool,
}

#[derive(Default, Debug)]
struct SenderOut {
    puts: u64,
    bytes: u64,
    frames_again: u64,
    bytes_again: u64,
    kept_peak: u64,
    kept_end: u64,
    note: String,
}

#[derive(Default, Debug)]
struct ReceiverOut {
    puts: u64,
    bytes: u64,
    misses: u64,
    replayed: u64,
    error: Option<String>,
}

// ---------------------------------------------------------------- ours

/// Payload padding so that the encoded `Payload` is SIZE bytes for a typical index.
fn pad() -> &'static str {
    static PAD: OnceLock<String> = OnceLock::new();
    PAD.get_or_init(|| {
        let mut p = String::new();
        while driftfleet_bus::Blob::encode(&payload_ours(1_000, &p)).unwrap().len() < SIZE {
            p.push('x');
        }
        p
    })
}

/// One small envelope; its `seq` is the stream index and `sent_s` the send stamp.
fn payload_ours(idx: u64, pad: &str) -> Payload {
    Payload::Envelopes(vec![Envelope {
        from: A,
        to: B,
        seq: idx,
        round: 0,
        sent_s: now_ns() as f64 * 1e-9,
        deliver_s: 0.0,
        body: Body::FixRejected { kind: pad.to_string() },
    }])
}

async fn sender_ours(ep: String, rate: Option<f64>, p: Arc<Progress>) -> Result<SenderOut> {
    let keys = KeySpace::new(RUN)?;
    let node = Node::open(&NodeConfig::client(&ep)).await?;
    let mut e = Endpoint::open(&node, &keys, A, None, usize::MAX).await?;
    // The clock starts once B's token is here (the link sends nothing before anyway).
    loop {
        let raw = e.wait().await?;
        if e.handle(raw)?.iter().any(|ev| matches!(ev, Event::Up(b) if *b == B)) {
            break;
        }
    }
    let start = Instant::now();
    p.start_ns.store(now_ns(), Relaxed);
    let (mut i, mut peak) = (0u64, 0usize);
    while !p.quit.load(Relaxed) {
        let due = rate.map_or(N, |r| ((start.elapsed().as_secs_f64() * r) as u64 + 1).min(N));
        while i < due && (rate.is_some() || e.unacked(B) < FLOOD_QUEUE) {
            e.send(B, &payload_ours(i, pad()))?;
            i += 1;
            p.sent.store(i, Relaxed);
            p.last_send_ns.store(now_ns(), Relaxed);
        }
        e.pump().await?;
        peak = peak.max(e.unacked(B));
        if i == N && e.unacked(B) == 0 {
            break;
        }
        let next_due = rate
            .filter(|_| i < N)
            .map(|r| tokio::time::Instant::from_std(start + Duration::from_secs_f64(i as f64 / r)));
        tokio::select! {
            r = e.wait() => { let raw = r?; e.handle(raw)?; }
            _ = tokio::time::sleep_until(next_due.unwrap_or_else(tokio::time::Instant::now)), if next_due.is_some() => {}
            _ = tokio::time::sleep(TICK) => {}
        }
    }
    let t = e.totals();
    let out = SenderOut {
        puts: t.puts,
        bytes: t.bytes,
        frames_again: t.frames_again,
        bytes_again: t.bytes_again,
        kept_peak: peak as u64,
        kept_end: e.unacked(B) as u64,
        note: format!("{} probes, {} ack-only frames from A", t.probes, t.acks),
    };
    drop(e);
    node.close().await;
    Ok(out)
}

async fn receiver_ours(ep: String, log: Log, journal: Option<PathBuf>, quit: Arc<AtomicBool>) -> ReceiverOut {
    let mut out = ReceiverOut::default();
    if let Err(err) = receiver_ours_inner(ep, log, journal, quit, &mut out).await {
        out.error = Some(err.to_string());
    }
    out
}

async fn receiver_ours_inner(
    ep: String,
    log: Log,
    journal: Option<PathBuf>,
    quit: Arc<AtomicBool>,
    out: &mut ReceiverOut,
) -> Result<()> {
    let keys = KeySpace::new(RUN)?;
    let node = Node::open(&NodeConfig::client(&ep)).await?;
    let (journal, records) = match journal {
        Some(dir) => {
            let (j, r) = Journal::open(&dir, B, RUN, 0)?;
            (Some(j), r)
        }
        None => (None, Vec::new()),
    };
    let mut e = Endpoint::open(&node, &keys, B, journal, usize::MAX).await?;
    // What an earlier process took is taken again from the journal, as the runtime's
    // agents do: the link learns how far it had got; nothing is re-delivered.
    e.set_replaying(true);
    for r in &records {
        if let Record::Taken { from, seq, payload } = r {
            e.replay_taken(*from, *seq, payload)?;
            out.replayed += 1;
        }
    }
    e.set_replaying(false);
    let result: Result<()> = async {
        while !quit.load(Relaxed) {
            tokio::select! {
                r = e.wait() => {
                    for ev in e.handle(r?)? {
                        if let Event::Payload { payload: Payload::Envelopes(v), .. } = ev {
                            let recv_ns = now_ns();
                            let mut l = log.lock().unwrap();
                            l.extend(v.iter().map(|m| Got { idx: m.seq, sent_ns: (m.sent_s * 1e9) as u64, recv_ns }));
                        }
                    }
                    e.pump().await?;
                }
                _ = tokio::time::sleep(TICK) => {}
            }
        }
        Ok(())
    }
    .await;
    let t = e.totals();
    (out.puts, out.bytes) = (t.puts, t.bytes);
    drop(e);
    node.close().await;
    result
}

// ---------------------------------------------------------------- zenoh-ext

/// A client session opened as `NodeConfig::client` opens ours (that method's zenoh
/// config is private to the bus): no multicast scouting, no gossip, wait for the router.
fn ext_client(ep: &str) -> Result<zenoh::Config> {
    let mut c = zenoh::Config::default();
    for (k, v) in [
        ("mode", r#""client""#.to_string()),
        ("connect/endpoints", format!(r#"["{ep}"]"#)),
        ("listen/endpoints", "[]".to_string()),
        ("scouting/multicast/enabled", "false".to_string()),
        ("scouting/gossip/enabled", "false".to_string()),
        ("scouting/delay", "0".to_string()),
        ("connect/timeout_ms", "-1".to_string()),
    ] {
        z(c.insert_json5(k, &v))?;
    }
    Ok(c)
}

/// Replies a cache of `cap` samples gives to a query with `_sn` / `_max`, when `sent`
/// samples (numbered 0..sent) have been put: the cache holds the last `cap` of them.
/// zenoh-ext's replies are not visible to its user; this counts them from the queries.
fn replies_for(sn: Option<&str>, max: Option<&str>, sent: u64, cap: u64) -> u64 {
    if sent == 0 {
        return 0;
    }
    let (mut lo, mut hi) = (sent.saturating_sub(cap), sent - 1);
    if let Some(r) = sn {
        let (a, b) = r.split_once("..").unwrap_or((r, r));
        if let Ok(a) = a.parse::<u64>() {
            lo = lo.max(a);
        }
        if let Ok(b) = b.parse::<u64>() {
            hi = hi.min(b);
        }
    }
    let n = if hi >= lo { hi - lo + 1 } else { 0 };
    max.and_then(|m| m.parse::<u64>().ok()).map_or(n, |m| n.min(m))
}

async fn sender_ext(ep: String, cap: usize, rate: Option<f64>, p: Arc<Progress>) -> Result<SenderOut> {
    let session = z(zenoh::open(ext_client(&ep)?).await)?;
    // Same QoS as our bus's puts (block, not drop, under congestion; not batched).
    let publisher = z(session
        .declare_publisher(EXT_KEY)
        .congestion_control(CongestionControl::Block)
        .express(true)
        .cache(CacheConfig::default().max_samples(cap))
        .sample_miss_detection(MissDetectionConfig::default().heartbeat(HEARTBEAT))
        .publisher_detection()
        .await)?;
    // A second queryable beside the cache's, on the same keys: it answers nothing, but
    // sees every query the subscriber sends (history, recovery), so the replies the cache
    // sends can be counted (estimated from each query's range and the cache's content).
    let (queries, replies) = (Arc::new(AtomicU64::new(0)), Arc::new(AtomicU64::new(0)));
    let spy = {
        let (queries, replies, p) = (queries.clone(), replies.clone(), p.clone());
        z(session
            .declare_queryable(format!("{EXT_KEY}/@adv/pub/**"))
            .callback(move |q| {
                queries.fetch_add(1, Relaxed);
                let params = q.parameters();
                let n = replies_for(params.get("_sn"), params.get("_max"), p.sent.load(Relaxed), cap as u64);
                replies.fetch_add(n, Relaxed);
                if std::env::var_os("BENCH_DEBUG").is_some() {
                    eprintln!(
                        "[{:.3} s] query {} -> ~{n} replies",
                        now_ns() as f64 * 1e-9,
                        q.selector()
                    );
                }
            })
            .await)?
    };
    // The clock starts once B's subscriber has reached us through the router.
    while !z(publisher.matching_status().await)?.matching() {
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    let start = Instant::now();
    p.start_ns.store(now_ns(), Relaxed);
    let mut buf = vec![b'x'; SIZE];
    for i in 0..N {
        if p.quit.load(Relaxed) {
            break;
        }
        if let Some(r) = rate {
            tokio::time::sleep_until(tokio::time::Instant::from_std(
                start + Duration::from_secs_f64(i as f64 / r),
            ))
            .await;
        }
        buf[..8].copy_from_slice(&i.to_le_bytes());
        buf[8..16].copy_from_slice(&now_ns().to_le_bytes());
        z(publisher.put(buf.clone()).await)?;
        p.sent.store(i + 1, Relaxed);
        p.last_send_ns.store(now_ns(), Relaxed);
    }
    let first_put = start;
    // The publisher stays (its cache serves recovery) until the driver is done.
    while !p.quit.load(Relaxed) {
        tokio::time::sleep(TICK).await;
    }
    let sent = p.sent.load(Relaxed);
    let heartbeats = (first_put.elapsed().as_secs_f64() / HEARTBEAT.as_secs_f64()) as u64;
    let (q, r) = (queries.load(Relaxed), replies.load(Relaxed));
    let out = SenderOut {
        puts: sent + r,
        bytes: (sent + r) * SIZE as u64,
        frames_again: r,
        bytes_again: r * SIZE as u64,
        kept_peak: sent.min(cap as u64),
        kept_end: sent.min(cap as u64),
        note: format!(
            "+~{heartbeats} heartbeats (not in bytes); {q} queries seen, their replies (est.) counted as puts again"
        ),
    };
    drop(spy);
    drop(publisher);
    let _ = session.close().await;
    Ok(out)
}

async fn receiver_ext(ep: String, late: bool, log: Log, quit: Arc<AtomicBool>) -> ReceiverOut {
    let mut out = ReceiverOut::default();
    let r: Result<()> = async {
        let session = z(zenoh::open(ext_client(&ep)?).await)?;
        let sub = z(session
            .declare_subscriber(EXT_KEY)
            .history(if late {
                HistoryConfig::default().detect_late_publishers()
            } else {
                HistoryConfig::default()
            })
            .recovery(RecoveryConfig::<false>::default().heartbeat())
            .subscriber_detection()
            .callback(move |s| {
                let b = s.payload().to_bytes();
                let word = |at: usize| u64::from_le_bytes(b[at..at + 8].try_into().unwrap());
                let got = Got {
                    idx: word(0),
                    sent_ns: word(8),
                    recv_ns: now_ns(),
                };
                log.lock().unwrap().push(got);
            })
            .await)?;
        let misses = Arc::new(AtomicU64::new(0));
        let m = misses.clone();
        let listener = z(sub
            .sample_miss_listener()
            .callback(move |miss| {
                m.fetch_add(miss.nb() as u64, Relaxed);
            })
            .wait())?;
        while !quit.load(Relaxed) {
            tokio::time::sleep(TICK).await;
        }
        out.misses = misses.load(Relaxed);
        drop(listener);
        drop(sub);
        let _ = session.close().await;
        Ok(())
    }
    .await;
    out.error = r.err().map(|e| e.to_string());
    out
}

// ---------------------------------------------------------------- driver

fn spawn_receiver(
    side: Side,
    ep: &str,
    log: Log,
    journal: Option<PathBuf>,
    quit: Arc<AtomicBool>,
) -> tokio::task::JoinHandle<ReceiverOut> {
    let ep = ep.to_string();
    match side {
        Side::Ours => tokio::spawn(receiver_ours(ep, log, journal, quit)),
        Side::Ext(_, late) => tokio::spawn(receiver_ext(ep, late, log, quit)),
    }
}

struct Outcome {
    /// Which repetition, when a run is repeated (" #2").
    tag: String,
    side: Side,
    fault: Fault,
    /// One log per receiver incarnation.
    logs: Vec<Vec<Got>>,
    start_ns: u64,
    /// When the router or the receiver came back, and how many messages had gone by then.
    back_ns: Option<u64>,
    sent_at_back: u64,
    sender: SenderOut,
    receivers: Vec<ReceiverOut>,
}

async fn run(side: Side, fault: Fault, rate: Option<f64>) -> Result<Outcome> {
    let ep = format!("tcp/127.0.0.1:{}", free_port()?);
    let mut router = Some(Node::open(&NodeConfig::router(&ep)).await?);
    let p = Arc::new(Progress::default());
    let journal = matches!(fault, Fault::Receiver { journal: true })
        .then(|| std::env::temp_dir().join(format!("reliability-bench-{}-{}", std::process::id(), now_ns())));
    let mut logs: Vec<Log> = vec![Log::default()];
    let mut quits = vec![Arc::new(AtomicBool::new(false))];
    let mut rx = vec![spawn_receiver(
        side,
        &ep,
        logs[0].clone(),
        journal.clone(),
        quits[0].clone(),
    )];
    let tx = {
        let (ep, p) = (ep.clone(), p.clone());
        match side {
            Side::Ours => tokio::spawn(sender_ours(ep, rate, p)),
            Side::Ext(cap, _) => tokio::spawn(sender_ext(ep, cap, rate, p)),
        }
    };
    let mut receivers = Vec::new();
    let (mut back_ns, mut sent_at_back) = (None, 0);
    if fault != Fault::None {
        while p.sent.load(Relaxed) < N / 3 && !tx.is_finished() {
            tokio::time::sleep(Duration::from_millis(1)).await;
        }
        match fault {
            Fault::Router => {
                router.take().expect("router up").close().await;
                tokio::time::sleep(ROUTER_OUTAGE).await;
                router = Some(Node::open(&NodeConfig::router(&ep)).await?);
            }
            _ => {
                quits[0].store(true, Relaxed);
                receivers.push(rx.pop().expect("first receiver").await?);
                tokio::time::sleep(RECEIVER_DOWN).await;
                logs.push(Log::default());
                quits.push(Arc::new(AtomicBool::new(false)));
                rx.push(spawn_receiver(
                    side,
                    &ep,
                    logs[1].clone(),
                    journal.clone(),
                    quits[1].clone(),
                ));
            }
        }
        back_ns = Some(now_ns());
        sent_at_back = p.sent.load(Relaxed);
    }
    // Done when the receivers between them have every message and the newest one has the
    // last; or when the receiver failed; or SETTLE after the last send.
    // (The figures come from the receivers' own stamps: this loop's period costs nothing.)
    let hard_deadline = Instant::now() + Duration::from_secs(60);
    loop {
        let total: usize = logs.iter().map(|l| l.lock().unwrap().len()).sum();
        let complete = total as u64 >= N && {
            let mut seen = HashSet::new();
            for l in &logs {
                seen.extend(l.lock().unwrap().iter().map(|g| g.idx));
            }
            seen.len() as u64 == N && logs.last().unwrap().lock().unwrap().iter().any(|g| g.idx == N - 1)
        };
        let sent_all = p.sent.load(Relaxed) == N;
        let late = sent_all && now_ns() > p.last_send_ns.load(Relaxed) + SETTLE.as_nanos() as u64;
        let failed = rx.last().is_some_and(|h| h.is_finished()) || (tx.is_finished() && !sent_all);
        if complete || late || failed || Instant::now() > hard_deadline {
            break;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Our sender ends by itself once everything is acknowledged; give it the time.
    let until = Instant::now() + Duration::from_secs(5);
    while !tx.is_finished() && Instant::now() < until && side == Side::Ours {
        tokio::time::sleep(TICK).await;
    }
    p.quit.store(true, Relaxed);
    let sender = tx.await??;
    for (q, h) in quits.iter().skip(receivers.len()).zip(rx) {
        q.store(true, Relaxed);
        receivers.push(h.await?);
    }
    if let Some(r) = router {
        r.close().await;
    }
    if let Some(dir) = journal {
        let _ = std::fs::remove_dir_all(dir);
    }
    Ok(Outcome {
        tag: String::new(),
        side,
        fault,
        logs: logs.iter().map(|l| l.lock().unwrap().clone()).collect(),
        start_ns: p.start_ns.load(Relaxed),
        back_ns,
        sent_at_back,
        sender,
        receivers,
    })
}

// ---------------------------------------------------------------- figures

struct Figures {
    dups: u64,
    missing: u64,
    in_order: bool,
    /// First send → the receiver(s) had every message they ever got (s).
    wall_s: Option<f64>,
    lat_mean_ms: f64,
    lat_p99_ms: f64,
}

fn figures(o: &Outcome) -> Figures {
    let mut seen = HashSet::new();
    let (mut total, mut in_order, mut last_first) = (0u64, true, 0u64);
    let mut lat: Vec<u64> = Vec::new();
    let mut prev: Option<u64> = None;
    for l in &o.logs {
        for g in l {
            total += 1;
            // Order is judged across incarnations too: one stream, as the application sees it.
            if prev.is_some_and(|p| g.idx <= p) {
                in_order = false;
            }
            prev = Some(g.idx);
            if seen.insert(g.idx) {
                last_first = last_first.max(g.recv_ns);
                lat.push(g.recv_ns.saturating_sub(g.sent_ns));
            }
        }
    }
    lat.sort_unstable();
    let distinct = seen.len() as u64;
    let mean = lat.iter().sum::<u64>() as f64 / lat.len().max(1) as f64;
    let p99 = lat
        .get((lat.len() * 99 / 100).min(lat.len().saturating_sub(1)))
        .copied()
        .unwrap_or(0);
    Figures {
        dups: total - distinct,
        missing: N - distinct,
        in_order,
        wall_s: (distinct == N).then(|| (last_first.saturating_sub(o.start_ns)) as f64 * 1e-9),
        lat_mean_ms: mean * 1e-6,
        lat_p99_ms: p99 as f64 * 1e-6,
    }
}

/// From `back` (router or receiver back): the first message the (new) receiver got, and
/// when every message sent before `back` had reached the receiver(s) (None: never).
fn recovery(o: &Outcome) -> (Option<f64>, Option<f64>) {
    let Some(back) = o.back_ns else { return (None, None) };
    let first = o
        .logs
        .last()
        .unwrap()
        .iter()
        .map(|g| g.recv_ns)
        .filter(|&t| t >= back)
        .min();
    let mut had = vec![None::<u64>; o.sent_at_back as usize];
    for g in o.logs.iter().flatten() {
        if let Some(h) = had.get_mut(g.idx as usize) {
            *h = Some(h.map_or(g.recv_ns, |t: u64| t.min(g.recv_ns)));
        }
    }
    let all = had.iter().try_fold(0u64, |m, h| h.map(|t| m.max(t)));
    let s = |t: u64| t.saturating_sub(back) as f64 * 1e-9;
    (first.map(s), all.map(s))
}

fn name(o: &Outcome) -> String {
    let base: String = match (o.side, o.fault) {
        (Side::Ours, Fault::Receiver { journal: false }) => "ours, no journal".into(),
        (Side::Ours, Fault::Receiver { journal: true }) => "ours, journal".into(),
        (Side::Ours, _) => "ours (Endpoint)".into(),
        (Side::Ext(c, true), _) => format!("zenoh-ext cache {c}"),
        (Side::Ext(c, false), _) => format!("zenoh-ext {c} no late-pub"),
    };
    base + &o.tag
}

fn secs(v: Option<f64>) -> String {
    v.map_or("never".into(), |s| format!("{s:.3}"))
}

fn kb(b: u64) -> String {
    format!("{:.0}", b as f64 / 1000.0)
}

fn print_stream(title: &str, outs: &[Outcome]) {
    println!("\n{title}");
    println!(
        "{:<26} {:>8} {:>8} {:>9} {:>9} {:>6} {:>7} {:>9} {:>9} {:>7}",
        "layer", "wall s", "msg/s", "lat mean", "lat p99", "exact", "A puts", "A kB", "B kB", "kept"
    );
    println!(
        "{:<26} {:>8} {:>8} {:>9} {:>9} {:>6} {:>7} {:>9} {:>9} {:>7}",
        "", "", "", "ms", "ms", "once", "", "", "(acks)", "at end"
    );
    for o in outs {
        let f = figures(o);
        let exact = f.missing == 0 && f.dups == 0 && f.in_order;
        println!(
            "{:<26} {:>8} {:>8} {:>9.3} {:>9.3} {:>6} {:>7} {:>9} {:>9} {:>7}",
            name(o),
            secs(f.wall_s),
            f.wall_s.map_or("-".into(), |w| format!("{:.0}", N as f64 / w)),
            f.lat_mean_ms,
            f.lat_p99_ms,
            if exact { "yes" } else { "NO" },
            o.sender.puts,
            kb(o.sender.bytes),
            if o.side == Side::Ours {
                kb(o.receivers.iter().map(|r| r.bytes).sum())
            } else {
                "-".into()
            },
            o.sender.kept_end,
        );
    }
    notes(outs);
}

fn print_router(outs: &[Outcome]) {
    println!(
        "\n2. Router closed after {} messages, a new router on the same port {:.1} s later; paced {:.0} msg/s throughout",
        N / 3,
        ROUTER_OUTAGE.as_secs_f64(),
        RATE
    );
    println!(
        "{:<26} {:>7} {:>5} {:>6} {:>6} {:>9} {:>9} {:>9} {:>8} {:>9} {:>7} {:>7}",
        "layer",
        "missing",
        "dups",
        "order",
        "exact",
        "1st back",
        "all back",
        "A kB",
        "again",
        "again kB",
        "kept",
        "kept"
    );
    println!(
        "{:<26} {:>7} {:>5} {:>6} {:>6} {:>9} {:>9} {:>9} {:>8} {:>9} {:>7} {:>7}",
        "", "", "", "", "once", "s", "s", "", "frames", "", "peak", "at end"
    );
    for o in outs {
        let f = figures(o);
        let (first, all) = recovery(o);
        println!(
            "{:<26} {:>7} {:>5} {:>6} {:>6} {:>9} {:>9} {:>9} {:>8} {:>9} {:>7} {:>7}",
            name(o),
            f.missing,
            f.dups,
            if f.in_order { "yes" } else { "NO" },
            if f.missing == 0 && f.dups == 0 && f.in_order {
                "yes"
            } else {
                "NO"
            },
            secs(first),
            secs(all),
            kb(o.sender.bytes),
            o.sender.frames_again,
            kb(o.sender.bytes_again),
            o.sender.kept_peak,
            o.sender.kept_end,
        );
    }
    notes(outs);
}

fn print_receiver(outs: &[Outcome]) {
    println!(
        "\n3. Receiver's session closed after {} messages, a new receiver {:.1} s later; paced {:.0} msg/s throughout",
        N / 3,
        RECEIVER_DOWN.as_secs_f64(),
        RATE
    );
    println!(
        "{:<26} {:>7} {:>8} {:>9} {:>9} {:>7} {:>6} {:>9} {:>9} {:>7} {:>7}",
        "layer",
        "old B",
        "sent b4",
        "new B got",
        "of which",
        "missing",
        "exact",
        "all back",
        "again kB",
        "kept",
        "kept"
    );
    println!(
        "{:<26} {:>7} {:>8} {:>9} {:>9} {:>7} {:>6} {:>9} {:>9} {:>7} {:>7}",
        "", "had", "new B", "of those", "old had", "(union)", "once", "s", "", "peak", "at end"
    );
    for o in outs {
        let f = figures(o);
        let (_, all) = recovery(o);
        let old: HashSet<u64> = o.logs[0].iter().map(|g| g.idx).collect();
        let new_before: HashSet<u64> = o.logs.get(1).map_or(HashSet::new(), |l| {
            l.iter().map(|g| g.idx).filter(|&i| i < o.sent_at_back).collect()
        });
        let refused = o.receivers.get(1).and_then(|r| r.error.as_ref());
        println!(
            "{:<26} {:>7} {:>8} {:>9} {:>9} {:>7} {:>6} {:>9} {:>9} {:>7} {:>7}",
            name(o),
            old.len(),
            o.sent_at_back,
            new_before.len(),
            new_before.intersection(&old).count(),
            if refused.is_some() {
                "-".into()
            } else {
                f.missing.to_string()
            },
            if refused.is_some() {
                "-"
            } else if f.missing == 0 && f.dups == 0 && f.in_order {
                "yes"
            } else {
                "NO"
            },
            if refused.is_some() { "refused".into() } else { secs(all) },
            kb(o.sender.bytes_again),
            o.sender.kept_peak,
            o.sender.kept_end,
        );
    }
    notes(outs);
}

fn notes(outs: &[Outcome]) {
    for o in outs {
        let mut n = vec![o.sender.note.clone()];
        let misses: u64 = o.receivers.iter().map(|r| r.misses).sum();
        if matches!(o.side, Side::Ext(..)) {
            n.push(format!("miss listener reported {misses} missed"));
        }
        for r in &o.receivers {
            if r.replayed > 0 {
                n.push(format!("new B replayed {} frames from its journal", r.replayed));
            }
            if let Some(e) = &r.error {
                let e: String = e.chars().take(150).collect();
                n.push(format!("receiver: {e}…"));
            }
        }
        println!("  {}: {}", name(o), n.join("; "));
    }
}

#[tokio::main(flavor = "multi_thread")]
async fn main() -> Result<()> {
    now_ns();
    // RUST_LOG=zenoh_ext=trace shows zenoh-ext's queries and replies (on stderr).
    driftfleet_bus::log_from_env();
    let sides = [Side::Ours, Side::Ext(N as usize, true), Side::Ext(SMALL_CACHE, true)];
    println!(
        "Reliability bench: {N} messages of {SIZE} B payload, A -> router -> B on 127.0.0.1 (zenoh 1.10 clients, multicast scouting off)"
    );
    println!(
        "ours: driftfleet-runtime Endpoint (acks, probes, window); zenoh-ext: AdvancedPublisher(cache, miss detection, heartbeat {} ms, publisher detection) + AdvancedSubscriber(history + late publishers, recovery by heartbeat)",
        HEARTBEAT.as_millis()
    );
    // BENCH_ONLY=2 (say) runs one scenario, for debugging.
    let only = std::env::var("BENCH_ONLY").ok();
    let wanted = |n: &str| only.as_deref().is_none_or(|o| o == n);
    // zenoh-ext's history after a fault varies from run to run (it races live samples
    // against its own queries), so its fault rows are repeated.
    let reps = |s: Side| if matches!(s, Side::Ext(..)) { REPEAT } else { 1 };
    let runs = |fault: Fault, rate: Option<f64>, again: bool| {
        sides
            .map(|s| (s, fault, rate, if again { reps(s) } else { 1 }))
            .to_vec()
    };
    let mut r3 = runs(Fault::Receiver { journal: false }, Some(RATE), true);
    r3.insert(1, (Side::Ours, Fault::Receiver { journal: true }, Some(RATE), 1));
    // The same subscriber without late-publisher detection: history from its first query only.
    let no_late = [Side::Ext(N as usize, false), Side::Ext(SMALL_CACHE, false)];
    r3.extend(no_late.map(|s| (s, Fault::Receiver { journal: false }, Some(RATE), REPEAT)));
    let scenarios = [
        ("1", runs(Fault::None, None, false)),
        ("1", runs(Fault::None, Some(RATE), false)),
        ("2", runs(Fault::Router, Some(RATE), true)),
        ("3", r3),
    ];
    for (k, (n, list)) in scenarios.into_iter().enumerate() {
        if !wanted(n) {
            continue;
        }
        let mut outs = Vec::new();
        for (s, fault, rate, times) in list {
            for t in 1..=times {
                let mut o = run(s, fault, rate).await?;
                if times > 1 {
                    o.tag = format!(" #{t}");
                }
                outs.push(o);
            }
        }
        match k {
            0 => print_stream(
                &format!(
                    "1a. Steady stream, flooded (ours: at most {FLOOD_QUEUE} unacknowledged; zenoh-ext: put blocks in zenoh's queue)"
                ),
                &outs,
            ),
            1 => print_stream(
                &format!("1b. Steady stream, paced {RATE:.0} msg/s (latency unloaded)"),
                &outs,
            ),
            2 => print_router(&outs),
            _ => print_receiver(&outs),
        }
    }
    println!(
        "\nkept: ours = frames A still holds unacknowledged (Endpoint::unacked); zenoh-ext = samples in the publisher cache (min(sent, cache)), held as long as the publisher lives"
    );
    Ok(())
}
