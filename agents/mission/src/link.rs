//! The radio link model, applied in simulated time by the environment (the medium) to
//! every radio message: latency (fixed + uniform jitter), independent loss, Gilbert–Elliott
//! bursts and range, after MOOS-IvP's uFldNodeComms where the names mean the same
//! (`comms_range`, `critical_range`), but seeded and with latency.
//!
//! Every link (an ordered pair of agents) has its own random stream, seeded from the
//! run's seed and the pair, and draws exactly four numbers per message in a fixed order
//! whatever happens to it, so a link's fate sequence depends only on how many messages
//! crossed it: the same in every driver.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use driftfleet_wire::AgentId;

/// Burst loss: a two-state Markov chain stepped once per message.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct GilbertElliott {
    pub p_good_to_bad: f64,
    pub p_bad_to_good: f64,
    pub loss_good: f64,
    pub loss_bad: f64,
}

impl GilbertElliott {
    /// The long-run loss rate: π_bad·loss_bad + π_good·loss_good.
    pub fn mean_loss(&self) -> f64 {
        let pi_bad = self.p_good_to_bad / (self.p_good_to_bad + self.p_bad_to_good);
        pi_bad * self.loss_bad + (1.0 - pi_bad) * self.loss_good
    }
}

/// Distance-dependent delivery: always within `critical_range_m`, never beyond
/// `comms_range_m`, with the loss probability rising linearly in between.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct RangeModel {
    pub comms_range_m: f64,
    pub critical_range_m: f64,
}

/// One link's model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct LinkConfig {
    pub latency_s: f64,
    /// Added delay, uniform in [0, jitter_s].
    pub jitter_s: f64,
    /// Independent loss probability per message; with `burst`, on top of it (a message
    /// the burst state lets through is lost with this probability).
    pub loss: f64,
    pub burst: Option<GilbertElliott>,
    pub range: Option<RangeModel>,
}

impl LinkConfig {
    /// Lossless and instant.
    pub const IDEAL: LinkConfig = LinkConfig {
        latency_s: 0.0,
        jitter_s: 0.0,
        loss: 0.0,
        burst: None,
        range: None,
    };

    /// A lossy preset: 0.5 s latency with up to 1.5 s jitter, Gilbert–Elliott bursts
    /// losing 20 % in the long run (bursts of 5 messages on average), and a 400 m radio
    /// range that loses nothing within 150 m.
    pub const LOSSY: LinkConfig = LinkConfig {
        latency_s: 0.5,
        jitter_s: 1.5,
        loss: 0.0,
        burst: Some(GilbertElliott {
            p_good_to_bad: 0.05,
            p_bad_to_good: 0.2,
            loss_good: 0.0,
            loss_bad: 1.0,
        }),
        range: Some(RangeModel {
            comms_range_m: 400.0,
            critical_range_m: 150.0,
        }),
    };

    /// `ideal`, `lossy`, or settings over the ideal link as `key=value` pairs separated by
    /// commas: `latency=0.5` (s), `jitter=1` (s), `loss=0.1`, `burst=0.05/0.2/0/1`
    /// (p_good_to_bad/p_bad_to_good/loss_good/loss_bad), `range=400/150`
    /// (comms_range_m/critical_range_m); `lossy,loss=0.3` starts from the preset.
    pub fn parse(spec: &str) -> Result<LinkConfig, String> {
        let mut c = LinkConfig::IDEAL;
        for (k, part) in spec.split(',').map(str::trim).filter(|p| !p.is_empty()).enumerate() {
            match part {
                "ideal" if k == 0 => continue,
                "lossy" if k == 0 => {
                    c = LinkConfig::LOSSY;
                    continue;
                }
                _ => {}
            }
            let (key, value) = part.split_once('=').ok_or_else(|| {
                format!("`{part}`: expected ideal, lossy or key=value (latency, jitter, loss, burst, range)")
            })?;
            let nums = |n: usize| -> Result<Vec<f64>, String> {
                let v: Result<Vec<f64>, _> = value.split('/').map(|x| x.trim().parse::<f64>()).collect();
                match v {
                    Ok(v) if v.len() == n => Ok(v),
                    _ => Err(format!("`{part}`: expected {n} number(s) separated by `/`")),
                }
            };
            match key.trim() {
                "latency" => c.latency_s = nums(1)?[0],
                "jitter" => c.jitter_s = nums(1)?[0],
                "loss" => c.loss = nums(1)?[0],
                "burst" => {
                    let v = nums(4)?;
                    c.burst = Some(GilbertElliott {
                        p_good_to_bad: v[0],
                        p_bad_to_good: v[1],
                        loss_good: v[2],
                        loss_bad: v[3],
                    });
                }
                "range" => {
                    let v = nums(2)?;
                    c.range = Some(RangeModel {
                        comms_range_m: v[0],
                        critical_range_m: v[1],
                    });
                }
                other => return Err(format!("`{other}`: expected latency, jitter, loss, burst or range")),
            }
        }
        c.validate()
            .map_err(|(name, value, expected)| format!("{name} = {value}: expected {expected}"))?;
        Ok(c)
    }

