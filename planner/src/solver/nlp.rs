//! The sparse nonlinear program the SQP solves:
//!
//! min f(x)  subject to  g_E(x) = 0,  g_I(x) ≥ 0,  lo ≤ x ≤ hi,
//!
//! with g = [g_E; g_I]. The Jacobian pattern is fixed: the problem gives it once and then only
//! the values at each point, in the pattern's order (the solver builds its structure once); the
//! Hessian of the Lagrangian σ f + Σ w_i g_i comes as a sum of small dense symmetric blocks, each
//! over its own index set, which is how collocation problems are built (one block per point).

use std::sync::Arc;

use nalgebra::DMatrix;

/// ∂g/∂x at one point: the problem's triplet pattern (row, column), the same at every x and
/// shared by every point, beside the values in the pattern's order (duplicates add up).
#[derive(Clone, Debug)]
pub struct Jacobian {
    pattern: Arc<[(usize, usize)]>,
    values: Vec<f64>,
}

impl Jacobian {
    /// ∂g/∂x of `nlp` at x.
    pub fn at(nlp: &dyn Nlp, x: &[f64]) -> Jacobian {
        Jacobian::at_into(nlp, x, Vec::new())
    }
    /// ∂g/∂x of `nlp` at x, its values written into `storage` (a previous point's, from
    /// [`Jacobian::into_values`]; resized to the pattern).
    pub fn at_into(nlp: &dyn Nlp, x: &[f64], mut storage: Vec<f64>) -> Jacobian {
        let pattern = nlp.jacobian_pattern();
        storage.resize(pattern.len(), 0.0);
        nlp.jacobian_values(x, &mut storage);
        Jacobian {
            pattern,
            values: storage,
        }
    }
    /// The values' storage, for the next point's [`Jacobian::at_into`].
    pub fn into_values(self) -> Vec<f64> {
        self.values
    }
    /// A Jacobian given by its triplets (row, column, value).
    pub fn from_triplets(triplets: &[(usize, usize, f64)]) -> Jacobian {
        Jacobian {
            pattern: triplets.iter().map(|&(i, j, _)| (i, j)).collect(),
            values: triplets.iter().map(|t| t.2).collect(),
        }
    }
    pub fn pattern(&self) -> &[(usize, usize)] {
        &self.pattern
    }
    /// The triplets (row, column, value) in the pattern's order.
    pub fn triplets(&self) -> impl Iterator<Item = (usize, usize, f64)> + Clone + '_ {
        self.pattern
            .iter()
            .zip(&self.values)
            .map(|(&(i, j), &v)| (i, j, v))
    }
}

/// One dense symmetric block of a Hessian: `values` is |indices|×|indices|.
#[derive(Clone, Debug)]
pub struct HessianBlock {
    pub indices: Vec<usize>,
    pub values: DMatrix<f64>,
}

/// A problem for [`crate::solver::sqp::solve`] (`Sync`: the solver runs on rayon's threads).
pub trait Nlp: Sync {
    /// Number of variables.
    fn n(&self) -> usize;
    /// Number of equality rows g_E (the first rows of g).
    fn n_eq(&self) -> usize;
    /// Number of inequality rows g_I ≥ 0 (after the equalities).
    fn n_ineq(&self) -> usize;
    /// Variable bounds (±∞ where there is none).
    fn bounds(&self) -> (Vec<f64>, Vec<f64>);
    fn objective(&self, x: &[f64]) -> f64;
    /// ∇f (dim n) into `grad`.
    fn gradient(&self, x: &[f64], grad: &mut [f64]);
    /// g(x) = [g_E; g_I] into `g`.
    fn constraints(&self, x: &[f64], g: &mut [f64]);
    /// The pattern (row, column) of ∂g/∂x's triplets, the same at every x (duplicates add up):
    /// computed once by the problem, handed out as a shared copy.
    fn jacobian_pattern(&self) -> Arc<[(usize, usize)]>;
    /// The values of ∂g/∂x at x in the order of [`Nlp::jacobian_pattern`], into `values`
    /// (its length).
    fn jacobian_values(&self, x: &[f64], values: &mut [f64]);
    /// Blocks whose sum is ∇²(σ f + Σ_i w_i g_i) at x, leaving out the rows that have a
    /// quasi-Newton element (see [`Nlp::quasi_newton_elements`]).
    fn hessian(&self, x: &[f64], sigma: f64, w: &[f64], blocks: &mut Vec<HessianBlock>);
    /// For each row of g, the element whose curvature the solver approximates by damped BFGS
    /// (rows of one element share one dense block over their variables), or `None` when the
    /// row's curvature is in [`Nlp::hessian`] (or it is linear).
    fn quasi_newton_elements(&self) -> Vec<Option<usize>> {
        vec![None; self.n_eq() + self.n_ineq()]
    }
    /// Whether the quasi-Newton blocks include variable `j` (default: every variable the
    /// element's rows touch). A problem leaves out variables in which its rows are affine and
    /// whose cross-curvature it accepts to lose, to keep the QP sparse.
    fn quasi_newton_column(&self, _j: usize) -> bool {
        true
    }
}
