//! What each constraint row is, in the user's terms: its block, the collocation point or the
//! condition it belongs to, and for a point's virtual constraints and dynamics which output or
//! equation. An unconverged plan names its most violated rows this way, so that a stall says
//! which requirement the solver could not meet and by how much, and its toe strike (landing
//! speed and k(q⁻)) says whether the stall is the grazing branch of k ż⁻ = 0.

use gaitlab_sim::control::outputs::output_names;
use gaitlab_sim::model::reset::toe_strike_response;
use gaitlab_sim::topology::Axis;

use super::*;

/// A plan's toe strike ([`GaitProblem::toe_strike`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ToeStrike {
    /// −ż⁻ of the swing toe (m/s).
    pub landing_speed: f64,
    /// k(q⁻): Δẋ_b per m/s of landing speed ((m/s)/(m/s)).
    pub k: f64,
}

impl ToeStrike {
    /// Whether the strike is held on the grazing branch of k ż⁻ = 0: the toe lands slower than
    /// v_td (m/s) by more than `tolerance`, and landing at v_td would change ẋ_b by more than
    /// `tolerance` (the invariance rows' feasibility tolerance, m/s).
    pub fn grazing_branch(&self, touchdown_speed: f64, tolerance: f64) -> bool {
        self.landing_speed < touchdown_speed - tolerance
            && (self.k * touchdown_speed).abs() > tolerance
    }
}

/// Where a run of constraint rows belongs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RowPlace {
    /// Collocation point `point` (0..=`last`) of a domain.
    Point {
        domain: Domain,
        point: usize,
        last: usize,
    },
    /// A condition of the step (an impact, a guard, periodicity, a touch-down speed).
    Condition(&'static str),
}

impl RowPlace {
    pub(super) fn point(d: &DomainLayout, point: usize) -> RowPlace {
        RowPlace::Point {
            domain: d.domain,
            point,
            last: d.last(),
        }
    }
}

/// A violated constraint row: its block (e.g. `virtual constraints`) and index within the block,
/// where it belongs and its index there, and by how much it is violated (the block's SI unit).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RowViolation {
    pub block: &'static str,
    pub index: usize,
    pub place: Option<RowPlace>,
    /// The row's index within its place, and the place's number of rows in the block.
    pub offset: usize,
    pub rows_there: usize,
    pub amount: f64,
}

impl RowViolation {
    /// What the row of a point is, where its block says (virtual constraints: which derivative
    /// of which output; dynamics: which equation).
    fn detail(&self, domain: Domain) -> Option<String> {
        match self.block {
            VIRTUAL_CONSTRAINTS => {
                let names = output_names(domain);
                let kind = ["y", "ẏ", "ÿ"].get(self.offset / names.len())?;
                Some(format!("{kind} of {}", names[self.offset % names.len()]))
            }
            DYNAMICS if self.offset < 9 => Some(format!("equation of motion of q{}", self.offset)),
            DYNAMICS => {
                let row = domain.contacts().rows.get(self.offset - 9)?;
                let axis = match row.axis {
                    Axis::X => "x",
                    Axis::Z => "z",
                };
                Some(format!("acceleration of {} {axis}", row.point.name()))
            }
            _ => None,
        }
    }
}

impl RowViolation {
    /// ", row k of n" when the place has more than one row.
    fn write_row(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.rows_there {
            0 | 1 => Ok(()),
            n => write!(f, ", row {} of {n}", self.offset + 1),
        }
    }
}

impl std::fmt::Display for RowViolation {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.place {
            Some(RowPlace::Point {
                domain,
                point,
                last,
            }) => {
                write!(f, "{} at {domain} point {point} (0–{last})", self.block)?;
                match self.detail(domain) {
                    Some(detail) => write!(f, ", {detail}")?,
                    None => self.write_row(f)?,
                }
            }
            Some(RowPlace::Condition(what)) => {
                write!(f, "{}: {what}", self.block)?;
                self.write_row(f)?
            }
            None => write!(f, "{} row {}", self.block, self.index)?,
        }
        write!(f, " by {:.3e}", self.amount)
    }
}