    /// Every setting in range, named otherwise.
    pub fn validate(&self) -> Result<(), (&'static str, f64, &'static str)> {
        let prob = |name, x: f64| {
            if (0.0..=1.0).contains(&x) {
                Ok(())
            } else {
                Err((name, x, "a probability in [0, 1]"))
            }
        };
        let nonneg = |name, x: f64| {
            if x.is_finite() && x >= 0.0 {
                Ok(())
            } else {
                Err((name, x, "a finite number ≥ 0"))
            }
        };
        nonneg("latency_s", self.latency_s)?;
        nonneg("jitter_s", self.jitter_s)?;
        prob("loss", self.loss)?;
        if let Some(b) = self.burst {
            prob("p_good_to_bad", b.p_good_to_bad)?;
            prob("p_bad_to_good", b.p_bad_to_good)?;
            prob("loss_good", b.loss_good)?;
            prob("loss_bad", b.loss_bad)?;
            if b.p_good_to_bad + b.p_bad_to_good <= 0.0 {
                return Err((
                    "p_bad_to_good",
                    b.p_bad_to_good,
                    "transition probabilities that are not both 0",
                ));
            }
        }
        if let Some(r) = self.range {
            nonneg("critical_range_m", r.critical_range_m)?;
            nonneg("comms_range_m", r.comms_range_m)?;
            if r.comms_range_m < r.critical_range_m {
                return Err(("comms_range_m", r.comms_range_m, "a range ≥ the critical range"));
            }
        }
        Ok(())
    }
}

/// Why a message was lost.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum DropCause {
    Loss,
    Burst,
    Range,
}

/// Upper edges of the delay histogram's bins (s); the last bin is everything beyond.
pub const DELAY_BINS_S: [f64; 7] = [0.0, 0.1, 0.5, 1.0, 2.0, 5.0, 10.0];

/// What a link saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema)]
pub struct LinkCounters {
    pub sent: u64,
    pub delivered: u64,
    pub dropped_loss: u64,
    pub dropped_burst: u64,
    pub dropped_range: u64,
    /// Delivered messages per delay bin: ≤ 0, ≤ 0.1, ≤ 0.5, ≤ 1, ≤ 2, ≤ 5, ≤ 10, > 10 s.
    pub delay_histogram: [u64; 8],
    /// The longest time (simulated ms) between two messages the medium heard on this link,
    /// lost or not. A drifter sends every fix period, so a longer silence is time its
    /// messages did not reach the medium at all: a real network's outage under a realtime
    /// run, or a process away.
    pub longest_silence_ms: u64,
}

impl LinkCounters {
    pub fn dropped(&self) -> u64 {
        self.dropped_loss + self.dropped_burst + self.dropped_range
    }
}

/// One directed link's state: its model, random stream, burst state and counters.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Link {
    pub config: LinkConfig,
    rng: ChaCha8Rng,
    bad: bool,
    pub counters: LinkCounters,
    last_heard_s: Option<f64>,
}

impl Link {
    pub fn new(config: LinkConfig, seed: u64) -> Self {
        Self {
            config,
            rng: ChaCha8Rng::seed_from_u64(seed),
            bad: false,
            counters: LinkCounters::default(),
            last_heard_s: None,
        }
    }

