//! A real drifter's device as its agent hears it: the fixes a GPS peer publishes on
//! `…/drifter/{id}/fix`, within the device's rate and size ([`crate::limits`]), through
//! the gate, placed in mission time; fixes that come before the realtime start held until
//! it; and the deploy order published for the crew.

use driftfleet_bus::{Format, Incoming, Node, TooLarge};
use driftfleet_mission::external::{FixGate, RunEpoch, gate_published};
use driftfleet_mission::msg::{Envelope, Xy};
use driftfleet_ocean::{GeoFrame, Point};
use driftfleet_wire::{DeployOrder, KeySpace, rfc3339};

use crate::limits::DeviceRate;
use crate::{BadMessages, RuntimeError, unix_now_s};

/// A real drifter's device as its agent hears it: fixes through the gate, presence.
pub(crate) struct Device {
    id: u32,
    frame: GeoFrame,
    gate: FixGate,
    seq: u64,
    peer: String,
    /// Fixes that came before this agent had the realtime clock's start (a device may
    /// publish as soon as the epoch is served, and the start order travels apart from
    /// it), with when they came (UTC): placed at that time once the start is here.
    early: Vec<(f64, Vec<u8>)>,
    /// Its allowance of fixes and bytes a second (wall time: not kept by a checkpoint).
    rate: DeviceRate,
}

/// What a checkpoint keeps of a device: its gate, its numbering and what it holds.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct DeviceState {
    gate: FixGate,
    seq: u64,
    early: Vec<(f64, Vec<u8>)>,
}

/// What a real drifter's agent knows of the run's clock when a fix comes.
#[derive(Clone, Copy)]
pub(crate) enum DeviceClock {
    Realtime(RunEpoch),
    /// No order yet.
    NotYet,
    Lockstep,
}

/// How many fixes a real drifter's agent holds before the run's start reaches it.
const EARLY_FIXES: usize = 10_000;

impl Device {
    pub(crate) fn new(id: u32, frame: GeoFrame, gate: FixGate, peer: String) -> Self {
        Self {
            id,
            frame,
            gate,
            seq: 0,
            peer,
            early: Vec::new(),
            rate: DeviceRate::default(),
        }
    }

    /// What a checkpoint keeps of it.
    pub(crate) fn save(&self) -> DeviceState {
        DeviceState {
            gate: self.gate.clone(),
            seq: self.seq,
            early: self.early.clone(),
        }
    }

    /// An envelope it placed before, read back from the journal: its numbering and its
    /// gate go on from there (a replay hands the envelope to the host, not through here).
    pub(crate) fn replayed(&mut self, e: &Envelope) {
        self.seq = self.seq.max(e.seq);
        if let driftfleet_mission::msg::Body::Fix(f) = &e.body {
            self.gate.accepted(f);
        }
    }

    /// Takes up what [`Device::save`] gave.
    pub(crate) fn load(&mut self, s: DeviceState) {
        (self.gate, self.seq, self.early) = (s.gate, s.seq, s.early);
    }

    /// Publishes the order to put this drifter in the water (JSON, for the crew or a
    /// release mechanism).
    pub(crate) async fn publish_order(
        &self,
        node: &Node,
        keys: &KeySpace,
        t_s: f64,
        at: Xy,
        epoch: Option<RunEpoch>,
    ) -> Result<(), RuntimeError> {
        let order = self.deploy_order(t_s, at, epoch);
        eprintln!(
            "driftfleet: deploy order for drifter {} at {:.6} N {:.6} E (t = {t_s:.0} s)",
            self.id, order.lat, order.lon
        );
        let json = serde_json::to_vec(&order).map_err(|e| RuntimeError::Task(e.to_string()))?;
        node.put(&keys.deploy(self.id), json, Format::Json).await?;
        Ok(())
    }

