//! Planar forward kinematics of the 7-link biped, generic in the scalar so that exact
//! derivatives come from dual numbers (SPEC §1).
//!
//! A point on a body is `p = p_hip + Σ_k w_k`, where `w_k = R(φ_k) r_k` are the world vectors of
//! the chain segments from the hip to the point and `φ_k` their absolute pitch angles. Each `φ_k`
//! is θ_b plus the leg's joint angles down to segment k, so with `R'(φ) r = perp(R(φ) r)`,
//! `perp(v) = (v_z, −v_x)`:
//! - ∂p/∂x_b = (1, 0), ∂p/∂z_b = (0, 1), ∂p/∂θ_b = Σ_k perp(w_k),
//!   ∂p/∂q_joint j = Σ_{k ≥ j} perp(w_k);
//! - J̇ q̇ = −Σ_k φ̇_k² w_k.
#![allow(non_snake_case)]

use nalgebra::Vector2;

use crate::model::robot::RobotModel;
use crate::topology::ContactPoint;
use crate::topology::{Body, Leg, PointJacobian, VectorQ, NQ};
use crate::Scalar;

impl ContactPoint {
    /// Position of the point in the foot frame.
    pub fn local(self, model: &RobotModel) -> [f64; 2] {
        match self {
            ContactPoint::StHeel | ContactPoint::SwHeel => model.foot.heel,
            ContactPoint::StToe | ContactPoint::SwToe => model.foot.toe,
        }
    }
}

/// Position, Jacobian and acceleration bias of one point.
#[derive(Clone, Copy, Debug)]
pub struct PointKinematics<T: Scalar = f64> {
    /// World position `[x, z]` (m).
    pub p: Vector2<T>,
    /// ∂p/∂q, 2×NQ.
    pub J: PointJacobian<T>,
    /// J̇ q̇ `[x, z]` (m/s²): the point's acceleration when q̈ = 0.
    pub Jdot_qdot: Vector2<T>,
}

impl<T: Scalar> PointKinematics<T> {
    /// Velocity J q̇ of the point.
    pub fn velocity(&self, dq: &VectorQ<T>) -> Vector2<T> {
        self.J * dq
    }
}

/// The serial chain from the hip to one point: `p = p_hip + Σ_k w_k`, segment k pitching at
/// φ̇_k. An angle coordinate `(j, d)` (θ_b or a leg joint) rotates every segment k ≥ d, so
/// ∂w_k/∂q_j = perp(w_k) for k ≥ d and ∂p/∂q_j = perp(W_d) with the tail sum W_d = Σ_{k≥d} w_k.
#[derive(Clone, Copy, Debug)]
pub struct Chain<T: Scalar = f64> {
    /// Number of segments (1 to 3).
    pub len: usize,
    /// World vectors of the segments, from the hip outward.
    pub w: [Vector2<T>; 3],
    /// Absolute pitch rate φ̇_k of each segment.
    pub rate: [T; 3],
    coords: [(usize, usize); 4],
    n_coords: usize,
}

impl<T: Scalar> Chain<T> {
    /// The angle coordinates moving the point: (index in q, first segment rotated).
    pub fn coords(&self) -> &[(usize, usize)] {
        &self.coords[..self.n_coords]
    }

    /// Tail sums W_d = Σ_{k≥d} w_k for d in 0..len (entries past len are zero).
    pub fn tail_sums(&self) -> [Vector2<T>; 3] {
        self.tail_sums_of(|k| self.w[k])
    }

    /// Tail sums of any per-segment vector f(k).
    pub fn tail_sums_of(&self, f: impl Fn(usize) -> Vector2<T>) -> [Vector2<T>; 3] {
        let mut out = [Vector2::zeros(); 3];
        let mut acc = Vector2::zeros();
        for k in (0..self.len).rev() {
            acc += f(k);
            out[k] = acc;
        }
        out
    }
}

/// Joint-level kinematics of one state `(q, q̇)`: absolute pitch angles, their rates, and the
/// world vectors of the thigh and shank segments. Everything else is derived from it on demand.
#[derive(Clone, Copy, Debug)]
pub struct Kinematics<T: Scalar = f64> {
    hip: Vector2<T>,
    /// Absolute pitch per body (order of [`Body::ALL`]).
    angle: [T; 7],
    /// (cos φ, sin φ) per body.
    rot: [(T, T); 7],
    /// φ̇ per body.
    rate: [T; 7],
    /// World vector hip → knee and knee → ankle, per leg (stance, swing).
    segment: [[Vector2<T>; 2]; 2],
}

