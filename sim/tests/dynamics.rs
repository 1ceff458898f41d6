//! Physics checks of the model against physics: an independent Lagrangian derivation, energy,
//! impacts, constrained dynamics and the relabel.
#![allow(non_snake_case)]

mod common;

use common::{random_q, random_u, random_vector, rng};
use gaitlab_sim::model::dynamics::{
    constrained_dynamics, held_rows, kinetic_energy, mass_matrix_and_bias, potential_energy,
    reduced_dynamics, MatrixQ,
};
use gaitlab_sim::model::kinematics::Kinematics;
use gaitlab_sim::model::reset::{relabel, reset_map, Impact};
use gaitlab_sim::topology::Domain;
use gaitlab_sim::topology::{Body, Leg};
use gaitlab_sim::{RobotModel, VectorQ};

/// Independent forward kinematics, written out link by link: (x, z, pitch) of every COM.
fn link_coms(m: &RobotModel, q: &VectorQ) -> Vec<(f64, f64, f64)> {
    let rot = |phi: f64, r: [f64; 2]| {
        (
            r[0] * phi.cos() + r[1] * phi.sin(),
            -r[0] * phi.sin() + r[1] * phi.cos(),
        )
    };
    let (xh, zh) = (q[0], q[1]);
    let t = rot(q[2], m.torso.com);
    let mut out = vec![(xh + t.0, zh + t.1, q[2])];
    for j in [3, 6] {
        let p1 = q[2] + q[j];
        let p2 = p1 + q[j + 1];
        let p3 = p2 + q[j + 2];
        let knee = (
            xh - m.thigh.length * p1.sin(),
            zh - m.thigh.length * p1.cos(),
        );
        let ankle = (
            knee.0 - m.shank.length * p2.sin(),
            knee.1 - m.shank.length * p2.cos(),
        );
        let (a, b, c) = (
            rot(p1, m.thigh.com),
            rot(p2, m.shank.com),
            rot(p3, m.foot.com),
        );
        out.push((xh + a.0, zh + a.1, p1));
        out.push((knee.0 + b.0, knee.1 + b.1, p2));
        out.push((ankle.0 + c.0, ankle.1 + c.1, p3));
    }
    out
}

fn masses(m: &RobotModel) -> Vec<(f64, f64)> {
    let l = |x: &gaitlab_sim::model::robot::Link| (x.mass, x.inertia);
    let f = (m.foot.mass, m.foot.inertia);
    vec![
        l(&m.torso),
        l(&m.thigh),
        l(&m.shank),
        f,
        l(&m.thigh),
        l(&m.shank),
        f,
    ]
}

/// Kinetic energy from link velocities obtained by central differences of link positions.
fn energy_by_differences(m: &RobotModel, q: &VectorQ, dq: &VectorQ) -> f64 {
    let h = 1e-6;
    let plus = link_coms(m, &(q + dq * h));
    let minus = link_coms(m, &(q - dq * h));
    masses(m)
        .iter()
        .zip(plus.iter().zip(&minus))
        .map(|(&(mass, inertia), (p, n))| {
            let v = (
                (p.0 - n.0) / (2.0 * h),
                (p.1 - n.1) / (2.0 * h),
                (p.2 - n.2) / (2.0 * h),
            );
            0.5 * mass * (v.0 * v.0 + v.1 * v.1) + 0.5 * inertia * v.2 * v.2
        })
        .sum()
}

fn mass_matrix(m: &RobotModel, q: &VectorQ) -> MatrixQ {
    mass_matrix_and_bias(m, &Kinematics::new(m, q, &VectorQ::zeros())).0
}

#[test]
fn mass_matrix_is_symmetric_positive_definite() {
    let m = RobotModel::planar7();
    let mut r = rng(1);
    for _ in 0..200 {
        let q = random_q(&m, &mut r);
        let M = mass_matrix(&m, &q);
        assert!((M - M.transpose()).abs().max() < 1e-12);
        let eig = M.symmetric_eigenvalues();
        assert!(eig.min() > 1e-4, "min eigenvalue {}", eig.min());
        // The base translation block is the total mass.
        assert!((M[(0, 0)] - 32.0).abs() < 1e-12 && (M[(1, 1)] - 32.0).abs() < 1e-12);
    }
}

