//! The deploy decision (SPEC §8): compare the adaptive path of B_n steps with, for each
//! proposal, a path of at most B_n steps through it plus the proposal's trajectory score.

use crate::proposals::Proposal;
use crate::routes::shortest_path;
use rayon::prelude::*;

use crate::{Cell, ValueIteration, VisitModel};

/// What the ASV does next.
#[derive(Debug, Clone, PartialEq)]
pub enum Decision {
    /// Drive `path` (ending at the proposal cell) and deploy a drifter there. The
    /// comparison path it beat comes along for the decision-state figure.
    Deploy {
        proposal: usize,
        path: Vec<Cell>,
        score: f64,
        comparison: Vec<Cell>,
        comparison_score: f64,
    },
    /// Drive the first F_n steps of the adaptive path. `comparison_score` is that of the
    /// B_n-step comparison path, or of the F_n steps when nothing was compared.
    Adapt {
        path: Vec<Cell>,
        comparison_score: f64,
        best_proposal_score: Option<f64>,
    },
}

/// A candidate path through a proposal: the shortest route to it (scored on R, each cell
/// entered changing R by `visit`), then value iteration for the steps left of `b_n`. None
/// if the proposal is unreachable within `b_n` steps.
pub fn path_through(
    vi: &ValueIteration,
    water: &[bool],
    at: Cell,
    proposal: &Proposal,
    b_n: usize,
    visit: &VisitModel<'_>,
) -> Option<(Vec<Cell>, usize, f64)> {
    let route = shortest_path(vi.grid(), water, at, proposal.cell)?;
    if route.len() > b_n {
        return None;
    }
    let mut vi = vi.clone();
    let mut visit = visit.clone();
    let mut score = 0.0;
    for &c in &route {
        score += vi.reward(c);
        visit.visit(&mut vi, c);
    }
    let to_proposal = route.len();
    let (rest, rest_score) = vi.plan_path(proposal.cell, b_n - to_proposal, &mut visit);
    let mut path = route;
    path.extend(rest);
    Some((path, to_proposal, score + rest_score + proposal.score))
}

