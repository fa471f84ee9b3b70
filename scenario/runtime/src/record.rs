//! Recording a run: every message on its keys, decoded and written as JSON into an MCAP
//! file, one channel per key with the message's JSON Schema, so that Foxglove opens it;
//! the scenario goes in first, on `…/scenario`, so that `driftfleet replay` can run the
//! mission again from the file alone. The recorder is a session of its own that hears
//! the bus as any peer would.

use std::collections::BTreeMap;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use driftfleet_bus::{Incoming, Node, decode};
use driftfleet_mission::agent::Step;
use driftfleet_mission::external::{FixGate, RunEpoch, gate_published};
use driftfleet_mission::msg::Envelope;
use driftfleet_wire::AgentId;
use driftfleet_wire::{DeployOrder, ExternalFix, Key, KeySpace};
use serde::Serialize;

use crate::RuntimeError;
use crate::protocol::{ClockMsg, Frame, Payload, Report};

/// Where to record, and the scenario (TOML) the run resolved.
#[derive(Debug, Clone)]
pub struct RecordTo {
    pub path: PathBuf,
    pub scenario_toml: String,
}

/// The message on `…/scenario`.
#[derive(Debug, Clone, Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct ScenarioRecord {
    pub run: String,
    /// The resolved scenario, as `driftfleet scenario show` prints it.
    pub toml: String,
}

/// A fix that was not JSON of a fix's shape, as its bytes said.
#[derive(Debug, Clone, Serialize, serde::Deserialize, schemars::JsonSchema)]
pub struct RawFix {
    pub text: String,
}

/// The schema names of the channels.
pub const ENVELOPE_SCHEMA: &str = "driftfleet.Envelope";
pub const FIX_SCHEMA: &str = "driftfleet.ExternalFix";
pub const RAW_FIX_SCHEMA: &str = "driftfleet.RawFix";
pub const SCENARIO_SCHEMA: &str = "driftfleet.Scenario";
pub const CLOCK_SCHEMA: &str = "driftfleet.ClockMsg";
pub const REPORT_SCHEMA: &str = "driftfleet.Report";

/// A recording under way.
pub struct Recording {
    node: Node,
    writer: tokio::task::JoinHandle<Result<u64, RuntimeError>>,
}

fn mcap_err(path: &Path, e: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Record(format!("{}: {e}", path.display()))
}

fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

struct Channels {
    w: mcap::Writer<BufWriter<std::fs::File>>,
    schemas: BTreeMap<&'static str, u16>,
    /// By topic and schema: the clock's inbox key to the environment carries both its
    /// orders and its notices.
    channels: BTreeMap<(String, &'static str), u16>,
    sequence: u32,
    messages: u64,
    path: PathBuf,
    /// Frames recorded, by (from, to, number).
    frames: std::collections::BTreeSet<(AgentId, AgentId, u64)>,
}

impl Channels {
    fn write<T: Serialize + schemars::JsonSchema>(
        &mut self,
        schema: &'static str,
        topic: &str,
        value: &T,
        publish_ns: u64,
    ) -> Result<(), RuntimeError> {
        let path = self.path.clone();
        let schema_id = match self.schemas.get(schema) {
            Some(&id) => id,
            None => {
                let json = serde_json::to_vec(&schemars::schema_for!(T)).map_err(|e| mcap_err(&path, e))?;
                let id = self
                    .w
                    .add_schema(schema, "jsonschema", &json)
                    .map_err(|e| mcap_err(&path, e))?;
                self.schemas.insert(schema, id);
                id
            }
        };
        let channel_id = match self.channels.get(&(topic.to_string(), schema)) {
            Some(&id) => id,
            None => {
                let id = self
                    .w
                    .add_channel(schema_id, topic, "json", &BTreeMap::new())
                    .map_err(|e| mcap_err(&path, e))?;
                self.channels.insert((topic.to_string(), schema), id);
                id
            }
        };
        let data = serde_json::to_vec(value).map_err(|e| mcap_err(&path, e))?;
        self.sequence += 1;
        self.messages += 1;
        self.w
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id,
                    sequence: self.sequence,
                    log_time: now_ns(),
                    publish_time: publish_ns,
                },
                &data,
            )
            .map_err(|e| mcap_err(&path, e))
    }

    /// One sample off the bus, by what its key says it is. What does not decode is not
    /// recorded (the agents refuse it too, and count it).
    fn take(&mut self, keys: &KeySpace, m: &Incoming) -> Result<(), RuntimeError> {
        let now = now_ns();
        let run = keys.run();
        let Some(key) = keys.parse(&m.key) else {
            return Ok(());
        };
        if let Key::Inbox { .. } = key {
            // Each frame once (a frame put again is the same frame), its payload by kind.
            let Ok(f) = decode::<Frame>(run, m.format, &m.payload) else {
                return Ok(());
            };
            if f.seq == 0 || !self.frames.insert((f.from, f.to, f.seq)) {
                return Ok(());
            }
            match f.payload.decode::<Payload>() {
                Ok(Payload::Envelopes(batch)) => {
                    for e in batch {
                        self.write(ENVELOPE_SCHEMA, &m.key, &e, (e.sent_s * 1e9) as u64)?;
                    }
                }
                Ok(Payload::Clock(c)) => self.write(CLOCK_SCHEMA, &m.key, &c, now)?,
                Ok(Payload::Report(r)) => self.write(REPORT_SCHEMA, &m.key, &r, now)?,
                Err(_) => {}
            }
        } else if let Key::Fix(_) = key {
            // As published, good or bad: a replay passes them through the gate again.
            match serde_json::from_slice::<ExternalFix>(&m.payload) {
                Ok(f) => self.write(FIX_SCHEMA, &m.key, &f, now)?,
                Err(_) => self.write(
                    RAW_FIX_SCHEMA,
                    &format!("{}/unparsed", m.key),
                    &RawFix {
                        text: String::from_utf8_lossy(&m.payload).into_owned(),
                    },
                    now,
                )?,
            }
        } else if let Key::Deploy(_) = key
            && let Ok(d) = serde_json::from_slice::<DeployOrder>(&m.payload)
        {
            self.write("driftfleet.DeployOrder", &m.key, &d, now)?;
        }
        Ok(())
    }
}