    /// A fix as published → the envelope its agent gets (the fix, or the notice of its
    /// refusal); nothing yet when this agent has not had the realtime start (the fix is
    /// held, [`Device::started`]) or ever, when the run is lockstep.
    /// A fix above the size cap or beyond the device's rate is refused before it is read.
    pub(crate) fn take(
        &mut self,
        m: &Result<Incoming, TooLarge>,
        clock: DeviceClock,
        bad: &mut BadMessages,
    ) -> Option<Envelope> {
        let m = match m {
            Ok(m) => m,
            Err(big) => {
                bad.note_other(&self.peer, "too-large", &big.to_string());
                return None;
            }
        };
        if let Err(why) = self.rate.admit(m.payload.len(), unix_now_s()) {
            bad.note_other(&self.peer, "rate-limited", &why);
            return None;
        }
        match clock {
            DeviceClock::Realtime(epoch) => Some(self.place(&m.payload, epoch, unix_now_s(), bad)),
            DeviceClock::NotYet if self.early.len() < EARLY_FIXES => {
                self.early.push((unix_now_s(), m.payload.clone()));
                None
            }
            DeviceClock::NotYet => {
                bad.note_other(
                    &self.peer,
                    "not-started",
                    &format!("more than {EARLY_FIXES} fixes before the run's start reached this agent"),
                );
                None
            }
            DeviceClock::Lockstep => {
                bad.note_other(&self.peer, "not-realtime", "a fix outside a realtime run");
                None
            }
        }
    }

    /// The realtime start is here: the fixes held until now, placed when they came (at
    /// mission time 0 when that was before the epoch; a fix stamped before it is refused).
    pub(crate) fn started(&mut self, epoch: RunEpoch, bad: &mut BadMessages) -> Vec<Envelope> {
        std::mem::take(&mut self.early)
            .into_iter()
            .map(|(came_unix_s, payload)| self.place(&payload, epoch, came_unix_s, bad))
            .collect()
    }

    /// The run is lockstep (it has no time to place a fix in): what was held is refused.
    pub(crate) fn not_realtime(&mut self, bad: &mut BadMessages) {
        for _ in self.early.drain(..) {
            bad.note_other(&self.peer, "not-realtime", "a fix outside a realtime run");
        }
    }

    fn place(&mut self, payload: &[u8], epoch: RunEpoch, came_unix_s: f64, bad: &mut BadMessages) -> Envelope {
        self.seq += 1;
        let (e, refused) = gate_published(
            &mut self.gate,
            self.id,
            self.seq,
            payload,
            epoch,
            epoch.elapsed_s(came_unix_s),
        );
        if let Some(r) = refused {
            bad.note_other(&self.peer, r.kind(), &r.to_string());
        }
        e
    }

