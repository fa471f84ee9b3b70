//! What the runtime's tests share: a short mission on the first embedded field.

use std::sync::Arc;

use driftfleet_mission::{MissionConfig, Strategy};
use driftfleet_ocean::{FlowField, embedded};

/// The paper's adaptive mission with drifters on NorKyst field 0, cut to `asv_min`
/// minutes of ASV time and `drifters` drifters living `life_min` minutes each.
pub fn short_mission(asv_min: f64, life_min: f64, drifters: usize) -> (Arc<FlowField>, MissionConfig) {
    let truth = Arc::new(embedded::norkyst(0).unwrap());
    let mut cfg = MissionConfig::paper(Strategy::AdaptiveDrifters, truth.grid().cell_size_m);
    cfg.asv_time_s = asv_min * 60.0;
    cfg.drifter_life_s = life_min * 60.0;
    cfg.proposals.horizon_s = cfg.drifter_life_s;
    cfg.drifters = drifters;
    (truth, cfg)
}