impl Recording {
    /// Starts recording every message of `keys`' run heard on `node` into `to.path`.
    pub async fn start(
        node: Node,
        keys: &KeySpace,
        to: &RecordTo,
        max_frame_bytes: usize,
    ) -> Result<Self, RuntimeError> {
        let path = to.path.clone();
        let file = std::fs::File::create(&path).map_err(|e| mcap_err(&path, e))?;
        let w = mcap::WriteOptions::new()
            .compression(None)
            .profile("driftfleet")
            .create(BufWriter::new(file))
            .map_err(|e| mcap_err(&path, e))?;
        let mut ch = Channels {
            w,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            sequence: 0,
            messages: 0,
            path: path.clone(),
            frames: Default::default(),
        };
        ch.write(
            SCENARIO_SCHEMA,
            &keys.scenario(),
            &ScenarioRecord {
                run: keys.run().to_string(),
                toml: to.scenario_toml.clone(),
            },
            0,
        )?;
        // What the agents refuse by its size is not recorded (they count it).
        let mut rx = node
            .subscribe(&format!("{}/**", keys.prefix()), max_frame_bytes)
            .await?;
        let keys = keys.clone();
        let writer = tokio::task::spawn_blocking(move || {
            while let Some(m) = rx.blocking_recv() {
                if let Ok(m) = m {
                    ch.take(&keys, &m)?;
                }
            }
            ch.w.finish().map_err(|e| mcap_err(&ch.path, e))?;
            Ok(ch.messages)
        });
        Ok(Self { node, writer })
    }

    /// Stops listening, writes the file's summary; returns how many messages it holds.
    pub async fn finish(self) -> Result<u64, RuntimeError> {
        self.node.close().await;
        self.writer.await.map_err(|e| RuntimeError::Task(e.to_string()))?
    }
}

/// A fix as the recorder heard it: whose, its bytes, when it arrived (UTC).
pub struct RecordedFix {
    pub drifter: u32,
    pub payload: Vec<u8>,
    pub arrived_unix_s: f64,
}

/// What a recording holds for `driftfleet replay` and `rerun`: the scenario, the realtime
/// clock's epoch and the messages from outside the run (devices' fixes as published), in
/// the order recorded; every envelope between agents, and under lockstep each agent's
/// orders from the clock and its reports back.
pub struct Replay {
    pub run: String,
    pub scenario_toml: String,
    pub epoch: Option<RunEpoch>,
    pub fixes: Vec<RecordedFix>,
    /// Every message in the file.
    pub messages: u64,
    pub envelopes: Vec<Envelope>,
    /// Each agent's lockstep orders (step number, step), in the order recorded.
    pub orders: BTreeMap<AgentId, Vec<(u64, Step)>>,
    /// Each agent's reports to the clock, in the order recorded.
    pub reports: BTreeMap<AgentId, Vec<Report>>,
}