fn body_index(body: Body) -> usize {
    match body {
        Body::Torso => 0,
        Body::Thigh(Leg::Stance) => 1,
        Body::Shank(Leg::Stance) => 2,
        Body::Foot(Leg::Stance) => 3,
        Body::Thigh(Leg::Swing) => 4,
        Body::Shank(Leg::Swing) => 5,
        Body::Foot(Leg::Swing) => 6,
    }
}

fn leg_index(leg: Leg) -> usize {
    match leg {
        Leg::Stance => 0,
        Leg::Swing => 1,
    }
}

/// `R(φ) r` for a rotation about +y (positive pitches nose down), with `(c, s) = (cos φ, sin φ)`.
#[inline]
fn rotate<T: Scalar>((c, s): (T, T), r: [T; 2]) -> Vector2<T> {
    Vector2::new(r[0] * c + r[1] * s, -r[0] * s + r[1] * c)
}

/// ∂(R(φ) r)/∂φ = perp(R(φ) r).
#[inline]
pub fn perp<T: Scalar>(v: &Vector2<T>) -> Vector2<T> {
    Vector2::new(v.y, -v.x)
}

#[inline]
pub(crate) fn cst<T: Scalar>(x: f64) -> T {
    nalgebra::convert(x)
}

impl<T: Scalar> Kinematics<T> {
    /// Evaluates the joint-level kinematics at `q` (dim NQ) and `dq` (dim NQ).
    pub fn new(model: &RobotModel, q: &VectorQ<T>, dq: &VectorQ<T>) -> Self {
        let mut angle = [q[2]; 7];
        let mut rate = [dq[2]; 7];
        for leg in [Leg::Stance, Leg::Swing] {
            let j = leg.first_joint();
            let (a, r) = (angle[0], rate[0]);
            let i = 1 + 3 * leg_index(leg);
            angle[i] = a + q[j];
            angle[i + 1] = angle[i] + q[j + 1];
            angle[i + 2] = angle[i + 1] + q[j + 2];
            rate[i] = r + dq[j];
            rate[i + 1] = rate[i] + dq[j + 1];
            rate[i + 2] = rate[i + 1] + dq[j + 2];
        }
        let rot = angle.map(|a| {
            let (s, c) = a.sin_cos();
            (c, s)
        });
        let thigh = [T::zero(), cst(-model.thigh.length)];
        let shank = [T::zero(), cst(-model.shank.length)];
        let segment = [
            [rotate(rot[1], thigh), rotate(rot[2], shank)],
            [rotate(rot[4], thigh), rotate(rot[5], shank)],
        ];
        Kinematics {
            hip: Vector2::new(q[0], q[1]),
            angle,
            rot,
            rate,
            segment,
        }
    }

    /// Absolute pitch of a body (rad); for a foot this is its pitch γ.
    pub fn pitch(&self, body: Body) -> T {
        self.angle[body_index(body)]
    }

    /// Pitch rate of a body (rad/s).
    pub fn pitch_rate(&self, body: Body) -> T {
        self.rate[body_index(body)]
    }

    /// The chain from the hip to the point `local` (`[x, z]` in the frame of `body`).
    pub fn chain(&self, body: Body, local: [f64; 2]) -> Chain<T> {
        let b = body_index(body);
        let tip = rotate(self.rot[b], [cst(local[0]), cst(local[1])]);
        let mut c = Chain {
            len: 1,
            w: [tip; 3],
            rate: [self.rate[b]; 3],
            coords: [(2, 0); 4],
            n_coords: 1,
        };
        if let Some((leg, depth)) = body.chain() {
            let l = leg_index(leg);
            c.len = depth;
            for k in 0..depth - 1 {
                c.w[k] = self.segment[l][k];
                c.rate[k] = self.rate[1 + 3 * l + k];
            }
            c.w[depth - 1] = tip;
            for k in 0..depth {
                c.coords[1 + k] = (leg.first_joint() + k, k);
            }
            c.n_coords = 1 + depth;
        }
        c
    }

