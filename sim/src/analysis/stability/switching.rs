//! The switching maps of Eq. (15) in error coordinates, x⁺ = Δ_{i→j}(t, x⁻), and their Lipschitz
//! constants L_x, L_t (Eqs. 31–32, 35–37).
//!
//! Error coordinates (the paper's §3): x_F = (y_F, ẏ_F) ∈ R¹², x_U = (η, ξ) ∈ R¹⁴ with
//! ξ = (y_U, ẏ_U) and η = (ψ_st − ψ_std, ψ̇_st − ψ̇_std) the stance-foot pitch's deviation from
//! the nominal orbit at the same time, and x_O = (y_O, ẏ_O) ∈ R¹⁰. Each is a chart of its
//! domain's constrained state space at time t (as many coordinates as the domain has degrees of
//! freedom, twice), so Δ(t, x) is well defined: the state whose errors at time t are x, switched
//! by [`switch_state`], in the next domain's errors at time t.
//!
//! The guard makes the switching time T a function of the pre-switch state, so L_x and L_t cannot
//! be told apart by regressing observed (x⁻, T, x⁺) triples (T − τ is, to first order, a linear
//! function of x⁻). They are the partial derivatives of Δ instead, by central differences at the
//! nominal switch: with z the tangent coordinates of the pre-switch contact manifold,
//! G(t, z) = x⁻ and F(t, z) = x⁺, ∂Δ/∂x = F_z G_z⁻¹ and ∂Δ/∂t = F_t − F_z G_z⁻¹ G_t; on a small
//! ball, L_x = ‖∂Δ/∂x‖₂ and L_t = ‖∂Δ/∂t‖. The ratio analysis then checks Eq. (35) on perturbed
//! simulations.
//!
//! With the modified x̄_d (SPEC §4), OA's reference is anchored at the state entering OA, so the
//! global-position components of x_O⁺ are zero by construction.

use nalgebra::{DMatrix, DVector, SMatrix};
use serde::Serialize;

use super::StabilityError;
use crate::control::outputs::evaluate_outputs;
use crate::files::gait::Gait;
use crate::hybrid::{ModifiedPosition, TraceRow};
use crate::model::dynamics::held_rows;
use crate::model::kinematics::{pitch_selector, Kinematics};
use crate::model::reset::{project_onto_held, switch_state};
use crate::topology::Domain;
use crate::topology::{Body, ContactPoint, Leg, VectorQ};

/// An orthonormal basis (9 × (9 − rows)) of the null space of `domain`'s held-row Jacobian at q:
/// the tangent space of its contact manifold.
pub(super) fn tangent_basis(gait: &Gait, domain: Domain, q: &VectorQ) -> DMatrix<f64> {
    let model = &gait.robot;
    let kin = Kinematics::new(model, q, &VectorQ::zeros());
    let set = domain.contacts();
    let j = match domain {
        Domain::FA => dense(&held_rows::<f64, 3>(model, &kin, set).0),
        Domain::UA => dense(&held_rows::<f64, 2>(model, &kin, set).0),
        Domain::OA => dense(&held_rows::<f64, 4>(model, &kin, set).0),
    };
    null_space(&j)
}

/// An orthonormal basis of the null space of a full-row-rank j (r × 9): the eigenvectors of
/// jᵀj with its 9 − r zero eigenvalues.
fn null_space(j: &DMatrix<f64>) -> DMatrix<f64> {
    let free = 9 - j.nrows();
    let eig = (j.transpose() * j).symmetric_eigen();
    let mut order: Vec<usize> = (0..9).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    DMatrix::from_fn(9, free, |r, c| eig.eigenvectors[(r, order[c])])
}

fn dense<const N: usize>(j: &SMatrix<f64, N, 9>) -> DMatrix<f64> {
    DMatrix::from_fn(N, 9, |r, c| j[(r, c)])
}

/// What turns a state into error coordinates: the gait and the nominal stance-foot pitch
/// ψ_std(t) over UA (samples (t, ψ, ψ̇, ψ̈) of the nominal orbit, interpolated by cubic Hermite
/// polynomials and extended beyond the ends by the end segments).
pub struct ErrorFrame<'a> {
    pub gait: &'a Gait,
    pub modified_xd: bool,
    foot_pitch: Vec<[f64; 4]>,
}