impl Replay {
    /// The recorded fixes of `cfg`'s real drifters through their gates again, at the mission
    /// times they arrived: what the in-memory driver feeds them.
    pub fn feed(&self, cfg: &driftfleet_mission::MissionConfig) -> Vec<Envelope> {
        let (Some(epoch), Some(frame)) = (self.epoch, cfg.frame) else {
            return Vec::new();
        };
        let mut gates: BTreeMap<u32, (FixGate, u64)> = BTreeMap::new();
        self.fixes
            .iter()
            .filter(|f| cfg.is_external(f.drifter))
            .map(|f| {
                let (gate, seq) = gates.entry(f.drifter).or_insert_with(|| (FixGate::new(frame), 0));
                *seq += 1;
                gate_published(
                    gate,
                    f.drifter,
                    *seq,
                    &f.payload,
                    epoch,
                    epoch.elapsed_s(f.arrived_unix_s),
                )
                .0
            })
            .collect()
    }
}

pub fn read_recording(path: &Path) -> Result<Replay, RuntimeError> {
    let bytes = std::fs::read(path).map_err(|e| mcap_err(path, e))?;
    let not_ours = || {
        mcap_err(
            path,
            "no scenario ahead of the messages (not a recording `driftfleet run --record` wrote)",
        )
    };
    // The recorder writes the scenario first: it names the run, and so the keys.
    let mut scenario: Option<(ScenarioRecord, KeySpace)> = None;
    let mut epoch = None;
    let mut fixes = Vec::new();
    let mut messages = 0;
    let (mut envelopes, mut orders, mut reports) = (Vec::new(), BTreeMap::new(), BTreeMap::new());
    for m in mcap::MessageStream::new(&bytes).map_err(|e| mcap_err(path, e))? {
        let m = m.map_err(|e| mcap_err(path, e))?;
        messages += 1;
        let schema = m.channel.schema.as_ref().map_or("", |s| s.name.as_str());
        let topic = m.channel.topic.as_str();
        let bad = |e: serde_json::Error| mcap_err(path, format!("a {schema} on {topic}: {e}"));
        if schema == SCENARIO_SCHEMA {
            let s: ScenarioRecord = serde_json::from_slice(&m.data).map_err(bad)?;
            let keys = KeySpace::new(&s.run)?;
            scenario = Some((s, keys));
            continue;
        }
        let Some((_, keys)) = &scenario else {
            return Err(not_ours());
        };
        match (schema, keys.parse(topic.trim_end_matches("/unparsed"))) {
            (ENVELOPE_SCHEMA, Some(Key::Inbox { .. })) => {
                envelopes.push(serde_json::from_slice::<Envelope>(&m.data).map_err(bad)?)
            }
            (CLOCK_SCHEMA, Some(Key::Inbox { to, .. })) => match serde_json::from_slice(&m.data).map_err(bad)? {
                ClockMsg::Start {
                    epoch_unix_s, speed, ..
                } => epoch = Some(RunEpoch { epoch_unix_s, speed }),
                ClockMsg::Step { n, step, .. } => orders.entry(to).or_insert_with(Vec::new).push((n, step)),
                ClockMsg::Finish => {}
            },
            (REPORT_SCHEMA, Some(Key::Inbox { from, .. })) => {
                if let Some(agent) = AgentId::parse(from) {
                    reports
                        .entry(agent)
                        .or_insert_with(Vec::new)
                        .push(serde_json::from_slice::<Report>(&m.data).map_err(bad)?);
                }
            }
            (FIX_SCHEMA | RAW_FIX_SCHEMA, Some(Key::Fix(drifter))) => {
                let payload = if schema == RAW_FIX_SCHEMA {
                    serde_json::from_slice::<RawFix>(&m.data).map_or_else(|_| Vec::new(), |r| r.text.into_bytes())
                } else {
                    m.data.to_vec()
                };
                fixes.push(RecordedFix {
                    drifter,
                    payload,
                    arrived_unix_s: m.log_time as f64 * 1e-9,
                });
            }
            _ => {}
        }
    }
    let (s, _) = scenario.ok_or_else(not_ours)?;
    Ok(Replay {
        run: s.run,
        scenario_toml: s.toml,
        epoch,
        fixes,
        messages,
        envelopes,
        orders,
        reports,
    })
}