/// Decides at cell `at` with values `vi` (solved for the current reward map), planning
/// every candidate path with `visit`. With `drifters_left == 0` or no proposals the ASV
/// adapts.
pub fn decide(
    vi: &ValueIteration,
    at: Cell,
    proposals: &[Proposal],
    b_n: usize,
    f_n: usize,
    drifters_left: usize,
    visit: &VisitModel<'_>,
) -> Decision {
    // With nothing to compare against, only the F_n steps to be driven are needed (a path
    // is planned greedily, so they are the first F_n of the B_n-step comparison path).
    if drifters_left == 0 || proposals.is_empty() {
        let (path, comparison_score) = vi.clone().plan_path(at, f_n.min(b_n), &mut visit.clone());
        return Decision::Adapt {
            path,
            comparison_score,
            best_proposal_score: None,
        };
    }
    // The comparison path and every candidate are planned independently: in parallel,
    // the best taken in the proposals' order (the first of equal scores, as in sequence).
    let grid = *vi.grid();
    let water: Vec<bool> = (0..grid.len()).map(|k| vi.is_open(grid.cell(k))).collect();
    let ((comparison, comparison_score), candidates) = rayon::join(
        || vi.clone().plan_path(at, b_n, &mut visit.clone()),
        || {
            proposals
                .par_iter()
                .map(|p| path_through(vi, &water, at, p, b_n, visit))
                .collect::<Vec<_>>()
        },
    );
    let mut best: Option<(usize, Vec<Cell>, f64)> = None;
    for (n, candidate) in candidates.into_iter().enumerate() {
        if let Some((path, to_proposal, score)) = candidate
            && best.as_ref().is_none_or(|b| score > b.2)
        {
            best = Some((n, path[..to_proposal].to_vec(), score));
        }
    }
    match best {
        Some((proposal, path, score)) if score > comparison_score => Decision::Deploy {
            proposal,
            path,
            score,
            comparison,
            comparison_score,
        },
        other => {
            let adaptive = if comparison.len() > f_n {
                comparison[..f_n].to_vec()
            } else {
                comparison
            };
            Decision::Adapt {
                path: adaptive,
                comparison_score,
                best_proposal_score: other.map(|b| b.2),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ViParams;
    use driftfleet_ocean::{Grid, Point};

    fn setup() -> (Grid, Vec<bool>, Vec<f64>) {
        let g = Grid::new(30, 20, 5.0, Point::default()).unwrap();
        (g, vec![true; g.len()], vec![0.5; g.len()])
    }

    fn proposal(cell: Cell, score: f64) -> Proposal {
        Proposal {
            cell,
            likelihood: 1.0,
            score,
            trajectory_cells: vec![],
        }
    }

    #[test]
    fn deploys_when_a_proposal_is_clearly_better() {
        let (g, water, r) = setup();
        let vi = ValueIteration::new(g, &water, &r, ViParams::default());
        let props = [proposal((20, 10), 5.0), proposal((25, 15), 500.0)];
        match decide(&vi, (0, 0), &props, 40, 15, 3, &VisitModel::Negate) {
            Decision::Deploy {
                proposal,
                path,
                score,
                comparison_score,
                ..
            } => {
                assert_eq!(proposal, 1);
                assert_eq!(path.last(), Some(&(25, 15)));
                assert!(score > comparison_score);
            }
            d => panic!("expected deploy, got {d:?}"),
        }
    }

    #[test]
    fn adapts_when_no_proposal_is_better_or_none_is_left() {
        let (g, water, _) = setup();
        // Rich water near the start, poor water far away: a detour to a proposal worth
        // nothing is clearly worse than the adaptive path, not merely equal to it.
        let r: Vec<f64> = (0..g.len()).map(|k| if g.cell(k).0 < 10 { 1.0 } else { 0.1 }).collect();
        let vi = ValueIteration::new(g, &water, &r, ViParams::default());
        let props = [proposal((25, 15), 0.0)];
        match decide(&vi, (0, 0), &props, 40, 15, 3, &VisitModel::Negate) {
            Decision::Adapt {
                path,
                comparison_score,
                best_proposal_score,
            } => {
                assert_eq!(path.len(), 15);
                let detour = best_proposal_score.expect("the proposal is reachable");
                assert!(comparison_score > detour + 10.0, "{comparison_score} vs {detour}");
            }
            d => panic!("expected adapt, got {d:?}"),
        }
        // A proposal worth the difference and a little more wins.
        let Decision::Adapt {
            comparison_score,
            best_proposal_score: Some(detour),
            ..
        } = decide(&vi, (0, 0), &props, 40, 15, 3, &VisitModel::Negate)
        else {
            unreachable!()
        };
        let worth = comparison_score - detour + 0.5;
        assert!(matches!(
            decide(
                &vi,
                (0, 0),
                &[proposal((25, 15), worth)],
                40,
                15,
                3,
                &VisitModel::Negate
            ),
            Decision::Deploy { .. }
        ));
        let props = [proposal((25, 15), 500.0)];
        assert!(matches!(
            decide(&vi, (0, 0), &props, 40, 15, 0, &VisitModel::Negate),
            Decision::Adapt { .. }
        ));
        // Out of reach within B_n steps.
        assert!(matches!(
            decide(&vi, (0, 0), &props, 10, 5, 3, &VisitModel::Negate),
            Decision::Adapt {
                best_proposal_score: None,
                ..
            }
        ));
    }

    #[test]
    fn an_exact_tie_keeps_sampling() {
        // Uniform reward: any 40 unvisited cells score the same, so a proposal worth 0 ties
        // with the adaptive path, and a tie does not justify a detour.
        let (g, water, r) = setup();
        let vi = ValueIteration::new(g, &water, &r, ViParams::default());
        match decide(&vi, (0, 0), &[proposal((25, 15), 0.0)], 40, 15, 3, &VisitModel::Negate) {
            Decision::Adapt {
                comparison_score,
                best_proposal_score,
                ..
            } => assert_eq!(Some(comparison_score), best_proposal_score),
            d => panic!("expected adapt on a tie, got {d:?}"),
        }
    }
}
