//! Every random stream of a mission, by name and index: the one table a random choice's
//! seed comes from, so that no two streams can coincide and adding an agent cannot shift
//! another's stream.
//!
//! A stream's seed is SplitMix64 ([`particle_seed`]) of the run's seed and the stream's
//! code: a kind tag in the top byte and the indices below it, each agent in 26 bits (its
//! kind in two, its index in 24). SplitMix64 is a bijection of its input for a fixed run
//! seed, so distinct codes give distinct seeds; indices stay below [`MAX_INDEX`], which
//! `MissionConfig::validate` keeps every fleet within (at most `MAX_DRIFTERS` drifters).

use driftfleet_ocean::drifter::particle_seed;
use driftfleet_wire::AgentId;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Indices (drifter or ASV numbers) a stream can tell apart.
pub const MAX_INDEX: u32 = 1 << 24;

/// One random stream of a run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stream {
    /// Planner k's: proposals and random deployments.
    Planner(u32),
    /// Drifter `k`'s true body: its random walk (horizontal diffusion).
    Body(u32),
    /// Drifter `k`'s GPS noise.
    Gps(u32),
    /// ASV `k`'s current sensor noise.
    Sensor(u32),
    /// The radio link from one agent to another (its losses, bursts and jitter).
    Link { from: AgentId, to: AgentId },
}

impl Stream {
    /// This stream's seed in a run seeded `run_seed`.
    pub fn seed(self, run_seed: u64) -> u64 {
        particle_seed(run_seed, self.code())
    }

    /// This stream's generator in a run seeded `run_seed`.
    pub fn rng(self, run_seed: u64) -> ChaCha8Rng {
        ChaCha8Rng::seed_from_u64(self.seed(run_seed))
    }

    /// The stream's code: distinct for distinct streams whose indices are below
    /// [`MAX_INDEX`].
    fn code(self) -> u64 {
        let index = |k: u32| {
            debug_assert!(k < MAX_INDEX, "stream index {k} beyond {MAX_INDEX}");
            u64::from(k % MAX_INDEX)
        };
        let agent = |a: AgentId| -> u64 {
            match a {
                AgentId::Driver => 0,
                AgentId::Env => 1,
                // Planner 0 keeps the code of the one planner a run used to have.
                AgentId::Planner(0) => 2,
                AgentId::Planner(k) => 3 << 24 | index(k),
                AgentId::Asv(k) => 1 << 24 | index(k),
                AgentId::Drifter(k) => 2 << 24 | index(k),
            }
        };
        let (tag, rest): (u64, u64) = match self {
            // Planner 0 keeps the code of the one planner a run used to have.
            Stream::Planner(k) => (1, index(k)),
            Stream::Body(k) => (2, index(k)),
            Stream::Gps(k) => (3, index(k)),
            Stream::Sensor(k) => (4, index(k)),
            Stream::Link { from, to } => (5, agent(from) << 26 | agent(to)),
        };
        tag << 56 | rest
    }
}

#[cfg(test)]
mod tests {
    use std::collections::HashSet;

    use super::*;
    use crate::MAX_DRIFTERS;

    #[test]
    fn no_two_streams_coincide_up_to_the_largest_fleet() {
        // The largest fleet the settings allow (MAX_DRIFTERS drifters), and ASVs to spare.
        let drifters = MAX_DRIFTERS as u32;
        let asvs = 16u32;
        let mut streams: Vec<Stream> = (0..asvs).map(Stream::Planner).collect();
        streams.extend((0..drifters).flat_map(|k| [Stream::Body(k), Stream::Gps(k)]));
        streams.extend((0..asvs).map(Stream::Sensor));
        let mut agents = vec![AgentId::Driver, AgentId::Env];
        agents.extend((0..asvs).map(AgentId::Planner));
        agents.extend((0..asvs).map(AgentId::Asv));
        let fixed = agents.len();
        agents.extend((0..drifters).map(AgentId::Drifter));
        // Every link that has an end other than a drifter, both ways, and drifter pairs
        // around the index boundaries.
        for &a in &agents[..fixed] {
            for &b in &agents {
                streams.push(Stream::Link { from: a, to: b });
                streams.push(Stream::Link { from: b, to: a });
            }
        }
        for (a, b) in [(0, 1), (1, 0), (0, drifters - 1), (drifters - 1, 0)] {
            streams.push(Stream::Link {
                from: AgentId::Drifter(a),
                to: AgentId::Drifter(b),
            });
        }
        let unique: HashSet<Stream> = streams.iter().copied().collect();
        for run_seed in [0, 1, 7, u64::MAX] {
            let seeds: HashSet<u64> = unique.iter().map(|s| s.seed(run_seed)).collect();
            assert_eq!(seeds.len(), unique.len(), "run seed {run_seed}");
        }
    }

    #[test]
    fn a_stream_depends_on_its_name_its_index_and_the_run_seed() {
        assert_eq!(Stream::Body(3).seed(5), Stream::Body(3).seed(5));
        assert_ne!(Stream::Body(3).seed(5), Stream::Body(3).seed(6));
        assert_ne!(Stream::Body(3).seed(5), Stream::Gps(3).seed(5));
        // The old hand-made offsets had drifter 1000's body on drifter 0's GPS stream.
        assert_ne!(Stream::Body(1000).seed(5), Stream::Gps(0).seed(5));
        let (d, p) = (AgentId::Drifter(2), AgentId::Planner(0));
        assert_ne!(
            Stream::Link { from: d, to: p }.seed(5),
            Stream::Link { from: p, to: d }.seed(5)
        );
    }
}