impl GaitProblem {
    /// The block a constraint row belongs to and its index within the block.
    pub fn row_label(&self, row: usize) -> (&'static str, usize) {
        let &(name, first) = self
            .blocks
            .iter()
            .rev()
            .find(|&&(_, first)| first <= row)
            .expect("row 0 starts the first block");
        (name, row - first)
    }

    /// The place a constraint row belongs to (none before its block's first), its index there
    /// and the number of the place's rows in the block.
    pub fn row_place(&self, row: usize) -> Option<(RowPlace, usize, usize)> {
        let (_, index) = self.row_label(row);
        let block_start = row - index;
        let block_end = self
            .blocks
            .iter()
            .map(|&(_, first)| first)
            .find(|&first| first > row)
            .unwrap_or(self.n_eq + self.n_ineq);
        let k = self.places.partition_point(|&(first, _)| first <= row);
        let &(first, place) = self.places[..k].last()?;
        let end = self
            .places
            .get(k)
            .map_or(block_end, |&(next, _)| next.min(block_end));
        (first >= block_start).then_some((place, row - first, end - first))
    }

    /// `x`'s toe strike at OA's last point: the swing toe's landing speed and k(q⁻), the hip's
    /// change of forward speed per m/s of it ([`toe_strike_response`]). A toe landing at
    /// ≥ v_td > 0 keeps FA's position output invariant only at k = 0, so a plan stopped with
    /// the toe landing slower than v_td and k ≠ 0 is held on the other branch of k ż⁻ = 0, the
    /// grazing strike (docs/decisions/047-toe-strike-k.md). `None` where the impact matrix is singular.
    pub fn toe_strike(&self, x: &[f64]) -> Option<ToeStrike> {
        let oa = self.layout.domain(Domain::OA);
        let last = oa.last();
        let q = VectorQ::from_fn(|i, _| x[oa.q(last, i)]);
        let dq = VectorQ::from_fn(|i, _| x[oa.dq(last, i)]);
        let kin = Kinematics::new(&self.model, &q, &dq);
        let toe = kin.contact(&self.model, ContactPoint::SwToe);
        Some(ToeStrike {
            landing_speed: -toe.velocity(&dq).y,
            k: toe_strike_response(&self.model, &q)?[0],
        })
    }

    /// The `k` constraint rows of `x` that are violated most (|g_E| or max(0, −g_I), SI units),
    /// largest first, with their block, place and index: what an unconverged plan reports, so
    /// that a user knows which requirement the solver could not meet and by how much.
    pub fn worst_rows(&self, x: &[f64], k: usize) -> Vec<RowViolation> {
        let mut g = vec![0.0; self.n_eq + self.n_ineq];
        self.constraints(x, &mut g);
        let mut violated: Vec<(usize, f64)> = g
            .iter()
            .enumerate()
            .map(|(row, &v)| {
                (
                    row,
                    if row < self.n_eq {
                        v.abs()
                    } else {
                        (-v).max(0.0)
                    },
                )
            })
            .filter(|&(_, amount)| amount > 0.0)
            .collect();
        violated.sort_by(|a, b| b.1.total_cmp(&a.1));
        violated.truncate(k);
        violated
            .into_iter()
            .map(|(row, amount)| self.row_violation(row, amount))
            .collect()
    }

    /// The equality rows `rows` with their place and |g_E| at `x`, in that order: the rows the
    /// SQP found dependent ([`crate::solver::sqp::SqpResult::dependent_rows`]).
    pub fn equality_rows(&self, x: &[f64], rows: &[usize]) -> Vec<RowViolation> {
        if rows.is_empty() {
            return Vec::new();
        }
        let mut g = vec![0.0; self.n_eq + self.n_ineq];
        self.constraints(x, &mut g);
        rows.iter()
            .filter(|&&row| row < self.n_eq)
            .map(|&row| self.row_violation(row, g[row].abs()))
            .collect()
    }

    /// Row `row` labelled, violated by `amount`.
    fn row_violation(&self, row: usize, amount: f64) -> RowViolation {
        let (block, index) = self.row_label(row);
        let place = self.row_place(row);
        RowViolation {
            block,
            index,
            place: place.map(|(p, _, _)| p),
            offset: place.map_or(index, |(_, o, _)| o),
            rows_there: place.map_or(0, |(_, _, n)| n),
            amount,
        }
    }
}
