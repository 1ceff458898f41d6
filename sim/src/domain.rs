//! Contact domains FA, UA, OA, their held contact rows and friction cones (SPEC §3).

use serde::{Deserialize, Serialize};

use crate::kinematics::ContactPoint;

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

/// How far a force vector of a contact set is from leaving its cones: the smallest of every
/// normal force and every cone margin `μ Σλ_z − |λ_x|` (N). Non-negative means admissible.
pub fn cone_margin(set: &ContactSet, forces: &[f64], mu: f64) -> f64 {
    let mut margin = f64::INFINITY;
    for cone in set.cones {
        match *cone {
            Cone::Point { x, z } => {
                margin = margin.min(forces[z]).min(mu * forces[z] - forces[x].abs());
            }
            Cone::FlatFoot { x, heel_z, toe_z } => {
                let normal = forces[heel_z] + forces[toe_z];
                margin = margin
                    .min(forces[heel_z])
                    .min(forces[toe_z])
                    .min(mu * normal - forces[x].abs());
            }
        }
    }
    margin
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn row_counts_match_spec() {
        assert_eq!(Domain::FA.n_rows(), 3);
        assert_eq!(Domain::UA.n_rows(), 2);
        assert_eq!(Domain::OA.n_rows(), 4);
        assert_eq!(TOE_STRIKE_CONTACTS.rows.len(), 3);
        assert!(Domain::ALL.iter().all(|d| d.n_rows() <= MAX_ROWS));
    }

    #[test]
    fn flat_foot_cone_uses_both_normals() {
        let mu = 0.6;
        // Heel unloaded, toe carries the weight: the whole-foot cone still has room.
        assert!(cone_margin(&FA_CONTACTS, &[10.0, 0.0, 100.0], mu) >= 0.0);
        assert!(cone_margin(&FA_CONTACTS, &[70.0, 0.0, 100.0], mu) < 0.0);
        assert!(cone_margin(&FA_CONTACTS, &[0.0, -1.0, 100.0], mu) < 0.0);
        assert!(cone_margin(&UA_CONTACTS, &[-59.0, 100.0], mu) > 0.0);
        assert!(cone_margin(&UA_CONTACTS, &[-61.0, 100.0], mu) < 0.0);
    }
}
