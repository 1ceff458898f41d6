//! The robot's topology: legs, bodies, contact points, domains and the contact rows each domain
//! holds (SPEC §1, §3). A leaf module: it depends on no other module of the crate, so the model,
//! the controller, the errors and the files can all name a domain or a contact point without a
//! module cycle.

use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};

/// Number of generalized coordinates, `q = [x_b, z_b, θ_b, st hip, st knee, st ankle, sw hip,
/// sw knee, sw ankle]`.
pub const NQ: usize = 9;
/// Number of actuated joints.
pub const NU: usize = 6;

/// Configuration or velocity vector (dim NQ).
pub type VectorQ<T = f64> = SVector<T, NQ>;
/// Torque vector (dim NU).
pub type VectorU<T = f64> = SVector<T, NU>;
/// A 2×NQ planar point Jacobian (rows x, z).
pub type PointJacobian<T = f64> = SMatrix<T, 2, NQ>;

/// Which leg, in the current stance/swing labelling.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Leg {
    Stance,
    Swing,
}

impl Leg {
    /// Index in `q` of the leg's hip joint (its knee and ankle follow).
    pub fn first_joint(self) -> usize {
        match self {
            Leg::Stance => 3,
            Leg::Swing => 6,
        }
    }
}

/// A rigid body of the robot.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Body {
    Torso,
    Thigh(Leg),
    Shank(Leg),
    Foot(Leg),
}

impl Body {
    /// All seven bodies.
    pub const ALL: [Body; 7] = [
        Body::Torso,
        Body::Thigh(Leg::Stance),
        Body::Shank(Leg::Stance),
        Body::Foot(Leg::Stance),
        Body::Thigh(Leg::Swing),
        Body::Shank(Leg::Swing),
        Body::Foot(Leg::Swing),
    ];

    /// Leg and depth below the hip (thigh 1, shank 2, foot 3); the torso has none.
    pub(crate) fn chain(self) -> Option<(Leg, usize)> {
        match self {
            Body::Torso => None,
            Body::Thigh(l) => Some((l, 1)),
            Body::Shank(l) => Some((l, 2)),
            Body::Foot(l) => Some((l, 3)),
        }
    }
}

/// The four foot contact points, in the current labelling.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum ContactPoint {
    StHeel,
    StToe,
    SwHeel,
    SwToe,
}

impl ContactPoint {
    pub const ALL: [ContactPoint; 4] = [
        ContactPoint::StHeel,
        ContactPoint::StToe,
        ContactPoint::SwHeel,
        ContactPoint::SwToe,
    ];

    /// Name used in files and the CLI (`st_heel`, …).
    pub fn name(self) -> &'static str {
        match self {
            ContactPoint::StHeel => "st_heel",
            ContactPoint::StToe => "st_toe",
            ContactPoint::SwHeel => "sw_heel",
            ContactPoint::SwToe => "sw_toe",
        }
    }

    pub fn leg(self) -> Leg {
        match self {
            ContactPoint::StHeel | ContactPoint::StToe => Leg::Stance,
            ContactPoint::SwHeel | ContactPoint::SwToe => Leg::Swing,
        }
    }
}

/// Direction of one contact row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// Tangential (x).
    X,
    /// Normal (z).
    Z,
}

/// One held contact row: a point's x or z coordinate is fixed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ContactRow {
    pub point: ContactPoint,
    pub axis: Axis,
}

const fn row(point: ContactPoint, axis: Axis) -> ContactRow {
    ContactRow { point, axis }
}

/// A friction cone over rows of a contact set (indices into its rows).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Cone {
    /// A point contact: λ_z ≥ 0 and |λ_x| ≤ μ λ_z.
    Point { x: usize, z: usize },
    /// A flat foot whose tangential force is all in the heel's x row: both normals ≥ 0
    /// (centre of pressure inside the foot) and |λ_heel,x| ≤ μ (λ_heel,z + λ_toe,z).
    FlatFoot {
        x: usize,
        heel_z: usize,
        toe_z: usize,
    },
}

impl ContactSet {
    /// The index of the held row (point, axis) in the set; panics (at compile time in a
    /// constant) when the set does not hold it.
    pub const fn index_of(&self, point: ContactPoint, axis: Axis) -> usize {
        let mut i = 0;
        while i < self.rows.len() {
            let r = self.rows[i];
            if r.point as u8 == point as u8 && r.axis as u8 == axis as u8 {
                return i;
            }
            i += 1;
        }
        panic!("the contact set does not hold the row");
    }
    /// The rows of the normal forces of every cone, each ≥ 0.
    pub fn normal_rows(&self) -> impl Iterator<Item = usize> + '_ {
        self.cones.iter().flat_map(|cone| cone.normals())
    }
}

impl Cone {
    /// The row of the tangential force.
    pub fn tangential(self) -> usize {
        match self {
            Cone::Point { x, .. } | Cone::FlatFoot { x, .. } => x,
        }
    }
    /// The rows of the normal forces (one, or the heel's then the toe's), each ≥ 0; the cone
    /// bounds the tangential force by μ times their sum.
    pub fn normals(self) -> impl Iterator<Item = usize> {
        let (first, second) = match self {
            Cone::Point { z, .. } => (z, None),
            Cone::FlatFoot { heel_z, toe_z, .. } => (heel_z, Some(toe_z)),
        };
        std::iter::once(first).chain(second)
    }
}