    /// The fate of one message sent at `sent_s` between endpoints `distance_m` apart: its
    /// delivery time, or why it was lost.
    pub fn transmit(&mut self, sent_s: f64, distance_m: f64) -> Result<f64, DropCause> {
        // Four draws, always, in this order.
        let (step, lose, range, jitter): (f64, f64, f64, f64) = (
            self.rng.random(),
            self.rng.random(),
            self.rng.random(),
            self.rng.random(),
        );
        self.counters.sent += 1;
        if let Some(last) = self.last_heard_s {
            let ms = ((sent_s - last).max(0.0) * 1000.0).round() as u64;
            self.counters.longest_silence_ms = self.counters.longest_silence_ms.max(ms);
        }
        self.last_heard_s = Some(sent_s);
        let c = self.config;
        let outcome = (|| {
            if let Some(r) = c.range {
                if distance_m > r.comms_range_m {
                    return Err(DropCause::Range);
                }
                if distance_m <= r.critical_range_m {
                    // Inside the critical range nothing is lost.
                    return Ok(());
                }
                let p = (distance_m - r.critical_range_m) / (r.comms_range_m - r.critical_range_m).max(1e-12);
                if range < p {
                    return Err(DropCause::Range);
                }
            }
            if let Some(b) = c.burst {
                self.bad = if self.bad {
                    step >= b.p_bad_to_good
                } else {
                    step < b.p_good_to_bad
                };
                let p = if self.bad { b.loss_bad } else { b.loss_good };
                if lose < p {
                    return Err(DropCause::Burst);
                }
                // Independent loss on top of the burst state: of what the chain lets
                // through, `loss` is lost (one draw: lost by either with p + (1 − p)·loss).
                if lose < p + (1.0 - p) * c.loss {
                    return Err(DropCause::Loss);
                }
                return Ok(());
            }
            if lose < c.loss {
                return Err(DropCause::Loss);
            }
            Ok(())
        })();
        match outcome {
            Ok(()) => {
                let delay = c.latency_s + jitter * c.jitter_s;
                self.counters.delivered += 1;
                let bin = DELAY_BINS_S
                    .iter()
                    .position(|&edge| delay <= edge)
                    .unwrap_or(DELAY_BINS_S.len());
                self.counters.delay_histogram[bin] += 1;
                Ok(sent_s + delay)
            }
            Err(cause) => {
                match cause {
                    DropCause::Loss => self.counters.dropped_loss += 1,
                    DropCause::Burst => self.counters.dropped_burst += 1,
                    DropCause::Range => self.counters.dropped_range += 1,
                }
                Err(cause)
            }
        }
    }
}

/// Where the planner runs, which sets the far end of every drifter's radio link.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum PlannerSite {
    /// On the ASV (the default): drifters talk to the ASV; ASV and planner share a wire.
    Asv,
    /// A shore station at this position (m, the run's frame): the ASV talks to it by radio
    /// too.
    Shore { x_m: f64, y_m: f64 },
}

/// Where a fleet plans.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema)]
pub enum Planning {
    /// One planner for the whole fleet (`planner`), at the planner site: on ASV 0 or
    /// ashore. The default: every vehicle plans on one model with every sample, and the
    /// vehicles cannot plan over each other's water.
    #[default]
    Fleet,
    /// A planner on board every ASV (`planner`, `planner/1`, …), each with its own model,
    /// fed by its ASV, the drifters it dropped and what the other planners share over the
    /// vehicle links (docs/fleet.md).
    OnBoard,
}

impl Planning {
    pub fn name(self) -> &'static str {
        match self {
            Planning::Fleet => "fleet",
            Planning::OnBoard => "on-board",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        [Planning::Fleet, Planning::OnBoard].into_iter().find(|p| p.name() == s)
    }
}

/// The communication settings of a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct CommsConfig {
    /// Every radio link's model between a drifter or the shore and a vehicle (drifter ↔
    /// planner; ASV ↔ planner when it is ashore).
    pub link: LinkConfig,
    /// The model of radio links between two vehicles (ASV ↔ a planner on another ASV,
    /// planner ↔ planner); None: the same as `link`.
    #[serde(default)]
    pub vehicle_link: Option<LinkConfig>,
    pub planner_site: PlannerSite,
    #[serde(default)]
    pub planning: Planning,
    /// How long a planner on board keeps planning around another vehicle's announced
    /// plan without hearing from its planner (s); after that it plans as if that vehicle
    /// were not there.
    #[serde(default = "default_silence_s")]
    pub silence_s: f64,
    /// Drifters re-send what the planner has not acknowledged; off, each sample is sent
    /// once and what the link loses stays lost.
    pub store_and_forward: bool,
    /// Samples a drifter's store holds; when full, the oldest unacknowledged gives way.
    pub store_capacity: usize,
    /// Samples per message, oldest first.
    pub max_batch: usize,
    /// How long the ASV waits for an answer from a planner ashore before reporting again
    /// (s).
    pub retry_s: f64,
}

fn default_silence_s() -> f64 {
    300.0
}