    /// Kinematics of the point `local` (`[x, z]` in the body frame) of `body`.
    pub fn point(&self, body: Body, local: [f64; 2]) -> PointKinematics<T> {
        let chain = self.chain(body, local);
        let tails = chain.tail_sums();
        let mut J = PointJacobian::<T>::zeros();
        J[(0, 0)] = T::one();
        J[(1, 1)] = T::one();
        for &(j, d) in chain.coords() {
            J.set_column(j, &perp(&tails[d]));
        }
        let mut bias = Vector2::zeros();
        for k in 0..chain.len {
            bias -= chain.w[k] * (chain.rate[k] * chain.rate[k]);
        }
        PointKinematics {
            p: self.hip + tails[0],
            J,
            Jdot_qdot: bias,
        }
    }

    /// Kinematics of a body's centre of mass.
    pub fn com(&self, model: &RobotModel, body: Body) -> PointKinematics<T> {
        self.point(body, body_com(model, body))
    }

    /// Kinematics of a foot contact point.
    pub fn contact(&self, model: &RobotModel, point: ContactPoint) -> PointKinematics<T> {
        self.point(Body::Foot(point.leg()), point.local(model))
    }

    /// Position of a leg's knee.
    pub fn knee(&self, leg: Leg) -> Vector2<T> {
        self.hip + self.segment[leg_index(leg)][0]
    }

    /// Position of a leg's ankle.
    pub fn ankle(&self, leg: Leg) -> Vector2<T> {
        let s = &self.segment[leg_index(leg)];
        self.hip + s[0] + s[1]
    }
}

/// COM of a body in its own frame.
pub fn body_com(model: &RobotModel, body: Body) -> [f64; 2] {
    match body {
        Body::Torso => model.torso.com,
        Body::Thigh(_) => model.thigh.com,
        Body::Shank(_) => model.shank.com,
        Body::Foot(_) => model.foot.com,
    }
}

/// Mass and pitch inertia about the COM of a body.
pub fn body_inertia(model: &RobotModel, body: Body) -> (f64, f64) {
    match body {
        Body::Torso => (model.torso.mass, model.torso.inertia),
        Body::Thigh(_) => (model.thigh.mass, model.thigh.inertia),
        Body::Shank(_) => (model.shank.mass, model.shank.inertia),
        Body::Foot(_) => (model.foot.mass, model.foot.inertia),
    }
}

/// Row selector S of a body's absolute pitch: φ = S q. Entries are 0 or 1 (dim NQ).
pub fn pitch_selector(body: Body) -> [bool; NQ] {
    let mut s = [false; NQ];
    s[2] = true;
    if let Some((leg, depth)) = body.chain() {
        for k in 0..depth {
            s[leg.first_joint() + k] = true;
        }
    }
    s
}

/// The standing configuration of SPEC §1: torso up, legs straight, soles flat on z = 0.
pub fn standing_configuration(model: &RobotModel) -> VectorQ {
    let mut q = VectorQ::zeros();
    q[1] = model.standing_hip_height();
    q
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn standing_soles_on_the_ground() {
        let m = RobotModel::planar7();
        let q = standing_configuration(&m);
        assert!((q[1] - 0.866).abs() < 1e-12);
        let k = Kinematics::new(&m, &q, &VectorQ::zeros());
        for c in ContactPoint::ALL {
            let p = k.contact(&m, c).p;
            assert!(p.y.abs() < 1e-12, "{c:?} at z = {}", p.y);
        }
        assert!((k.contact(&m, ContactPoint::StToe).p.x - 0.186).abs() < 1e-12);
        assert!((k.contact(&m, ContactPoint::SwHeel).p.x + 0.062).abs() < 1e-12);
        assert!((k.knee(Leg::Stance).y - 0.466).abs() < 1e-12);
    }

    #[test]
    fn sign_conventions_match_spec() {
        let m = RobotModel::planar7();
        let mut q = standing_configuration(&m);
        // Positive hip angle moves the distal end of a hanging leg backward.
        q[3] = 0.3;
        let k = Kinematics::new(&m, &q, &VectorQ::zeros());
        assert!(k.knee(Leg::Stance).x < 0.0);
        // Dorsiflexion (toe up) is negative.
        let mut q = standing_configuration(&m);
        q[8] = -0.2;
        let k = Kinematics::new(&m, &q, &VectorQ::zeros());
        assert!(k.contact(&m, ContactPoint::SwToe).p.y > 0.0);
        assert!(k.contact(&m, ContactPoint::SwHeel).p.y < 0.0);
    }
}
