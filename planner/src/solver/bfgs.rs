//! Partitioned damped BFGS: one dense approximation per element of the Lagrangian's
//! constraint part (Griewank–Toint partial separability). Each block stays PSD (Powell damping),
//! and the sum keeps the problem's sparsity, which clarabel needs as an explicit matrix. The
//! damped update ([`damped_update`]) and the eigenvalue clipping ([`clip_eigenvalues`]) are also
//! the reduced space's. Hand-written rather than a library's: the blocks live inside the
//! problem's sparsity pattern (clarabel needs H as an explicit sparse matrix) and the reduced
//! space updates a dense r × r matrix in place; the update is the O(r²) textbook formula, which
//! nalgebra's products already run (`benches/plan.rs` times the solves that use it).

use std::collections::BTreeSet;

use nalgebra::{DMatrix, DVector};

use crate::solver::nlp::{HessianBlock, Jacobian};

/// The quasi-Newton state of every element.
#[derive(Clone, Debug)]
pub struct PartitionedBfgs {
    /// Each element's variables (sorted).
    vars: Vec<Vec<usize>>,
    /// B_e, or None before the first update.
    blocks: Vec<Option<DMatrix<f64>>>,
}

impl PartitionedBfgs {
    /// Builds the elements from the row → element map and the Jacobian pattern.
    pub fn new(
        elements: &[Option<usize>],
        jacobian: &Jacobian,
        column: impl Fn(usize) -> bool,
    ) -> Self {
        let count = elements.iter().flatten().map(|e| e + 1).max().unwrap_or(0);
        let mut vars: Vec<BTreeSet<usize>> = vec![BTreeSet::new(); count];
        for &(r, c) in jacobian.pattern() {
            if let Some(e) = elements[r] {
                if column(c) {
                    vars[e].insert(c);
                }
            }
        }
        PartitionedBfgs {
            vars: vars.into_iter().map(|s| s.into_iter().collect()).collect(),
            blocks: vec![None; count],
        }
    }

    /// Updates every element with the step s = x⁺ − x and the change of its Lagrangian
    /// gradient Σ_{i∈e} w_i (∇g_i(x⁺) − ∇g_i(x)), with the new multipliers w for both.
    pub fn update(
        &mut self,
        step: &[f64],
        w: &[f64],
        jac_old: &Jacobian,
        jac_new: &Jacobian,
        elements: &[Option<usize>],
    ) {
        let mut y: Vec<DVector<f64>> = self.vars.iter().map(|v| DVector::zeros(v.len())).collect();
        let position = |e: usize, c: usize, vars: &Vec<Vec<usize>>| vars[e].binary_search(&c).ok();
        for (jac, sign) in [(jac_new, 1.0), (jac_old, -1.0)] {
            for (r, c, v) in jac.triplets() {
                if let Some(e) = elements[r] {
                    if let Some(k) = position(e, c, &self.vars) {
                        y[e][k] += sign * w[r] * v;
                    }
                }
            }
        }
        for ((vars, block), ye) in self.vars.iter().zip(&mut self.blocks).zip(&y) {
            let s = DVector::from_iterator(vars.len(), vars.iter().map(|&j| step[j]));
            let ss = s.dot(&s);
            // A negligible step carries no curvature information, only rounding.
            if ss < 1e-16 {
                continue;
            }
            let b = block.get_or_insert_with(|| {
                let scale = (ye.norm() / ss.sqrt()).max(1e-6);
                DMatrix::identity(s.len(), s.len()) * scale
            });
            damped_update(b, &s, ye);
        }
    }

    /// The current approximations as Hessian blocks.
    pub fn blocks(&self, out: &mut Vec<HessianBlock>) {
        for (b, vars) in self.blocks.iter().zip(&self.vars) {
            if let Some(b) = b {
                out.push(HessianBlock {
                    indices: vars.clone(),
                    values: b.clone(),
                });
            }
        }
    }

    /// Number of elements.
    pub fn len(&self) -> usize {
        self.blocks.len()
    }

    pub fn is_empty(&self) -> bool {
        self.blocks.is_empty()
    }
}

/// Powell-damped BFGS update of B with the pair (s, y) (Nocedal & Wright, Procedure 18.2):
/// y is replaced by r = θ y + (1 − θ) B s with θ < 1 where sᵀy < 0.2 sᵀBs, so that sᵀr > 0 and
/// B stays positive definite. A step with sᵀBs ≈ 0 (or NaN) carries no information: no update.
pub fn damped_update(b: &mut DMatrix<f64>, s: &DVector<f64>, y: &DVector<f64>) {
    let bs = &*b * s;
    let sbs = s.dot(&bs);
    if sbs.is_nan() || sbs <= 1e-300 {
        return;
    }
    let sy = s.dot(y);
    let theta = if sy >= 0.2 * sbs {
        1.0
    } else {
        0.8 * sbs / (sbs - sy)
    };
    let r = y * theta + &bs * (1.0 - theta);
    let sr = s.dot(&r);
    // sᵀr ≥ 0.2 sᵀBs > 0 by the damping; NaN fails this test too.
    if sr.is_nan() || sr <= 0.0 {
        return;
    }
    *b -= &bs * bs.transpose() / sbs;
    *b += &r * r.transpose() / sr;
}

/// V diag(max(λ, floor)) Vᵀ for the symmetric h = V diag(λ) Vᵀ: the nearest matrix (Frobenius)
/// whose eigenvalues are at least the floor, how an indefinite Hessian is made convex. The
/// floor is `floor(max |λ|)`.
pub fn clip_eigenvalues(h: DMatrix<f64>, floor: impl Fn(f64) -> f64) -> DMatrix<f64> {
    if h.nrows() == 0 {
        return h;
    }
    let eig = h.symmetric_eigen();
    let floor = floor(eig.eigenvalues.iter().fold(0.0f64, |m, v| m.max(v.abs())));
    let clipped = eig.eigenvalues.map(|l| l.max(floor));
    &eig.eigenvectors * DMatrix::from_diagonal(&clipped) * eig.eigenvectors.transpose()
}