#[test]
fn mass_matrix_matches_link_energies() {
    // T(q̇) is quadratic, so M_ii = 2 T(e_i) and M_ij = T(e_i + e_j) − T(e_i) − T(e_j).
    let m = RobotModel::planar7();
    let mut r = rng(2);
    for _ in 0..20 {
        let q = random_q(&m, &mut r);
        let M = mass_matrix(&m, &q);
        let e = |i: usize| VectorQ::from_fn(|k, _| if k == i { 1.0 } else { 0.0 });
        for i in 0..9 {
            for j in 0..9 {
                let reference = if i == j {
                    2.0 * energy_by_differences(&m, &q, &e(i))
                } else {
                    energy_by_differences(&m, &q, &(e(i) + e(j)))
                        - energy_by_differences(&m, &q, &e(i))
                        - energy_by_differences(&m, &q, &e(j))
                };
                // Differences of positions with h = 1e-6 leave ~1e-9 of rounding in T.
                assert!((M[(i, j)] - reference).abs() < 1e-7, "M[{i},{j}]");
            }
        }
    }
}

#[test]
fn bias_matches_the_euler_lagrange_equations() {
    // c = Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q + ∂V/∂q, with V from the independent link positions.
    let m = RobotModel::planar7();
    let mut r = rng(3);
    let h = 1e-5;
    for _ in 0..20 {
        let q = random_q(&m, &mut r);
        let dq = random_vector::<9>(&mut r, 2.0);
        let (_, c) = mass_matrix_and_bias(&m, &Kinematics::new(&m, &q, &dq));
        let Mdot = (mass_matrix(&m, &(q + dq * h)) - mass_matrix(&m, &(q - dq * h))) / (2.0 * h);
        let potential = |q: &VectorQ| -> f64 {
            link_coms(&m, q)
                .iter()
                .zip(masses(&m))
                .map(|(p, (mass, _))| mass * m.gravity * p.1)
                .sum()
        };
        for i in 0..9 {
            let mut e = VectorQ::zeros();
            e[i] = h;
            let dT = (dq.dot(&(mass_matrix(&m, &(q + e)) * dq))
                - dq.dot(&(mass_matrix(&m, &(q - e)) * dq)))
                / (4.0 * h);
            let dV = (potential(&(q + e)) - potential(&(q - e))) / (2.0 * h);
            let reference = (Mdot * dq)[i] - dT + dV;
            assert!(
                (c[i] - reference).abs() < 1e-6 * (1.0 + reference.abs()),
                "c[{i}] = {} vs {reference}",
                c[i]
            );
        }
    }
}

#[test]
fn potential_energy_matches_independent_positions() {
    let m = RobotModel::planar7();
    let mut r = rng(4);
    let q = random_q(&m, &mut r);
    let reference: f64 = link_coms(&m, &q)
        .iter()
        .zip(masses(&m))
        .map(|(p, (mass, _))| mass * m.gravity * p.1)
        .sum();
    assert!((potential_energy(&m, &q) - reference).abs() < 1e-10);
}

/// Passive flight: M q̈ + c = 0, no contact, no torque.
fn flight_rhs(m: &RobotModel, x: &(VectorQ, VectorQ)) -> (VectorQ, VectorQ) {
    let (M, c) = mass_matrix_and_bias(m, &Kinematics::new(m, &x.0, &x.1));
    (x.1, M.cholesky().unwrap().solve(&(-c)))
}