/// A set of held contact rows with the cones their forces must lie in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct ContactSet {
    pub rows: &'static [ContactRow],
    pub cones: &'static [Cone],
}

use Axis::{X, Z};
use ContactPoint::{StHeel, StToe, SwHeel, SwToe};

/// FA: stance foot flat (st heel x, z; st toe z).
pub const FA_CONTACTS: ContactSet = ContactSet {
    rows: &[row(StHeel, X), row(StHeel, Z), row(StToe, Z)],
    cones: &[Cone::FlatFoot {
        x: 0,
        heel_z: 1,
        toe_z: 2,
    }],
};
/// UA: stance toe (x, z).
pub const UA_CONTACTS: ContactSet = ContactSet {
    rows: &[row(StToe, X), row(StToe, Z)],
    cones: &[Cone::Point { x: 0, z: 1 }],
};
/// OA: stance toe (x, z) and swing heel (x, z).
pub const OA_CONTACTS: ContactSet = ContactSet {
    rows: &[row(StToe, X), row(StToe, Z), row(SwHeel, X), row(SwHeel, Z)],
    cones: &[Cone::Point { x: 0, z: 1 }, Cone::Point { x: 2, z: 3 }],
};
/// Held right after the OA → FA impact, before the relabel: the swing foot flat.
pub const TOE_STRIKE_CONTACTS: ContactSet = ContactSet {
    rows: &[row(SwHeel, X), row(SwHeel, Z), row(SwToe, Z)],
    cones: &[Cone::FlatFoot {
        x: 0,
        heel_z: 1,
        toe_z: 2,
    }],
};

/// FA's guard row (SPEC §3): FA ends when the stance heel's normal force reaches zero.
pub const FA_GUARD_ROW: usize = FA_CONTACTS.index_of(StHeel, Z);

/// Maximum number of held rows in any domain.
pub const MAX_ROWS: usize = 4;

/// A walking domain of SPEC §3.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Domain {
    /// Fully actuated: stance foot flat, n_h = 3, 6 DOF.
    FA,
    /// Underactuated: stance toe only, n_h = 2, 7 DOF.
    UA,
    /// Over-actuated: stance toe and swing heel, n_h = 4, 5 DOF.
    OA,
}

impl Domain {
    pub const ALL: [Domain; 3] = [Domain::FA, Domain::UA, Domain::OA];

    /// The contacts held in this domain.
    pub fn contacts(self) -> &'static ContactSet {
        match self {
            Domain::FA => &FA_CONTACTS,
            Domain::UA => &UA_CONTACTS,
            Domain::OA => &OA_CONTACTS,
        }
    }

    /// Number of held rows n_h.
    pub fn n_rows(self) -> usize {
        self.contacts().rows.len()
    }

    /// The next domain of the step cycle FA → UA → OA → FA.
    pub fn next(self) -> Domain {
        match self {
            Domain::FA => Domain::UA,
            Domain::UA => Domain::OA,
            Domain::OA => Domain::FA,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Domain::FA => "FA",
            Domain::UA => "UA",
            Domain::OA => "OA",
        }
    }
}

impl std::fmt::Display for Domain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for Domain {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "FA" | "fa" => Ok(Domain::FA),
            "UA" | "ua" => Ok(Domain::UA),
            "OA" | "oa" => Ok(Domain::OA),
            _ => Err(format!("unknown domain `{s}`: expected FA, UA or OA")),
        }
    }
}

/// One value per domain of a step, indexed by [`Domain`] (`per[Domain::UA]`). Serialized as
/// `{"fa": …, "ua": …, "oa": …}` (SPEC §8).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PerDomain<T> {
    pub fa: T,
    pub ua: T,
    pub oa: T,
}

impl<T> PerDomain<T> {
    pub fn get(&self, d: Domain) -> &T {
        match d {
            Domain::FA => &self.fa,
            Domain::UA => &self.ua,
            Domain::OA => &self.oa,
        }
    }

    pub fn get_mut(&mut self, d: Domain) -> &mut T {
        match d {
            Domain::FA => &mut self.fa,
            Domain::UA => &mut self.ua,
            Domain::OA => &mut self.oa,
        }
    }

    /// `(domain, value)` in step order FA, UA, OA.
    pub fn iter(&self) -> impl Iterator<Item = (Domain, &T)> {
        Domain::ALL.into_iter().map(move |d| (d, self.get(d)))
    }
}

impl<T> std::ops::Index<Domain> for PerDomain<T> {
    type Output = T;
    fn index(&self, d: Domain) -> &T {
        self.get(d)
    }
}

impl<T> std::ops::IndexMut<Domain> for PerDomain<T> {
    fn index_mut(&mut self, d: Domain) -> &mut T {
        self.get_mut(d)
    }
}