impl Default for CommsConfig {
    fn default() -> Self {
        Self {
            link: LinkConfig::IDEAL,
            vehicle_link: None,
            planner_site: PlannerSite::Asv,
            planning: Planning::Fleet,
            silence_s: default_silence_s(),
            store_and_forward: true,
            store_capacity: 100_000,
            max_batch: 256,
            retry_s: 30.0,
        }
    }
}

impl CommsConfig {
    /// The model of a link between two vehicles.
    pub fn vehicle_link(&self) -> LinkConfig {
        self.vehicle_link.unwrap_or(self.link)
    }

    /// Every setting in range, named otherwise.
    pub fn validate(&self) -> Result<(), (&'static str, String, &'static str)> {
        self.link.validate().map_err(|(n, v, e)| (n, v.to_string(), e))?;
        if let Some(l) = &self.vehicle_link {
            l.validate().map_err(|(n, v, e)| (n, v.to_string(), e))?;
        }
        if self.planning == Planning::OnBoard && self.planner_site != PlannerSite::Asv {
            return Err((
                "planning",
                "on-board with a shore planner".into(),
                "planners on board (no shore site) or one fleet planner ashore",
            ));
        }
        if !(self.silence_s.is_finite() && self.silence_s >= 1.0) {
            return Err(("silence_s", self.silence_s.to_string(), "a period ≥ 1 s"));
        }
        if let PlannerSite::Shore { x_m, y_m } = self.planner_site
            && !(x_m.is_finite() && y_m.is_finite())
        {
            return Err(("shore", format!("({x_m}, {y_m})"), "a finite position in m"));
        }
        if self.store_capacity == 0 || self.store_capacity > 10_000_000 {
            return Err((
                "store_capacity",
                self.store_capacity.to_string(),
                "1 to 10,000,000 samples",
            ));
        }
        if self.max_batch == 0 || self.max_batch > 100_000 {
            return Err((
                "max_batch",
                self.max_batch.to_string(),
                "1 to 100,000 samples per message",
            ));
        }
        if !(self.retry_s.is_finite() && self.retry_s >= 0.1) {
            return Err(("retry_s", self.retry_s.to_string(), "a period ≥ 0.1 s"));
        }
        Ok(())
    }
}