#[test]
fn passive_flight_conserves_energy() {
    let m = RobotModel::planar7();
    let mut r = rng(5);
    let mut x = (random_q(&m, &mut r), random_vector::<9>(&mut r, 3.0));
    let energy =
        |x: &(VectorQ, VectorQ)| kinetic_energy(&m, &x.0, &x.1) + potential_energy(&m, &x.0);
    let e0 = energy(&x);
    let dt = 2e-4;
    for _ in 0..2500 {
        let k1 = flight_rhs(&m, &x);
        let k2 = flight_rhs(&m, &(x.0 + k1.0 * (dt / 2.0), x.1 + k1.1 * (dt / 2.0)));
        let k3 = flight_rhs(&m, &(x.0 + k2.0 * (dt / 2.0), x.1 + k2.1 * (dt / 2.0)));
        let k4 = flight_rhs(&m, &(x.0 + k3.0 * dt, x.1 + k3.1 * dt));
        x.0 += (k1.0 + (k2.0 + k3.0) * 2.0 + k4.0) * (dt / 6.0);
        x.1 += (k1.1 + (k2.1 + k3.1) * 2.0 + k4.1) * (dt / 6.0);
    }
    // RK4 at 0.2 ms over 0.5 s: the global error is ~1e-10 of the energy scale (~300 J).
    let drift = (energy(&x) - e0).abs() / e0.abs();
    assert!(drift < 1e-8, "relative energy drift {drift}");
    // And the flight really moved: the joints swung.
    assert!(x.1.norm() > 0.1);
}

#[test]
fn constrained_dynamics_satisfies_its_equations() {
    let m = RobotModel::planar7();
    let mut r = rng(6);
    for domain in Domain::ALL {
        for _ in 0..50 {
            let q = random_q(&m, &mut r);
            let dq = random_vector::<9>(&mut r, 2.0);
            let u = random_u(&mut r);
            let out = constrained_dynamics(&m, domain, &q, &dq, &u).unwrap();
            let kin = Kinematics::new(&m, &q, &dq);
            let (M, c) = mass_matrix_and_bias(&m, &kin);
            let lambda = out.lambda.as_slice();
            assert_eq!(lambda.len(), domain.n_rows());
            let mut force = gaitlab_sim::model::dynamics::actuate(&u) - c - M * out.ddq;
            let acc = contact_accelerations(&m, domain, &kin, &out.ddq);
            for (i, row) in domain.contacts().rows.iter().enumerate() {
                let pk = kin.contact(&m, row.point);
                let k = matches!(row.axis, gaitlab_sim::topology::Axis::Z) as usize;
                force += pk.J.row(k).transpose() * lambda[i];
            }
            assert!(force.abs().max() < 1e-9 * (1.0 + u.abs().max()), "{domain}");
            assert!(acc.iter().all(|a| a.abs() < 1e-9), "{domain}: {acc:?}");
            // Eq. (4): M q̈ + c̄ = B̄ u gives the same accelerations.
            let red = reduced_dynamics(&m, domain, &q, &dq).unwrap();
            let ddq = M.cholesky().unwrap().solve(&(red.B_bar * u - red.c_bar));
            assert!((ddq - out.ddq).abs().max() < 1e-8 * (1.0 + out.ddq.abs().max()));
        }
    }
}

fn contact_accelerations(m: &RobotModel, d: Domain, kin: &Kinematics, ddq: &VectorQ) -> Vec<f64> {
    d.contacts()
        .rows
        .iter()
        .map(|row| {
            let pk = kin.contact(m, row.point);
            let k = matches!(row.axis, gaitlab_sim::topology::Axis::Z) as usize;
            (pk.J * ddq + pk.Jdot_qdot)[k]
        })
        .collect()
}