/// The stance foot's pitch, or its rate or acceleration, from q, q̇ or q̈ (the pitch is linear
/// in q).
fn stance_foot_pitch(v: &VectorQ) -> f64 {
    let sel = pitch_selector(Body::Foot(Leg::Stance));
    (0..9).filter(|&k| sel[k]).map(|k| v[k]).sum()
}

/// (t, ψ, ψ̇, ψ̈) of the stance foot at a trace row.
fn stance_pitch(row: &TraceRow) -> [f64; 4] {
    [
        row.t,
        stance_foot_pitch(&row.q),
        stance_foot_pitch(&row.dq),
        stance_foot_pitch(&row.ddq),
    ]
}

impl<'a> ErrorFrame<'a> {
    /// From the trace of the nominal walk (its first step's UA rows).
    pub fn new(gait: &'a Gait, modified_xd: bool, nominal: &[TraceRow]) -> Option<Self> {
        let mut foot_pitch: Vec<[f64; 4]> = nominal
            .iter()
            .filter(|r| r.step == 0 && r.domain == Domain::UA)
            .map(stance_pitch)
            .collect();
        foot_pitch.dedup_by(|a, b| a[0] <= b[0]);
        (foot_pitch.len() >= 2).then_some(ErrorFrame {
            gait,
            modified_xd,
            foot_pitch,
        })
    }

    /// ψ_std, ψ̇_std and ψ̈_std at t.
    pub fn nominal_foot_pitch(&self, t: f64) -> [f64; 3] {
        let n = self.foot_pitch.len();
        let k = self.foot_pitch[1..n - 1].partition_point(|p| p[0] <= t);
        let (a, b) = (self.foot_pitch[k], self.foot_pitch[k + 1]);
        let h = b[0] - a[0];
        let s = (t - a[0]) / h;
        // Cubic Hermite of (ψ, ψ̇) for ψ, and of (ψ̇, ψ̈) for ψ̇ and its derivative ψ̈.
        let (h00, h10, h01, h11) = (
            2.0 * s.powi(3) - 3.0 * s * s + 1.0,
            s.powi(3) - 2.0 * s * s + s,
            -2.0 * s.powi(3) + 3.0 * s * s,
            s.powi(3) - s * s,
        );
        let (d00, d10, d01, d11) = (
            (6.0 * s * s - 6.0 * s) / h,
            (3.0 * s * s - 4.0 * s + 1.0) / h,
            (-6.0 * s * s + 6.0 * s) / h,
            (3.0 * s * s - 2.0 * s) / h,
        );
        [
            h00 * a[1] + h10 * h * a[2] + h01 * b[1] + h11 * h * b[2],
            h00 * a[2] + h10 * h * a[3] + h01 * b[2] + h11 * h * b[3],
            d00 * a[2] + d10 * h * a[3] + d01 * b[2] + d11 * h * b[3],
        ]
    }

    /// The internal dynamics f_η = η̇ of Eq. (15) at a UA trace row (dim 2).
    pub fn internal_dynamics(&self, row: &TraceRow) -> [f64; 2] {
        let [t, _, dpsi, ddpsi] = stance_pitch(row);
        let [_, dpsi_d, ddpsi_d] = self.nominal_foot_pitch(t);
        [dpsi - dpsi_d, ddpsi - ddpsi_d]
    }
}

/// The error coordinates x_i of `domain` at (t, q, q̇) (dimension 12, 14 or 10). `entering` marks
/// the state at the start of OA, where the modified x̄_d is anchored.
pub fn error_coordinates(
    frame: &ErrorFrame,
    domain: Domain,
    t: f64,
    q: &VectorQ,
    dq: &VectorQ,
    entering: bool,
) -> DVector<f64> {
    let gait = frame.gait;
    let base = gait.desired_position(t);
    let xd = if domain == Domain::OA && entering && frame.modified_xd {
        ModifiedPosition::anchored(gait, t, q, dq, gait.durations.oa / 2.0).apply(base, t)
    } else {
        base
    };
    let desired = &gait.outputs.get(domain).outputs;
    let out = evaluate_outputs(&gait.robot, domain, desired, q, dq, &xd);
    let n = out.n;
    let mut x = Vec::with_capacity(2 * n + 2);
    if domain == Domain::UA {
        let [psi_d, dpsi_d, _] = frame.nominal_foot_pitch(t);
        x.push(stance_foot_pitch(q) - psi_d);
        x.push(stance_foot_pitch(dq) - dpsi_d);
    }
    x.extend_from_slice(&out.y.as_slice()[..n]);
    x.extend_from_slice(&out.dy.as_slice()[..n]);
    DVector::from_vec(x)
}

