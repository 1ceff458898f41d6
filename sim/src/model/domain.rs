//! Friction cones and margins of the contact sets each domain holds (SPEC §3); the sets themselves
//! are in [`crate::topology`].

use crate::topology::ContactSet;

/// The friction part of the cones alone: the smallest `μ Σλ_z − |λ_x|` over the set's cones (N),
/// with no condition on the normals themselves (FA's heel normal is its guard and vanishes there
/// while the whole-foot cone stays open).
pub fn friction_margin(set: &ContactSet, forces: &[f64], mu: f64) -> f64 {
    set.cones
        .iter()
        .map(|cone| {
            let normal: f64 = cone.normals().map(|z| forces[z]).sum();
            mu * normal - forces[cone.tangential()].abs()
        })
        .fold(f64::INFINITY, f64::min)
}

/// How far a force vector of a contact set is from leaving its cones: the smallest of every
/// normal force and every cone margin `μ Σλ_z − |λ_x|` (N). Non-negative means admissible.
pub fn cone_margin(set: &ContactSet, forces: &[f64], mu: f64) -> f64 {
    set.normal_rows()
        .map(|z| forces[z])
        .fold(friction_margin(set, forces, mu), f64::min)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topology::{Domain, FA_CONTACTS, MAX_ROWS, TOE_STRIKE_CONTACTS, UA_CONTACTS};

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