#[test]
fn reset_maps_stop_held_points_and_never_add_energy() {
    let m = RobotModel::planar7();
    let mut r = rng(7);
    for impact in [Impact::HeelStrike, Impact::ToeStrike] {
        for _ in 0..100 {
            let q = random_q(&m, &mut r);
            let dq = random_vector::<9>(&mut r, 2.0);
            let out = reset_map(&m, impact, &q, &dq).unwrap();
            let kin = Kinematics::new(&m, &q, &out.dq_plus);
            let jdq: Vec<f64> = match impact {
                Impact::HeelStrike => (held_rows::<f64, 4>(&m, &kin, impact.held()).0
                    * out.dq_plus)
                    .iter()
                    .copied()
                    .collect(),
                Impact::ToeStrike => (held_rows::<f64, 3>(&m, &kin, impact.held()).0 * out.dq_plus)
                    .iter()
                    .copied()
                    .collect(),
            };
            assert!(
                jdq.iter().all(|v| v.abs() < 1e-10),
                "{impact:?}: J q̇⁺ = {jdq:?}"
            );
            let before = kinetic_energy(&m, &q, &dq);
            let after = kinetic_energy(&m, &q, &out.dq_plus);
            assert!(after <= before + 1e-12, "{impact:?}: {after} > {before}");
            // Momentum balance: M (q̇⁺ − q̇⁻) = Jᵀ δF.
            let M = mass_matrix(&m, &q);
            let mut jt_f = VectorQ::zeros();
            for (i, row) in impact.held().rows.iter().enumerate() {
                let k = matches!(row.axis, gaitlab_sim::topology::Axis::Z) as usize;
                jt_f += kin.contact(&m, row.point).J.row(k).transpose() * out.impulse.as_slice()[i];
            }
            assert!((M * (out.dq_plus - dq) - jt_f).abs().max() < 1e-9);
        }
    }
}

#[test]
fn reset_map_is_a_projection_with_zero_impulse_on_a_soft_landing() {
    // A landing whose held points already move with the ground (J q̇⁻ = 0) is perfectly soft:
    // no impulse, no velocity change, admissible. Applying the reset twice is such a landing.
    let m = RobotModel::planar7();
    let mut r = rng(9);
    for impact in [Impact::HeelStrike, Impact::ToeStrike] {
        let q = random_q(&m, &mut r);
        let first = reset_map(&m, impact, &q, &random_vector::<9>(&mut r, 2.0)).unwrap();
        let second = reset_map(&m, impact, &q, &first.dq_plus).unwrap();
        assert!((second.dq_plus - first.dq_plus).abs().max() < 1e-12);
        assert!(second.impulse.as_slice().iter().all(|f| f.abs() < 1e-10));
        assert!(first.impulse.as_slice().iter().any(|f| f.abs() > 1e-3));
    }
}

#[test]
fn a_landing_that_needs_a_pulling_ground_is_inadmissible() {
    let m = RobotModel::planar7();
    let q = gaitlab_sim::model::kinematics::standing_configuration(&m);
    // The impulses are linear in q̇⁻: reversing a landing flips every impulse's sign.
    let mut dq = VectorQ::zeros();
    dq[1] = -0.3;
    let down = reset_map(&m, Impact::HeelStrike, &q, &dq).unwrap();
    let up = reset_map(&m, Impact::HeelStrike, &q, &(-dq)).unwrap();
    for (a, b) in down.impulse.as_slice().iter().zip(up.impulse.as_slice()) {
        assert!((a + b).abs() < 1e-12);
    }
    // Dropping the robot presses the swing heel down hard; lifting it would need a pull.
    assert!(down.impulse.as_slice()[3] > 0.1);
    assert!(!up.admissible());
    assert!(up.cone_margin < 0.0);
}

#[test]
fn toe_strike_reports_a_released_toe_driven_into_the_ground() {
    let m = RobotModel::planar7();
    let q = gaitlab_sim::model::kinematics::standing_configuration(&m);
    // Only the stance ankle moves the stance toe downward; the swing foot is still.
    let mut dq = VectorQ::zeros();
    dq[5] = 1.0;
    let out = reset_map(&m, Impact::ToeStrike, &q, &dq).unwrap();
    let v = out.release_velocity.unwrap();
    assert!(v < 0.0);
    assert!(out.violations.iter().any(|x| matches!(
        x,
        gaitlab_sim::model::reset::ImpactViolation::ReleasedPenetrates { .. }
    )));
}

