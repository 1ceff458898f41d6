//! The decision-vector index map of the gait problem.
//!
//! x = [ for each domain d in FA, UA, OA:
//!         for each collocation point p = 0..2N (nodes even, Hermite–Simpson midpoints odd):
//!           z = [q (9), q̇ (9), q̈ (9), u (6), λ (n_h,d: the domain's held rows, SPEC §3
//!           order)], laid out as the model's derivatives lay out one point ([`point`]), λ cut
//!           to the domain's n_h rows
//!         α_d (rows_d × (M+1), row-major: output i, coefficient k), θ_d⁺, θ_d⁻, T_d
//!       L, δF_heel (4: st toe x, z, sw heel x, z), δF_toe (3: sw heel x, z, sw toe z) ]
//!
//! FA and OA have N intervals, UA [`UA_REFINEMENT`] N.

use std::ops::Range;

use gaitlab_sim::control::outputs::{output_kinds, tracks_global_position};
pub use gaitlab_sim::model::derivatives::point;
use gaitlab_sim::Domain;

/// Where one domain's variables are.
#[derive(Clone, Debug)]
pub struct DomainLayout {
    pub domain: Domain,
    /// Held contact rows n_h.
    pub n_rows: usize,
    /// Offset of each point's block (stride `point::LAMBDA.start` + n_h).
    pub points: Vec<usize>,
    /// Offset of α, its number of rows (phase-based outputs) and of coefficients per row.
    pub alpha: usize,
    pub alpha_rows: usize,
    pub alpha_len: usize,
    pub theta_plus: usize,
    pub theta_minus: usize,
    pub duration: usize,
    /// Hermite–Simpson intervals N_d of the domain: 2 N_d + 1 points.
    pub intervals: usize,
}

impl DomainLayout {
    /// Index of α_{i,k}.
    pub fn alpha_index(&self, row: usize, k: usize) -> usize {
        self.alpha + row * self.alpha_len + k
    }
    /// Index of q (i = 0..9) at point p; likewise the other parts.
    pub fn q(&self, p: usize, i: usize) -> usize {
        self.points[p] + point::Q.start + i
    }
    pub fn dq(&self, p: usize, i: usize) -> usize {
        self.points[p] + point::DQ.start + i
    }
    pub fn ddq(&self, p: usize, i: usize) -> usize {
        self.points[p] + point::DDQ.start + i
    }
    pub fn u(&self, p: usize, i: usize) -> usize {
        self.points[p] + point::U.start + i
    }
    pub fn lambda(&self, p: usize, i: usize) -> usize {
        self.points[p] + point::LAMBDA.start + i
    }
    /// The indices of `part` (one of [`point`]'s ranges but λ) of point p's block.
    pub fn part(&self, p: usize, part: Range<usize>) -> Range<usize> {
        self.points[p] + part.start..self.points[p] + part.end
    }
    /// The indices of λ at point p (the domain's n_h held rows).
    pub fn lambdas(&self, p: usize) -> Range<usize> {
        self.lambda(p, 0)..self.lambda(p, self.n_rows)
    }
    /// Variables per point: q, q̇, q̈, u and the domain's n_h multipliers.
    pub fn point_width(&self) -> usize {
        point::LAMBDA.start + self.n_rows
    }
    pub fn last(&self) -> usize {
        self.points.len() - 1
    }
}

/// How many times the layout's interval count UA gets. FA and OA need no integration (their
/// outputs and held rows fix (q, q̇, q̈) at every point), so the plan's only discretization error
/// is UA's Hermite–Simpson integration of the zero dynamics, which the walk inherits: with 10
/// intervals in UA, P1's walked heel strike came 2.4e-5 s late with ẋ_b 4e-4 m/s off the plan,
/// and OA's blend then moved the torques up to 10 N·m from the planned ones
/// (docs/decisions/036-ua-refinement.md).
pub const UA_REFINEMENT: usize = 2;

/// The whole index map.
#[derive(Clone, Debug)]
pub struct Layout {
    /// Intervals of FA and OA (UA has [`UA_REFINEMENT`] times as many).
    pub intervals: usize,
    pub order: usize,
    pub domains: Vec<DomainLayout>,
    pub step_length: usize,
    pub impulse_heel: usize,
    /// The toe strike's impulses (sw heel x, z; sw toe z), N·s.
    pub impulse_toe: usize,
    pub n: usize,
}

impl Layout {
    /// The layout for `intervals` Hermite–Simpson intervals in FA and OA, [`UA_REFINEMENT`]
    /// times as many in UA, and Bézier order `order`.
    pub fn new(intervals: usize, order: usize) -> Layout {
        let mut next = 0;
        let mut domains = Vec::new();
        for domain in Domain::ALL {
            let n_rows = domain.n_rows();
            let n_d = match domain {
                Domain::UA => UA_REFINEMENT * intervals,
                _ => intervals,
            };
            let points = (0..=2 * n_d)
                .map(|_| {
                    let at = next;
                    next += point::LAMBDA.start + n_rows;
                    at
                })
                .collect();
            let alpha_rows = output_kinds(domain).len() - tracks_global_position(domain) as usize;
            let alpha = next;
            next += alpha_rows * (order + 1);
            domains.push(DomainLayout {
                domain,
                n_rows,
                points,
                alpha,
                alpha_rows,
                alpha_len: order + 1,
                theta_plus: next,
                theta_minus: next + 1,
                duration: next + 2,
                intervals: n_d,
            });
            next += 3;
        }
        let step_length = next;
        let impulse_heel = next + 1;
        let impulse_toe = next + 5;
        Layout {
            intervals,
            order,
            domains,
            step_length,
            impulse_heel,
            impulse_toe,
            n: next + 8,
        }
    }

    pub fn domain(&self, d: Domain) -> &DomainLayout {
        &self.domains[d as usize]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_index_is_used_once() {
        let l = Layout::new(3, 4);
        let mut seen = vec![0u32; l.n];
        for d in &l.domains {
            for p in 0..d.points.len() {
                for i in 0..d.point_width() {
                    seen[d.points[p] + i] += 1;
                }
            }
            for r in 0..d.alpha_rows {
                for k in 0..=l.order {
                    seen[d.alpha_index(r, k)] += 1;
                }
            }
            for i in [d.theta_plus, d.theta_minus, d.duration] {
                seen[i] += 1;
            }
        }
        seen[l.step_length] += 1;
        for i in 0..4 {
            seen[l.impulse_heel + i] += 1;
        }
        for i in 0..3 {
            seen[l.impulse_toe + i] += 1;
        }
        assert!(seen.iter().all(|&c| c == 1));
        assert_eq!(l.domain(Domain::FA).points.len(), 7);
        assert_eq!(l.domain(Domain::UA).points.len(), 2 * 3 * UA_REFINEMENT + 1);
        assert_eq!(l.domain(Domain::UA).alpha_rows, 6);
        assert_eq!(l.domain(Domain::OA).alpha_rows, 4);
    }
}
