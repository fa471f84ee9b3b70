//! The settings digest every process of a run must share: a fingerprint of the mission's
//! settings, serialised (JSON, every field by name, floats exactly), and of the truth's
//! grid, water mask and currents. The clock puts it in every order; an agent built from
//! other settings refuses to take part, naming both digests.

use driftfleet_mission::MissionConfig;
use driftfleet_ocean::FlowField;

/// FNV-1a: stable across processes and builds, unlike std's hasher.
struct Fnv(u64);

impl Fnv {
    fn eat(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= b as u64;
            self.0 = self.0.wrapping_mul(0x0100_0000_01b3);
        }
    }
}

/// The fingerprint of everything that must agree across processes.
pub fn digest(cfg: &MissionConfig, truth: &FlowField) -> u64 {
    let mut h = Fnv(0xcbf2_9ce4_8422_2325);
    // A config is plain numbers, flags and names: it always serialises (no maps).
    h.eat(&serde_json::to_vec(cfg).unwrap_or_default());
    let g = truth.grid();
    for x in [g.cols as f64, g.rows as f64, g.cell_size_m, g.origin.x_m, g.origin.y_m] {
        h.eat(&x.to_le_bytes());
    }
    for &w in truth.water() {
        h.eat(&[w as u8]);
    }
    for (u, v) in truth.u_mps().iter().zip(truth.v_mps()) {
        h.eat(&u.to_le_bytes());
        h.eat(&v.to_le_bytes());
    }
    h.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use driftfleet_mission::Strategy;
    use driftfleet_ocean::embedded;

    fn config() -> MissionConfig {
        let truth = embedded::norkyst(0).unwrap();
        let mut cfg = MissionConfig::paper(Strategy::AdaptiveDrifters, truth.grid().cell_size_m);
        cfg.frame = Some(driftfleet_ocean::GeoFrame {
            origin_lat_deg: 60.4,
            origin_lon_deg: 5.3,
            rotation_deg: 0.0,
        });
        cfg.sample_window_s = Some(5.0);
        cfg
    }

    /// Every leaf of a JSON value, as a path of keys and indices.
    fn leaves(v: &serde_json::Value, at: Vec<String>, out: &mut Vec<Vec<String>>) {
        match v {
            serde_json::Value::Object(m) => {
                for (k, x) in m {
                    let mut p = at.clone();
                    p.push(k.clone());
                    leaves(x, p, out);
                }
            }
            serde_json::Value::Array(a) => {
                for (k, x) in a.iter().enumerate() {
                    let mut p = at.clone();
                    p.push(k.to_string());
                    leaves(x, p, out);
                }
            }
            _ => out.push(at),
        }
    }

    fn at_mut<'a>(v: &'a mut serde_json::Value, path: &[String]) -> &'a mut serde_json::Value {
        path.iter().fold(v, |v, k| match v {
            serde_json::Value::Array(a) => &mut a[k.parse::<usize>().unwrap()],
            other => &mut other[k.as_str()],
        })
    }

    #[test]
    fn processes_built_from_the_same_settings_agree() {
        let truth = embedded::norkyst(0).unwrap();
        // Two processes: each builds its config and its truth from the same scenario.
        assert_eq!(
            digest(&config(), &truth),
            digest(&config(), &embedded::norkyst(0).unwrap())
        );
        assert_ne!(
            digest(&config(), &truth),
            digest(&config(), &embedded::norkyst(1).unwrap())
        );
    }

    #[test]
    fn changing_any_setting_changes_the_digest() {
        let truth = embedded::norkyst(0).unwrap();
        let cfg = config();
        let base = digest(&cfg, &truth);
        let json = serde_json::to_value(&cfg).unwrap();
        let mut paths = Vec::new();
        leaves(&json, Vec::new(), &mut paths);
        assert!(paths.len() > 40, "{} settings", paths.len());
        let mut changed = 0;
        for p in &paths {
            let mut v = json.clone();
            let leaf = at_mut(&mut v, p);
            *leaf = match leaf.clone() {
                serde_json::Value::Bool(b) => serde_json::Value::Bool(!b),
                serde_json::Value::Number(n) if n.is_u64() => (n.as_u64().unwrap() + 1).into(),
                serde_json::Value::Number(n) => (n.as_f64().unwrap() * 1.5 + 0.25).into(),
                // Enum variants by name: their own test below.
                _ => continue,
            };
            let Ok(other) = serde_json::from_value::<MissionConfig>(v) else {
                panic!("{p:?}: the changed settings do not read back")
            };
            assert_ne!(
                digest(&other, &truth),
                base,
                "changing {p:?} leaves the digest as it was"
            );
            changed += 1;
        }
        assert!(changed > 40, "{changed} settings changed");
        let mut other = cfg.clone();
        other.strategy = Strategy::Lawnmower { lane_spacing_cells: 10 };
        assert_ne!(digest(&other, &truth), base);
        let mut other = cfg.clone();
        other.planner = driftfleet_mission::LookAhead::Paper;
        assert_ne!(digest(&other, &truth), base);
        let mut other = cfg;
        other.gp.kernel.family = driftfleet_estimate::Family::Matern32;
        assert_ne!(digest(&other, &truth), base);
    }
}