/// Where the swing heel stands along x (m): in OA a coordinate of the state that the errors
/// x_O do not hold (the heel is held where it landed, which varies from walk to walk).
fn swing_heel_x(gait: &Gait, q: &VectorQ) -> f64 {
    let kin = Kinematics::new(&gait.robot, q, &VectorQ::zeros());
    kin.contact(&gait.robot, ContactPoint::SwHeel).p.x
}

/// OA's configurations with the swing heel anywhere on the ground: the null space (9 × 6) of
/// the st toe's x, z rows and the sw heel's z row.
pub(super) fn oa_sliding_basis(gait: &Gait, q: &VectorQ) -> DMatrix<f64> {
    let kin = Kinematics::new(&gait.robot, q, &VectorQ::zeros());
    let toe = kin.contact(&gait.robot, ContactPoint::StToe).J;
    let heel = kin.contact(&gait.robot, ContactPoint::SwHeel).J;
    let j = DMatrix::from_fn(3, 9, |r, c| match r {
        0 => toe[(0, c)],
        1 => toe[(1, c)],
        _ => heel[(1, c)],
    });
    null_space(&j)
}

/// The linearized switching map at the nominal switch that ends `from`.
///
/// Δ_{O→F} depends on where the swing heel landed as well as on x_O (the paper's Eq. 37 omits
/// it): for OA the chart is extended by the heel's x offset p from the nominal foothold, d_x is
/// the partial at the nominal foothold and d_p the partial in p. FA and UA start on the nominal
/// stance foothold (the perturbed walks do), and the UA → OA map sets the new one.
#[derive(Clone, Debug, Serialize)]
pub struct SwitchLinearization {
    pub from: Domain,
    /// The nominal switching time (s).
    pub time: f64,
    /// ∂Δ/∂x (dim x⁺ × dim x⁻), ∂Δ/∂t (dim x⁺) and, for OA → FA, ∂Δ/∂p (dim x⁺).
    #[serde(skip)]
    pub d_x: DMatrix<f64>,
    #[serde(skip)]
    pub d_t: DVector<f64>,
    #[serde(skip)]
    pub d_p: Option<DVector<f64>>,
    /// ‖∂Δ/∂x‖₂, ‖∂Δ/∂t‖₂ and ‖∂Δ/∂p‖₂.
    pub l_x: f64,
    pub l_t: f64,
    pub l_p: Option<f64>,
    /// The nominal swing-heel foothold, x (m), for OA → FA.
    pub heel_foothold: Option<f64>,
    /// ‖x⁻‖ and ‖x⁺‖ on the nominal orbit (Eq. 34 asks ‖Δ(τ, 0)‖ = 0: impact invariance).
    pub nominal_pre: f64,
    pub nominal_post: f64,
}

/// A chart of the constrained state of `from` around the nominal pre-switch state (q, q̇):
/// z = (position part, velocity part) ↦ (q + B_p z_p, q̇ + B_v z_v) with the velocity projected
/// onto the held rows at the perturbed configuration (see `poincare::start`), and the error
/// coordinates before (`pre`) and after (`post`) the switch.
struct SwitchChart<'a> {
    frame: &'a ErrorFrame<'a>,
    from: Domain,
    q: &'a VectorQ,
    dq: &'a VectorQ,
    position_basis: DMatrix<f64>,
    velocity_basis: DMatrix<f64>,
    /// OA → FA: the swing heel may slide, so its x is a coordinate of its own.
    sliding: bool,
    heel0: f64,
}