/// One directed link's counters at the end of a run.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct LinkReport {
    pub from: AgentId,
    pub to: AgentId,
    pub counters: LinkCounters,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn link_specs_parse_or_say_what_was_expected() {
        assert_eq!(LinkConfig::parse("ideal"), Ok(LinkConfig::IDEAL));
        assert_eq!(LinkConfig::parse("lossy"), Ok(LinkConfig::LOSSY));
        assert!((LinkConfig::LOSSY.burst.unwrap().mean_loss() - 0.2).abs() < 1e-12);
        let c = LinkConfig::parse("lossy, loss=0.1,range=800/300").unwrap();
        assert_eq!((c.loss, c.range.unwrap().comms_range_m, c.latency_s), (0.1, 800.0, 0.5));
        let c = LinkConfig::parse("latency=0.2,burst=0.1/0.5/0/0.9").unwrap();
        assert_eq!(c.burst.unwrap().loss_bad, 0.9);
        for (spec, want) in [
            ("fast", "expected ideal, lossy or key=value"),
            ("loss=2", "loss = 2: expected a probability"),
            (
                "range=100/300",
                "comms_range_m = 100: expected a range ≥ the critical range",
            ),
            ("burst=0.1/0.2", "expected 4 number(s)"),
            ("speed=3", "`speed`: expected latency"),
            ("latency=-1", "latency_s = -1: expected a finite number ≥ 0"),
        ] {
            let e = LinkConfig::parse(spec).unwrap_err();
            assert!(e.contains(want), "{spec}: {e}");
        }
    }

    #[test]
    fn an_ideal_link_delivers_everything_at_once() {
        let mut l = Link::new(LinkConfig::IDEAL, 1);
        for k in 0..100 {
            assert_eq!(l.transmit(k as f64, 1e6), Ok(k as f64));
        }
        assert_eq!(
            (l.counters.sent, l.counters.delivered, l.counters.delay_histogram[0]),
            (100, 100, 100)
        );
    }

    #[test]
    fn losses_latency_and_range_follow_the_model() {
        let cfg = LinkConfig {
            latency_s: 0.5,
            jitter_s: 1.0,
            loss: 0.2,
            ..LinkConfig::IDEAL
        };
        let mut l = Link::new(cfg, 7);
        let n = 20_000;
        let delays: Vec<f64> = (0..n)
            .filter_map(|_| l.transmit(10.0, 0.0).ok())
            .map(|t| t - 10.0)
            .collect();
        let lost = 1.0 - delays.len() as f64 / n as f64;
        assert!((lost - 0.2).abs() < 0.015, "{lost}");
        assert!(delays.iter().all(|&d| (0.5..=1.5).contains(&d)));
        let mean = delays.iter().sum::<f64>() / delays.len() as f64;
        assert!((mean - 1.0).abs() < 0.01, "{mean}");
        // Range: always inside the critical range, never beyond comms, half-way between.
        let cfg = LinkConfig {
            range: Some(RangeModel {
                comms_range_m: 100.0,
                critical_range_m: 30.0,
            }),
            loss: 0.5,
            ..LinkConfig::IDEAL
        };
        let mut l = Link::new(cfg, 3);
        assert!((0..1000).all(|_| l.transmit(0.0, 29.0).is_ok()));
        assert!((0..1000).all(|_| l.transmit(0.0, 101.0) == Err(DropCause::Range)));
        let got = (0..10_000).filter(|_| l.transmit(0.0, 65.0).is_ok()).count() as f64 / 1e4;
        // Half lost to range, then half of the rest to independent loss.
        assert!((got - 0.25).abs() < 0.02, "{got}");
    }

    #[test]
    fn bursts_cluster_losses_at_the_chains_rate() {
        let b = GilbertElliott {
            p_good_to_bad: 0.05,
            p_bad_to_good: 0.2,
            loss_good: 0.0,
            loss_bad: 1.0,
        };
        let mut l = Link::new(
            LinkConfig {
                burst: Some(b),
                ..LinkConfig::IDEAL
            },
            11,
        );
        let fates: Vec<bool> = (0..50_000).map(|_| l.transmit(0.0, 0.0).is_ok()).collect();
        let lost = fates.iter().filter(|&&ok| !ok).count() as f64 / fates.len() as f64;
        assert!((lost - b.mean_loss()).abs() < 0.01, "{lost} vs {}", b.mean_loss());
        // Mean burst length 1 / p_bad_to_good = 5.
        let (mut runs, mut run, mut total) = (0usize, 0usize, 0usize);
        for &ok in &fates {
            if !ok {
                run += 1;
            } else if run > 0 {
                runs += 1;
                total += run;
                run = 0;
            }
        }
        let mean_run = total as f64 / runs as f64;
        assert!((mean_run - 5.0).abs() < 0.3, "{mean_run}");
    }

    #[test]
    fn loss_with_bursts_is_independent_loss_on_top_of_the_chain() {
        let b = GilbertElliott {
            p_good_to_bad: 0.05,
            p_bad_to_good: 0.2,
            loss_good: 0.0,
            loss_bad: 1.0,
        };
        let cfg = LinkConfig::parse("burst=0.05/0.2/0/1,loss=0.3").unwrap();
        assert_eq!((cfg.burst, cfg.loss), (Some(b), 0.3));
        let mut l = Link::new(cfg, 11);
        let n = 100_000;
        for _ in 0..n {
            let _ = l.transmit(0.0, 0.0);
        }
        let c = l.counters;
        let (burst, loss) = (c.dropped_burst as f64 / n as f64, c.dropped_loss as f64 / n as f64);
        // The chain loses 20 %; of the 80 % it lets through, 30 % are lost: 24 %.
        assert!((burst - b.mean_loss()).abs() < 0.01, "{burst}");
        assert!((loss - (1.0 - b.mean_loss()) * 0.3).abs() < 0.01, "{loss}");
        // And `lossy,loss=0.3` (the documented form) does the same from the preset.
        assert_eq!(LinkConfig::parse("lossy,loss=0.3").unwrap().loss, 0.3);
    }

    #[test]
    fn a_links_fates_depend_only_on_how_many_messages_crossed_it() {
        let cfg = LinkConfig {
            loss: 0.3,
            jitter_s: 2.0,
            ..LinkConfig::IDEAL
        };
        let seed = crate::streams::Stream::Link {
            from: AgentId::Drifter(2),
            to: AgentId::Planner(0),
        }
        .seed(5);
        let (mut a, mut b) = (Link::new(cfg, seed), Link::new(cfg, seed));
        let fa: Vec<_> = (0..500).map(|k| a.transmit(k as f64, 10.0)).collect();
        let fb: Vec<_> = (0..500).map(|k| b.transmit(k as f64, 10.0)).collect();
        assert_eq!(fa, fb);
    }
}
