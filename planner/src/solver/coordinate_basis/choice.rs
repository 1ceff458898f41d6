//! How a coordinate basis is chosen: which J_E rows it carries, which variables are nonbasic,
//! and B's pattern.
//!
//! The rows: every row of J_E, unless no split of them gives a nonsingular B with |X| within
//! [`super::GROWTH_LIMIT`]. That happens when J_E is rank-deficient or nearly so (coincident contacts
//! in a double support: docs/decisions/055-coincident-contacts.md). Then the rows that lie within
//! a tolerance of the others' span are dropped ([`independent_rows`]), the tolerances of
//! [`DEPENDENCE_TOLERANCES`] tried in turn until the basis of the rows left is well conditioned,
//! and the caller holds the dropped rows otherwise (the reduced QP, elastic;
//! docs/decisions/057-dependent-equality-rows.md). The null space is then the carried rows',
//! of dimension n − (rows carried).
//!
//! The variables: Gaussian elimination with partial pivoting on the rows of an approximate basis
//! of the null space ([`choose_nonbasic`]).

use faer::dyn_stack::{MemBuffer, StackReq};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuSymbolicParams, NumericLu};
use faer::sparse::linalg::SupernodalThreshold;
use faer::sparse::SymbolicSparseColMat;
use faer::Par;
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{BasisError, CoordinateBasis, Destination, DROPPED};
use crate::solver::dependent_rows::{independent_rows, DEPENDENCE_TOLERANCES};
use crate::solver::nlp::Jacobian;
use crate::solver::nullspace::NullSpace;

/// Seed of the random directions a basis is first chosen from.
const DIRECTIONS_SEED: u64 = 1;

/// The split of a new basis: its nonbasic variables, J_E's pattern (every row) and where each
/// J_E row goes in B.
struct Split {
    nonbasic: Vec<usize>,
    pattern: Vec<(usize, usize)>,
    row_of: Vec<usize>,
}

/// n × r directions with entries uniform in [−1, 1), the same for the same (n, r): what a
/// first basis is projected from.
pub fn random_directions(n: usize, r: usize) -> DMatrix<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(DIRECTIONS_SEED);
    DMatrix::from_fn(n, r, |_, _| rng.random_range(-1.0..1.0))
}

/// Where a variable is: its column in B or in N.
#[derive(Clone, Copy, Debug)]
enum Place {
    Basic(usize),
    Nonbasic(usize),
}

impl CoordinateBasis {
    /// Chooses the rows to carry and the nonbasic variables (from the rough projection of
    /// `directions`, n × r, through the augmented matrix: [`NullSpace::rough_projection`]) and
    /// factors B, for J_E given by triplets over rows `0..m` (rows ≥ m are ignored).
    /// `directions`' projection onto the null space must have full rank (random directions do);
    /// when the rows carried give the null space another dimension than `directions`' width,
    /// [`random_directions`] of that width are projected instead.
    pub fn new(
        n: usize,
        m: usize,
        jacobian: &Jacobian,
        directions: &DMatrix<f64>,
    ) -> Result<Self, BasisError> {
        Self::choose(n, m, jacobian, directions, None)
    }