    fn deploy_order(&self, t_s: f64, at: Xy, epoch: Option<RunEpoch>) -> DeployOrder {
        let (lat, lon) = self.frame.geographic(Point::new(at.x_m, at.y_m));
        DeployOrder {
            drifter: self.id,
            t_s,
            time: epoch.map(|e| rfc3339(e.unix_s(t_s))),
            lat,
            lon,
            x_m: at.x_m,
            y_m: at.y_m,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use driftfleet_mission::msg::Body;

    fn device() -> Device {
        let frame = GeoFrame::new(60.4, 5.3, 0.0).unwrap();
        Device {
            id: 7,
            frame,
            gate: FixGate::new(frame),
            seq: 0,
            peer: "drifter/7's device".into(),
            early: Vec::new(),
            rate: DeviceRate::default(),
        }
    }

    /// A realtime run at 1× that started a few seconds before `now`.
    fn epoch_before(now: f64) -> RunEpoch {
        RunEpoch {
            epoch_unix_s: (now - 5.0).floor(),
            speed: 1.0,
        }
    }

    fn fix(unix_s: f64) -> Result<Incoming, TooLarge> {
        Ok(Incoming {
            key: "driftfleet/v1/r/drifter/7/fix".into(),
            format: Format::Json,
            payload: format!(r#"{{"time": {unix_s}, "lat": 60.401, "lon": 5.301}}"#).into_bytes(),
        })
    }

    #[test]
    fn a_fix_before_the_realtime_start_is_held_and_placed_when_it_came() {
        let mut d = device();
        let mut bad = BadMessages::new("drifter/7");
        let now = unix_now_s();
        let epoch = epoch_before(now);
        assert!(d.take(&fix(now), DeviceClock::NotYet, &mut bad).is_none());
        let placed = d.started(epoch, &mut bad);
        assert_eq!(placed.len(), 1);
        let Body::Fix(f) = &placed[0].body else {
            panic!("{:?}", placed[0].body)
        };
        // Placed at its own time, delivered at the mission time it came (not when the
        // start came).
        assert_eq!(f.t_s, epoch.mission_s(now));
        assert!(
            (placed[0].deliver_s - epoch.elapsed_s(now)).abs() < 0.5,
            "{:?}",
            placed[0]
        );
        assert_eq!(bad.total(), 0);
        // Once started, fixes go straight through.
        assert!(
            d.take(&fix(now + 1.0), DeviceClock::Realtime(epoch), &mut bad)
                .is_some()
        );
    }

    #[test]
    fn a_device_taken_up_from_its_checkpoint_gates_and_numbers_as_before() {
        let mut d = device();
        let mut bad = BadMessages::new("drifter/7");
        let now = unix_now_s();
        let epoch = epoch_before(now);
        assert!(
            d.take(&fix(now - 3.0), DeviceClock::Realtime(epoch), &mut bad)
                .is_some()
        );
        let saved = d.save();
        // After the checkpoint, a fix placed and written down; then a fix held.
        let after = d.take(&fix(now - 2.0), DeviceClock::Realtime(epoch), &mut bad).unwrap();
        assert!(d.take(&fix(now), DeviceClock::NotYet, &mut bad).is_none());
        // The process started again loads the checkpoint and reads the journal back.
        let mut back = device();
        back.load(saved);
        back.replayed(&after);
        assert!(back.take(&fix(now), DeviceClock::NotYet, &mut bad).is_none());
        // (The held fix is stamped with when it came, which differs between the two.)
        let (b, a) = (back.save(), d.save());
        assert_eq!((b.gate, b.seq, b.early.len()), (a.gate, a.seq, a.early.len()));
        // The same fix is refused by both (not newer than the last), a newer one numbered
        // the same by both.
        let (a, b) = (
            d.take(&fix(now - 2.0), DeviceClock::Realtime(epoch), &mut bad),
            back.take(&fix(now - 2.0), DeviceClock::Realtime(epoch), &mut bad),
        );
        assert_eq!(a.map(|e| (e.seq, e.body)), b.map(|e| (e.seq, e.body)));
        let (a, b) = (
            d.take(&fix(now + 1.0), DeviceClock::Realtime(epoch), &mut bad).unwrap(),
            back.take(&fix(now + 1.0), DeviceClock::Realtime(epoch), &mut bad)
                .unwrap(),
        );
        assert_eq!((a.seq, &a.body), (b.seq, &b.body));
        assert_eq!(a.seq, 4, "two fixes, the refusal, this one");
    }

    #[test]
    fn fixes_in_a_lockstep_run_are_refused_as_not_realtime() {
        let mut d = device();
        let mut bad = BadMessages::new("drifter/7");
        let now = unix_now_s();
        assert!(d.take(&fix(now), DeviceClock::NotYet, &mut bad).is_none());
        d.not_realtime(&mut bad);
        assert!(d.take(&fix(now + 1.0), DeviceClock::Lockstep, &mut bad).is_none());
        assert_eq!(
            bad.counts
                .get(&("drifter/7's device".to_string(), "not-realtime".to_string())),
            Some(&2)
        );
        assert!(
            d.started(
                RunEpoch {
                    epoch_unix_s: now,
                    speed: 1.0
                },
                &mut bad
            )
            .is_empty()
        );
    }
}