impl SwitchChart<'_> {
    fn dims(&self) -> (usize, usize) {
        (self.position_basis.ncols(), self.velocity_basis.ncols())
    }

    fn state(&self, z: &DVector<f64>) -> Result<(VectorQ, VectorQ), StabilityError> {
        let (np, nv) = self.dims();
        let dqp = &self.position_basis * z.rows(0, np);
        let dqv = &self.velocity_basis * z.rows(np, nv);
        let qz = self.q + VectorQ::from_column_slice(dqp.as_slice());
        let dqz = self.dq + VectorQ::from_column_slice(dqv.as_slice());
        let dqz = project_onto_held(&self.frame.gait.robot, self.from, &qz, &dqz)
            .ok_or(StabilityError::SingularContacts { domain: self.from })?;
        Ok((qz, dqz))
    }

    fn pre(&self, t: f64, z: &DVector<f64>) -> Result<DVector<f64>, StabilityError> {
        let (qz, dqz) = self.state(z)?;
        let x = error_coordinates(self.frame, self.from, t, &qz, &dqz, false);
        Ok(if self.sliding {
            let n = x.len();
            x.insert_row(n, swing_heel_x(self.frame.gait, &qz) - self.heel0)
        } else {
            x
        })
    }

    fn post(&self, t: f64, z: &DVector<f64>) -> Result<DVector<f64>, StabilityError> {
        let (qz, dqz) = self.state(z)?;
        let from = self.from;
        let (qp, dqp, _) = switch_state(&self.frame.gait.robot, from, &qz, &dqz)
            .map_err(|source| StabilityError::Switch { from, source })?;
        Ok(error_coordinates(
            self.frame,
            from.next(),
            t,
            &qp,
            &dqp,
            true,
        ))
    }
}

impl SwitchLinearization {
    /// At the nominal pre-switch state (q, q̇) at time t, with central differences of step h.
    pub fn at(
        frame: &ErrorFrame,
        from: Domain,
        t: f64,
        q: &VectorQ,
        dq: &VectorQ,
        h: f64,
    ) -> Result<Self, StabilityError> {
        let gait = frame.gait;
        let sliding = from == Domain::OA;
        let velocity_basis = tangent_basis(gait, from, q);
        let position_basis = if sliding {
            oa_sliding_basis(gait, q)
        } else {
            velocity_basis.clone()
        };
        let chart = SwitchChart {
            frame,
            from,
            q,
            dq,
            position_basis,
            velocity_basis,
            sliding,
            heel0: swing_heel_x(gait, q),
        };
        let (np, nv) = chart.dims();
        let pre = |t: f64, z: &DVector<f64>| chart.pre(t, z);
        let post = |t: f64, z: &DVector<f64>| chart.post(t, z);
        let heel0 = chart.heel0;
        let zero = DVector::zeros(np + nv);
        let (g0, f0) = (pre(t, &zero)?, post(t, &zero)?);
        let mut gz = DMatrix::zeros(g0.len(), np + nv);
        let mut fz = DMatrix::zeros(f0.len(), np + nv);
        for k in 0..np + nv {
            let mut z = zero.clone();
            z[k] = h;
            let (gp, fp) = (pre(t, &z)?, post(t, &z)?);
            z[k] = -h;
            let (gm, fm) = (pre(t, &z)?, post(t, &z)?);
            gz.set_column(k, &((gp - gm) / (2.0 * h)));
            fz.set_column(k, &((fp - fm) / (2.0 * h)));
        }
        let gt = (pre(t + h, &zero)? - pre(t - h, &zero)?) / (2.0 * h);
        let ft = (post(t + h, &zero)? - post(t - h, &zero)?) / (2.0 * h);
        // ∂Δ/∂(x, p) = F_z G_z⁻¹, i.e. G_zᵀ (∂Δ/∂(x, p))ᵀ = F_zᵀ.
        let d = gz
            .transpose()
            .lu()
            .solve(&fz.transpose())
            .ok_or(StabilityError::NotAChart { from })?
            .transpose();
        let d_t = ft - &d * gt;
        let nx = if sliding { d.ncols() - 1 } else { d.ncols() };
        let d_x = d.columns(0, nx).into_owned();
        let d_p = sliding.then(|| d.column(nx).into_owned());
        Ok(SwitchLinearization {
            from,
            time: t,
            l_x: d_x.singular_values().max(),
            l_t: d_t.norm(),
            l_p: d_p.as_ref().map(|v| v.norm()),
            heel_foothold: sliding.then_some(heel0),
            d_x,
            d_t,
            d_p,
            nominal_pre: g0.rows(0, nx).norm(),
            nominal_post: f0.norm(),
        })
    }
}