    /// [`CoordinateBasis::new`], trying the rows `previous` first (those of the basis being
    /// replaced, when it dropped some): a basis whose |X| grew is usually repaired by a new
    /// split of the same rows, and their null space keeps its dimension.
    ///
    /// The first [`CoordinateBasis::well_conditioned`] basis of: the rows `previous`, every row,
    /// the rows independent to the first of [`DEPENDENCE_TOLERANCES`], and, while no basis has
    /// factored at all, to the looser ones; else the first that factored. The looser
    /// tolerances drop rows that are 1e-5 to 1e-4 from the others' span, which the QP then has
    /// to mend through the null space at a cost of 1e4–1e5 per unit; they are worth it only
    /// where there would be no step at all.
    pub(super) fn choose(
        n: usize,
        m: usize,
        jacobian: &Jacobian,
        directions: &DMatrix<f64>,
        previous: Option<Vec<usize>>,
    ) -> Result<Self, BasisError> {
        let equalities: Vec<(usize, usize, f64)> =
            jacobian.triplets().filter(|t| t.0 < m).collect();
        let attempt = |carried: &[usize], tolerance: Option<f64>| {
            let r = n - carried.len();
            let random;
            let directions = if directions.ncols() == r {
                directions
            } else {
                random = random_directions(n, r);
                &random
            };
            Self::on_rows(n, m, jacobian, &equalities, carried, directions)
                .map(|cb| cb.dropped_at(tolerance))
        };
        let mut fallback = None;
        for carried in previous.into_iter().chain([(0..m).collect()]) {
            if let Some(basis) = Self::conditioned(attempt(&carried, None), &mut fallback) {
                return Ok(basis);
            }
        }
        for (k, &tolerance) in DEPENDENCE_TOLERANCES.iter().enumerate() {
            if k > 0 && matches!(fallback, Some(Ok(_))) {
                break;
            }
            let Ok(kept) = independent_rows(n, m, &equalities, tolerance) else {
                break;
            };
            if kept.iter().all(|&k| k) {
                continue;
            }
            let carried: Vec<usize> = (0..m).filter(|&i| kept[i]).collect();
            if let Some(basis) =
                Self::conditioned(attempt(&carried, Some(tolerance)), &mut fallback)
            {
                return Ok(basis);
            }
        }
        fallback.expect("every row was tried")
    }

    /// `basis` when it is well conditioned; otherwise it becomes `fallback` unless an earlier
    /// basis that factored already is.
    fn conditioned(
        basis: Result<Self, BasisError>,
        fallback: &mut Option<Result<Self, BasisError>>,
    ) -> Option<Self> {
        match basis {
            Ok(cb) if cb.well_conditioned() => Some(cb),
            basis => {
                if fallback.as_ref().is_none_or(|f| f.is_err()) {
                    *fallback = Some(basis);
                }
                None
            }
        }
    }

    /// The basis of the J_E rows `carried` (of `equalities`, J_E's m rows).
    fn on_rows(
        n: usize,
        m: usize,
        jacobian: &Jacobian,
        equalities: &[(usize, usize, f64)],
        carried: &[usize],
        directions: &DMatrix<f64>,
    ) -> Result<Self, BasisError> {
        let mut row_of = vec![DROPPED; m];
        for (c, &i) in carried.iter().enumerate() {
            row_of[i] = c;
        }
        let mapped: Vec<(usize, usize, f64)> = equalities
            .iter()
            .filter(|t| row_of[t.0] != DROPPED)
            .map(|&(i, j, v)| (row_of[i], j, v))
            .collect();
        let rows = carried.len();
        let rough = NullSpace::new(n, rows, &mapped)
            .map_err(|e| BasisError::Pattern(e.to_string()))?
            .rough_projection(directions);
        let split = Split {
            nonbasic: choose_nonbasic(&rough),
            pattern: equalities.iter().map(|&(i, j, _)| (i, j)).collect(),
            row_of,
        };
        Self::with_split(n, rows, jacobian, &mapped, split)
    }