#[test]
fn relabel_leaves_every_link_in_place() {
    let m = RobotModel::planar7();
    let mut r = rng(8);
    let q = random_q(&m, &mut r);
    let a = Kinematics::new(&m, &q, &VectorQ::zeros());
    let b = Kinematics::new(&m, &relabel(&q), &VectorQ::zeros());
    let swap = |body: Body| match body {
        Body::Torso => Body::Torso,
        Body::Thigh(l) => Body::Thigh(other(l)),
        Body::Shank(l) => Body::Shank(other(l)),
        Body::Foot(l) => Body::Foot(other(l)),
    };
    for body in Body::ALL {
        let pa = a.com(&m, body).p;
        let pb = b.com(&m, swap(body)).p;
        assert!((pa - pb).norm() < 1e-14, "{body:?}");
        assert!((a.pitch(body) - b.pitch(swap(body))).abs() < 1e-14);
    }
    assert_eq!(relabel(&relabel(&q)), q);
}

fn other(l: Leg) -> Leg {
    match l {
        Leg::Stance => Leg::Swing,
        Leg::Swing => Leg::Stance,
    }
}

#[test]
fn toe_strike_response_is_the_reset_jump_per_unit_landing_speed() {
    use gaitlab_sim::model::reset::toe_strike_response;
    let m = RobotModel::planar7();
    let mut r = rng(11);
    for _ in 0..50 {
        let q = random_q(&m, &mut r);
        let response = toe_strike_response(&m, &q).unwrap();
        assert!(response.amax() > 1e-3, "a landing moves the robot");
        let kin = Kinematics::new(&m, &q, &VectorQ::zeros());
        let (J, _) = held_rows::<f64, 3>(&m, &kin, Impact::ToeStrike.held());
        // The response stops a landing of 1 m/s: the heel rows stay at rest, the toe row rises.
        let jr = J * response;
        let scale = 1.0 + response.amax();
        assert!(
            (jr - nalgebra::Vector3::new(0.0, 0.0, 1.0)).amax() < 1e-10 * scale,
            "{jr}"
        );
        // A random q̇⁻ with the swing heel at rest and the toe landing at ż⁻: Eq. (5)'s jump is
        // −ż⁻ times the response, whatever q̇⁻'s other components.
        let dz: f64 = -rand::Rng::random_range(&mut r, 0.02..0.5);
        let raw = random_vector::<9>(&mut r, 2.0);
        let wanted = nalgebra::Vector3::new(0.0, 0.0, dz);
        let fix = J.transpose()
            * (J * J.transpose())
                .cholesky()
                .unwrap()
                .solve(&(J * raw - wanted));
        let dq = raw - fix;
        let out = reset_map(&m, Impact::ToeStrike, &q, &dq).unwrap();
        let jump = out.dq_plus - dq;
        assert!((jump + response * dz).amax() < 1e-10 * scale);
    }
}

#[test]
fn the_shipped_p1_toe_strike_leaves_the_hip_speed_unchanged() {
    use gaitlab_sim::files::gait::Gait;
    use gaitlab_sim::model::reset::toe_strike_response;
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../gaits/p1-planar7-v0.20.json"
    );
    let gait = Gait::from_file(std::path::Path::new(path)).unwrap();
    // FA's first posture is OA's last, relabelled (periodicity; k does not depend on x_b).
    let (q0, _) = gait.initial();
    let k = toe_strike_response(&gait.robot, &relabel(&q0)).unwrap()[0];
    // The plan holds ẋ_b = v at OA's end and at FA's start to its 1e-6 tolerance each and the
    // toe lands at ≥ 0.05 m/s, so |k| ≤ 2e-6 / 0.05 = 4e-5 (measured: 3e-15).
    assert!(k.abs() <= 4e-5, "k = {k}");
    // Away from the orbit k is not zero: the upright standing posture with its heels apart.
    let standing = gaitlab_sim::model::kinematics::standing_configuration(&gait.robot);
    let k_standing = toe_strike_response(&gait.robot, &standing).unwrap()[0];
    assert!(k_standing.abs() > 1e-3, "k standing = {k_standing}");
}
