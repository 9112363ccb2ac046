//! Features of the robot's learning state `s = (px, py, psi, k)` for the learners'
//! value baselines.
//!
//! [`RobotFeatures`] gives, at reference index `k` (phase `phi = 2 pi (k mod K) / K`
//! along a lap of `K` samples) and with the tracking error `e = (along, cross,
//! heading)` of the state in the reference's frame,
//!
//! ```text
//!   chi(s) = (1, cos(j phi), sin(j phi) for j = 1..H, e_1, e_2, e_3, e_i e_j for i <= j),
//! ```
//!
//! `1 + 2 H + 9` features: the level of the cost-to-go, its variation along the lap
//! (the obstacles sit at fixed phases) and its dependence on the tracking error, to
//! second order.

use crate::Scenario;
use crate::scenario::ParameterTies;
use rl_lstdq::StateFeatures;
use wmr_sim::reference::FigureEight;

/// The harmonics of the phase in [`RobotFeatures`] by default.
pub const DEFAULT_HARMONICS: usize = 8;

/// The tracking error `(along, cross, heading)` of `s` in the reference's frame at
/// reference index `k` (heading wrapped to `[-pi, pi)`).
pub fn tracking_error(reference: &FigureEight, s: &[f64; 3], k: usize) -> [f64; 3] {
    let r = reference.state(k);
    let (sn, cs) = r[2].sin_cos();
    let (dx, dy) = (s[0] - r[0], s[1] - r[1]);
    let pi = std::f64::consts::PI;
    [
        cs * dx + sn * dy,
        -sn * dx + cs * dy,
        (s[2] - r[2] + pi).rem_euclid(2.0 * pi) - pi,
    ]
}

/// The baseline features of the module documentation.
#[derive(Debug, Clone)]
pub struct RobotFeatures {
    reference: FigureEight,
    lap_steps: usize,
    harmonics: usize,
    /// Only the constant (the level of the cost-to-go).
    constant_only: bool,
}

impl RobotFeatures {
    /// The features of the scenario's reference with `harmonics` harmonics of the phase.
    pub fn new(scenario: &Scenario, harmonics: usize) -> Self {
        Self {
            reference: scenario.figure_eight(),
            lap_steps: scenario.reference.lap_steps,
            harmonics,
            constant_only: false,
        }
    }

    /// The constant feature alone.
    pub fn offset(scenario: &Scenario) -> Self {
        Self {
            constant_only: true,
            ..Self::new(scenario, 0)
        }
    }
}

impl StateFeatures for RobotFeatures {
    fn num_features(&self) -> usize {
        if self.constant_only {
            1
        } else {
            1 + 2 * self.harmonics + 9
        }
    }

    fn features(&self, state: &[f64], out: &mut [f64]) {
        let k = state[3].max(0.0).round() as usize;
        out[0] = 1.0;
        if self.constant_only {
            return;
        }
        let phase =
            2.0 * std::f64::consts::PI * (k % self.lap_steps) as f64 / self.lap_steps as f64;
        let mut o = 1;
        for j in 1..=self.harmonics {
            let (sn, cs) = (j as f64 * phase).sin_cos();
            out[o] = cs;
            out[o + 1] = sn;
            o += 2;
        }
        let e = tracking_error(&self.reference, &[state[0], state[1], state[2]], k);
        for v in e {
            out[o] = v;
            o += 1;
        }
        for i in 0..3 {
            for j in i..3 {
                out[o] = e[i] * e[j];
                o += 1;
            }
        }
    }
}

/// The tie map of `ties` on the canonical layout (see `rl_lstdq::TiedParameters`):
/// reduced parameters keep the order of their first member.
pub fn tie_map(layout: &rnmpc_ocp::ocp::ThetaLayout, ties: ParameterTies) -> Vec<usize> {
    let p = layout.len();
    // The representative of each canonical entry, then numbered in order.
    let rep: Vec<usize> = (0..p)
        .map(|i| {
            if ties.symmetric_m && i < layout.dbar(0) {
                let (a, b) = (i / layout.nx, i % layout.nx);
                return a.min(b) * layout.nx + a.max(b);
            }
            if ties.shared_dbar && i >= layout.dbar(0) && i < layout.lambda() {
                return layout.dbar(0) + (i - layout.dbar(0)) % layout.nd;
            }
            if ties.shared_sigma && i >= layout.sigma(1) {
                return layout.sigma(1);
            }
            i
        })
        .collect();
    let mut index = vec![usize::MAX; p];
    let mut next = 0;
    let mut tie = vec![0; p];
    for i in 0..p {
        let r = rep[i];
        if index[r] == usize::MAX {
            index[r] = next;
            next += 1;
        }
        tie[i] = index[r];
    }
    tie
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tie_maps_of_the_robot() {
        let scenario = Scenario::paper().unwrap();
        let layout = crate::mpc::build_ocp(&scenario, rnmpc_ocp::ocp::Scheme::Robust)
            .unwrap()
            .layout()
            .theta;
        let none = tie_map(&layout, ParameterTies::default());
        assert_eq!(none, (0..75).collect::<Vec<_>>());
        let all = tie_map(
            &layout,
            ParameterTies {
                symmetric_m: true,
                shared_dbar: true,
                shared_sigma: true,
            },
        );
        // M: 6 reduced (M_ab = M_ba), dbar: 3, Lambda: 6, sigma: 1.
        assert_eq!(all.iter().max(), Some(&15));
        assert_eq!(&all[0..9], &[0, 1, 2, 1, 3, 4, 2, 4, 5]);
        for k in 0..15 {
            assert_eq!(&all[9 + 3 * k..12 + 3 * k], &[6, 7, 8]);
            assert_eq!(all[60 + k], 15);
        }
        assert_eq!(&all[54..60], &[9, 10, 11, 12, 13, 14]);
    }

    #[test]
    fn features_of_a_state_on_the_reference() {
        let scenario = Scenario::paper().unwrap();
        let f = RobotFeatures::new(&scenario, 2);
        assert_eq!(f.num_features(), 1 + 4 + 9);
        let r = scenario.figure_eight().state(80);
        let mut out = vec![0.0; f.num_features()];
        f.features(&[r[0], r[1], r[2], 80.0], &mut out);
        // A quarter lap: phase pi / 2.
        let want = [1.0, 0.0, 1.0, -1.0, 0.0];
        for (o, w) in out.iter().zip(want) {
            assert!((o - w).abs() < 1e-12, "{out:?}");
        }
        assert!(
            out[5..].iter().all(|e| e.abs() < 1e-12),
            "no tracking error: {out:?}"
        );
        // 0.1 m to the left of the reference's heading.
        let (sn, cs) = r[2].sin_cos();
        f.features(&[r[0] - 0.1 * sn, r[1] + 0.1 * cs, r[2], 80.0], &mut out);
        assert!(out[5].abs() < 1e-12 && (out[6] - 0.1).abs() < 1e-12);
        assert!((out[5 + 3 + 3] - 0.01).abs() < 1e-12, "cross^2: {out:?}");
    }
}