    /// `carried`: the triplets of the rows the basis carries, numbered as B's rows `0..m`.
    fn with_split(
        n: usize,
        m: usize,
        jacobian: &Jacobian,
        carried: &[(usize, usize, f64)],
        split: Split,
    ) -> Result<Self, BasisError> {
        let Split {
            nonbasic,
            pattern,
            row_of,
        } = split;
        let mut is_nonbasic = vec![false; n];
        for &j in &nonbasic {
            is_nonbasic[j] = true;
        }
        let basic: Vec<usize> = (0..n).filter(|&j| !is_nonbasic[j]).collect();
        if basic.len() != m {
            return Err(BasisError::Singular(format!(
                "{} basic variables for {m} equality rows",
                basic.len()
            )));
        }
        let mut place = vec![Place::Basic(0); n];
        for (c, &j) in basic.iter().enumerate() {
            place[j] = Place::Basic(c);
        }
        for (c, &j) in nonbasic.iter().enumerate() {
            place[j] = Place::Nonbasic(c);
        }
        let (b_symbolic, destinations) = basic_pattern(m, carried, &place);
        let lu_symbolic = match m {
            0 => None,
            _ => Some(
                factorize_symbolic_lu(
                    b_symbolic.as_ref(),
                    LuSymbolicParams {
                        supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
                        ..Default::default()
                    },
                )
                .map_err(|e| BasisError::Pattern(format!("{e:?}")))?,
            ),
        };
        let r = nonbasic.len();
        let scratch = std::array::from_fn(|k| match &lu_symbolic {
            Some(lu) if k == 0 => {
                MemBuffer::new(lu.factorize_numeric_lu_scratch::<f64>(Par::Seq, Default::default()))
            }
            Some(lu) => MemBuffer::new(lu.solve_in_place_scratch::<f64>(r.div_ceil(2), Par::Seq)),
            None => MemBuffer::new(StackReq::EMPTY),
        });
        let mut this = CoordinateBasis {
            n,
            m,
            row_of,
            stale: false,
            tolerance: None,
            basic,
            nonbasic,
            pattern,
            destinations,
            b_values: vec![0.0; b_symbolic.row_idx().len()],
            b_symbolic,
            lu_symbolic,
            lu_numeric: NumericLu::new(),
            scratch,
            x: DMatrix::zeros(m, r),
            x_t: DMatrix::zeros(r, m),
            gram: DMatrix::<f64>::identity(r, r)
                .cholesky()
                .expect("the identity is positive definite"),
            growth: 0.0,
            condition: 0.0,
        };
        this.factor(jacobian, None)?;
        Ok(this)
    }
}

/// B's compressed-column pattern from J_E's triplets of basic columns, and each triplet's
/// destination (duplicates share a slot and add up).
fn basic_pattern(
    m: usize,
    jacobian: &[(usize, usize, f64)],
    place: &[Place],
) -> (SymbolicSparseColMat<usize>, Vec<Destination>) {
    // The triplets of each basic column, bucketed, then sorted by row within the column.
    let mut start = vec![0usize; m + 1];
    for &(_, j, _) in jacobian {
        if let Place::Basic(c) = place[j] {
            start[c + 1] += 1;
        }
    }
    for c in 0..m {
        start[c + 1] += start[c];
    }
    let mut next = start.clone();
    let mut bucket = vec![(0usize, 0usize); start[m]];
    for (t, &(i, j, _)) in jacobian.iter().enumerate() {
        if let Place::Basic(c) = place[j] {
            bucket[next[c]] = (i, t);
            next[c] += 1;
        }
    }
    let mut destinations = vec![Destination::B(0); jacobian.len()];
    let (mut col_ptr, mut row_idx) = (Vec::with_capacity(m + 1), Vec::new());
    col_ptr.push(0);
    for c in 0..m {
        let column = &mut bucket[start[c]..start[c + 1]];
        column.sort_unstable();
        for (k, &(i, t)) in column.iter().enumerate() {
            if k == 0 || column[k - 1].0 != i {
                row_idx.push(i);
            }
            destinations[t] = Destination::B(row_idx.len() - 1);
        }
        col_ptr.push(row_idx.len());
    }
    for (t, &(i, j, _)) in jacobian.iter().enumerate() {
        if let Place::Nonbasic(c) = place[j] {
            destinations[t] = Destination::N(c * m + i);
        }
    }
    let symbolic = SymbolicSparseColMat::new_checked(m, m, col_ptr, None, row_idx);
    (symbolic, destinations)
}

/// The nonbasic variables: the r pivot rows of the LU with partial pivoting of `z` (n × r, of
/// full rank), in pivot order.
pub fn choose_nonbasic(z: &DMatrix<f64>) -> Vec<usize> {
    let (n, r) = z.shape();
    let mut order = DMatrix::from_fn(n, 1, |i, _| i as f64);
    z.clone().lu().p().permute_rows(&mut order);
    order.iter().take(r).map(|&i| i as usize).collect()
}
