//! The gait problem's derivatives against central differences, every row block at once.

use gaitlab_planner::solver::check::check_derivatives;
use gaitlab_planner::solver::nlp::Nlp;
use gaitlab_planner::transcription::problem::GaitProblem;
use gaitlab_sim::{Domain, RobotModel};

/// A point away from every singularity: joints mid-range, hip 0.8 m up, distinct phase bounds.
fn probe(p: &GaitProblem) -> Vec<f64> {
    let mut state = 12345u64;
    let mut rand = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((state >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
    };
    let mut x: Vec<f64> = (0..p.n()).map(|_| 0.3 * rand()).collect();
    for d in &p.layout.domains {
        for k in 0..d.points.len() {
            x[d.q(k, 1)] = 0.8 + 0.02 * rand();
            x[d.q(k, 4)] = 0.5 + 0.1 * rand();
            x[d.q(k, 7)] = 0.5 + 0.1 * rand();
            for i in 0..6 {
                x[d.u(k, i)] = 20.0 * rand();
            }
        }
        x[d.theta_plus] = -0.1;
        x[d.theta_minus] = 0.2;
        x[d.duration] = 0.3 + 0.05 * rand();
    }
    x[p.layout.step_length] = 0.3;
    x
}

#[test]
fn every_constraint_block_matches_central_differences() {
    let p = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 2, 3);
    let x = probe(&p);
    let w: Vec<f64> = (0..p.n_eq() + p.n_ineq())
        .map(|i| ((i % 7) as f64 - 3.0) * 0.1)
        .collect();
    // h = 1e-6: rows are O(1)–O(100) with smooth trigonometric dependence, so truncation is
    // ~1e-10 and rounding ~1e-8 relative; 1e-6 leaves a margin.
    let c = check_derivatives(&p, &x, &w, 1e-6);
    assert!(c.jacobian_max > 1.0, "{c:?}");
    assert!(c.gradient_error < 1e-6, "{c:?}");
    assert!(c.jacobian_error < 1e-6, "{c:?}");
    // The cost's Hessian is exact; the constraints' curvature is the solver's quasi-Newton part.
    let c = check_derivatives(&p, &x, &vec![0.0; w.len()], 1e-6);
    assert!(c.hessian_max > 1e-3 && c.hessian_error < 1e-6, "{c:?}");
}

#[test]
fn p1_has_the_expected_size_and_few_degrees_of_freedom() {
    let p = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 10, 5);
    let (n, m) = (p.n(), p.n_eq());
    eprintln!(
        "P1: {n} variables, {m} equalities, {} inequalities",
        p.n_ineq()
    );
    assert!(n > m, "more variables than equalities");
    assert!(n - m < 200, "{} degrees of freedom", n - m);
    let elements = p.quasi_newton_elements();
    assert_eq!(elements.len(), p.n_eq() + p.n_ineq());
    // Row labels: the first row is point 0's dynamics, the last equality row a virtual
    // constraint (OA's last point), the first inequality row a friction cone.
    assert_eq!(p.row_label(0), ("dynamics", 0));
    assert_eq!(p.row_label(m - 1).0, "virtual constraints");
    assert_eq!(p.row_label(m), ("friction", 0));
    assert_eq!(p.row_label(m + p.n_ineq() - 1).0, "impact admissibility");
}

/// Every row says where it belongs: the virtual constraints by point, derivative and output;
/// the touch-down speeds by name, with the option that sets them.
#[test]
fn rows_are_named_by_point_output_and_condition() {
    use gaitlab_planner::transcription::problem::{RowPlace, RowViolation};
    let p = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 10, 5);
    let named = |row: usize| {
        let (block, index) = p.row_label(row);
        let (place, offset, rows_there) = p.row_place(row).expect("every row has a place");
        let v = RowViolation {
            block,
            index,
            place: Some(place),
            offset,
            rows_there,
            amount: 1.0,
        };
        (place, v.to_string())
    };
    let first_output = (0..p.n_eq())
        .find(|&r| p.row_label(r).0 == "virtual constraints")
        .unwrap();
    let (place, text) = named(first_output);
    assert_eq!(
        place,
        RowPlace::Point {
            domain: Domain::FA,
            point: 0,
            last: 20
        }
    );
    assert_eq!(
        text,
        "virtual constraints at FA point 0 (0–20), y of x_b by 1.000e0"
    );
    // FA has 6 outputs: row 6 + 3 of the point is ẏ of its fourth output.
    assert!(named(first_output + 9).1.contains("ẏ of sw_ankle_x"));
    let (_, text) = named(p.n_eq() + p.n_ineq() - 2);
    assert_eq!(
        text,
        "impact admissibility: the swing toe landing at ≥ v_td at OA → FA (--touchdown-speed) by 1.000e0"
    );
    // A place of several rows says which.
    let (_, text) = named(0);
    assert_eq!(
        text,
        "dynamics at FA point 0 (0–20), equation of motion of q0 by 1.000e0"
    );
    let cones = (0..p.n_eq() + p.n_ineq())
        .find(|&r| p.row_label(r).0 == "impact admissibility")
        .unwrap();
    assert!(
        named(cones)
            .1
            .ends_with("friction cones, row 1 of 4 by 1.000e0"),
        "{}",
        named(cones).1
    );
}

/// FA and OA are fixed by their outputs (as many outputs plus held rows as coordinates), so
/// only UA has collocation defects: 4 per interval, on x_b and ẋ_b, over its N·UA_REFINEMENT
/// intervals.
#[test]
fn only_the_underactuated_domain_carries_collocation_defects() {
    use gaitlab_planner::transcription::layout::UA_REFINEMENT;
    let p = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 10, 5);
    let count = |name: &str| (0..p.n_eq()).filter(|&r| p.row_label(r).0 == name).count();
    let ua = 10 * UA_REFINEMENT;
    assert_eq!(count("UA x_b defects"), 4 * ua);
    // Held contacts: position and velocity of every held row at points 1..=2N of each domain.
    assert_eq!(count("held contacts"), 2 * (20 * 3 + 2 * ua * 2 + 20 * 4));
    // y, ẏ, ÿ of every output at every point (FA 6, UA 6, OA 5 outputs). FA's ẋ_b at its start
    // is kept: the toe strike's impulse may change ẋ_b, so OA's end no longer implies it.
    assert_eq!(
        count("virtual constraints"),
        3 * (21 * 6 + (2 * ua + 1) * 6 + 21 * 5)
    );
}

#[test]
fn the_seed_is_a_kinematically_consistent_walk() {
    use gaitlab_planner::seed::{seed, SeedShape};
    use gaitlab_sim::model::kinematics::Kinematics;
    use gaitlab_sim::topology::ContactPoint;
    use gaitlab_sim::VectorQ;
    let model = RobotModel::planar7();
    let p = GaitProblem::new(model.clone(), 0.2, -0.14, 10, 5);
    let x = seed(&p, &SeedShape::default());
    assert!(x.iter().all(|v| v.is_finite()));
    let (lo, hi) = p.bounds();
    let joints_inside = p.layout.domains.iter().all(|d| {
        (0..d.points.len())
            .all(|k| (3..9).all(|i| x[d.q(k, i)] >= lo[d.q(k, i)] && x[d.q(k, i)] <= hi[d.q(k, i)]))
    });
    assert!(joints_inside, "joint angles within limits");
    let q = |d: Domain, k: usize| {
        let dl = p.layout.domain(d);
        VectorQ::from_column_slice(&x[dl.points[k]..dl.points[k] + 9])
    };
    let at = |d: Domain, k: usize, c: ContactPoint| {
        let qq = q(d, k);
        Kinematics::new(&model, &qq, &VectorQ::zeros())
            .contact(&model, c)
            .p
    };
    // FA starts flat with the stance toe at the origin; the hip is at x_0.
    assert!(at(Domain::FA, 0, ContactPoint::StToe).norm() < 1e-9);
    assert!(at(Domain::FA, 0, ContactPoint::StHeel).y.abs() < 1e-9);
    assert!((q(Domain::FA, 0)[0] + 0.14).abs() < 1e-12);
    // The swing heel lands at the end of UA, the swing toe at the end of OA, at x = L.
    let (u_last, o_last) = (
        p.layout.domain(Domain::UA).last(),
        p.layout.domain(Domain::OA).last(),
    );
    assert!(at(Domain::UA, u_last, ContactPoint::SwHeel).y.abs() < 1e-9);
    let toe = at(Domain::OA, o_last, ContactPoint::SwToe);
    assert!(
        toe.y.abs() < 1e-9 && (toe.x - x[p.layout.step_length]).abs() < 1e-9,
        "{toe:?}"
    );
    // Least-squares torques of a slow walk stay well inside the limits.
    let umax = p
        .layout
        .domains
        .iter()
        .flat_map(|d| (0..d.points.len()).flat_map(move |k| (0..6).map(move |i| d.u(k, i))))
        .fold(0.0f64, |m, i| m.max(x[i].abs()));
    assert!(umax < 100.0, "max |u| = {umax}");
}

/// Largest dynamics-row residual (rows 0..9 of each point) in `domain`.
fn dynamics_residual(p: &GaitProblem, x: &[f64], domain: gaitlab_sim::Domain) -> f64 {
    use gaitlab_sim::model::derivatives::{point_residuals, PointVariables};
    let d = p.layout.domain(domain);
    (0..d.points.len())
        .map(|k| {
            let mut z = PointVariables::zeros();
            for j in 0..33 + d.n_rows {
                z[j] = x[d.points[k] + j];
            }
            let r = point_residuals(&p.model, domain.contacts(), &z);
            r.rows(0, 9).amax()
        })
        .fold(0.0, f64::max)
}

#[test]
fn the_simulated_seed_satisfies_the_underactuated_dynamics_the_kinematic_one_breaks() {
    use gaitlab_planner::seed::{seed, simulated_seed, SeedShape};
    use gaitlab_sim::Domain;
    let p = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 10, 5);
    let shape = SeedShape::for_problem(&p);
    let kinematic = seed(&p, &shape);
    let simulated = simulated_seed(&p, &shape).expect("the seed gait walks one step");
    let (k, s) = (
        dynamics_residual(&p, &kinematic, Domain::UA),
        dynamics_residual(&p, &simulated, Domain::UA),
    );
    eprintln!("UA dynamics residual: kinematic seed {k:.3e}, simulated seed {s:.3e}");
    assert!(
        k > 1.0,
        "the kinematic seed violates UA's zero dynamics: {k}"
    );
    assert!(s < 0.05 * k, "simulated {s} vs kinematic {k}");
}

/// Margins shrink the friction cones and the torque bounds, and nothing else: a friction row
/// μ n ∓ t moves by −m μ n (m μ n is m times half the sum of its cone's two rows), the torque
/// bounds scale by 1 − m, the other rows (but the impact cones) and bounds stay.
#[test]
fn margins_shrink_exactly_the_friction_cones_and_torque_bounds() {
    use gaitlab_planner::transcription::problem::Margins;
    let literal = Margins {
        friction: 0.0,
        torque: 0.0,
        joint: 0.0,
        knee: 0.0,
    };
    let mut plain = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 2, 3);
    plain.margins = literal;
    let mut kept = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 2, 3);
    kept.margins = Margins {
        friction: 0.2,
        torque: 0.1,
        ..literal
    };
    let mut x = probe(&plain);
    // Positive normal forces, so the cones' normal parts are non-zero.
    for d in &plain.layout.domains {
        for k in 0..d.points.len() {
            for l in [1, 3] {
                x[d.lambda(k, l)] = 100.0 + 10.0 * k as f64;
            }
        }
    }
    let m = plain.n_eq() + plain.n_ineq();
    let (mut g0, mut g1) = (vec![0.0; m], vec![0.0; m]);
    plain.constraints(&x, &mut g0);
    kept.constraints(&x, &mut g1);
    let mut friction_rows = 0;
    for i in 0..m {
        let label = plain.row_label(i).0;
        if label == "friction" {
            assert!(g1[i] < g0[i], "row {i}");
            friction_rows += 1;
        } else if label != "impact admissibility" {
            assert_eq!(g0[i], g1[i], "row {i} ({label})");
        }
    }
    assert!(friction_rows > 0);
    // The pair of rows of one cone: (μn − t) + (μn + t) = 2μn, so the shift is m·(their sum)/2.
    let first = (0..m)
        .find(|&i| plain.row_label(i).0 == "friction")
        .unwrap();
    let shift = g0[first] - g1[first];
    let pair = g0[first] + g0[first + 1];
    assert!(
        (shift - 0.2 * pair / 2.0).abs() < 1e-9 * pair.abs(),
        "{shift} vs {pair}"
    );
    assert!(pair > 0.0);
    let ((lo0, hi0), (lo1, hi1)) = (plain.bounds(), kept.bounds());
    let d = &plain.layout.domains[0];
    for i in 0..6 {
        let j = d.u(0, i);
        assert!((hi1[j] - 0.9 * hi0[j]).abs() < 1e-12 && (lo1[j] - 0.9 * lo0[j]).abs() < 1e-12);
    }
    let q = d.q(0, 3);
    assert_eq!((lo0[q], hi0[q]), (lo1[q], hi1[q]), "joint limits stay");
    // A joint margin moves every joint bound inward by exactly m, and nothing else.
    let mut inside = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 2, 3);
    inside.margins = Margins {
        joint: 0.05,
        ..literal
    };
    let (lo2, hi2) = inside.bounds();
    let joints: Vec<usize> = plain
        .layout
        .domains
        .iter()
        .flat_map(|d| (0..d.points.len()).flat_map(move |p| (3..9).map(move |i| d.q(p, i))))
        .collect();
    for j in 0..lo0.len() {
        if joints.contains(&j) {
            assert!(
                (lo2[j] - lo0[j] - 0.05).abs() < 1e-15 && (hi0[j] - hi2[j] - 0.05).abs() < 1e-15
            );
        } else {
            assert_eq!((lo0[j], hi0[j]), (lo2[j], hi2[j]), "bound {j}");
        }
    }
    let mut g2 = vec![0.0; m];
    inside.constraints(&x, &mut g2);
    assert_eq!(g0, g2, "a joint margin moves bounds only");
}

/// The default knee margin raises both knees' lower bounds at every point by exactly
/// `KNEE_MARGIN` and changes no other bound and no row; a joint margin above it takes over.
#[test]
fn the_knee_margin_raises_only_the_knees_lower_bounds() {
    use gaitlab_planner::transcription::layout::UA_REFINEMENT;
    use gaitlab_planner::transcription::problem::{Margins, KNEE_MARGIN};
    let mut default = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 2, 3);
    assert_eq!(default.margins.knee, KNEE_MARGIN);
    const { assert!(KNEE_MARGIN > 0.0) };
    let none = Margins {
        friction: 0.0,
        torque: 0.0,
        joint: 0.0,
        knee: 0.0,
    };
    // The knee margin alone against none at all.
    default.margins = Margins {
        knee: KNEE_MARGIN,
        ..none
    };
    let mut literal = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 2, 3);
    literal.margins = none;
    let ((lo0, hi0), (lo1, hi1)) = (literal.bounds(), default.bounds());
    let knees: Vec<usize> = literal
        .layout
        .domains
        .iter()
        .flat_map(|d| (0..d.points.len()).flat_map(move |p| [d.q(p, 4), d.q(p, 7)]))
        .collect();
    assert_eq!(knees.len(), 2 * (5 + (4 * UA_REFINEMENT + 1) + 5));
    for j in 0..lo0.len() {
        if knees.contains(&j) {
            assert!(
                (lo1[j] - lo0[j] - KNEE_MARGIN).abs() < 1e-15,
                "knee bound {j}"
            );
            assert_eq!(hi0[j], hi1[j]);
        } else {
            assert_eq!((lo0[j], hi0[j]), (lo1[j], hi1[j]), "bound {j}");
        }
    }
    let x = probe(&literal);
    let m = literal.n_eq() + literal.n_ineq();
    let (mut g0, mut g1) = (vec![0.0; m], vec![0.0; m]);
    literal.constraints(&x, &mut g0);
    default.constraints(&x, &mut g1);
    assert_eq!(g0, g1);
    let mut wide = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 2, 3);
    wide.margins = Margins {
        joint: 0.1,
        ..Margins::default()
    };
    let (lo2, _) = wide.bounds();
    assert!(knees.iter().all(|&j| (lo2[j] - lo0[j] - 0.1).abs() < 1e-15));
}

/// The swing heel's clearance margin moves exactly FA's swing-heel rows (one per FA point) by
/// −`swing_heel_clearance` and no other row.
#[test]
fn the_swing_heel_clearance_shifts_only_fas_swing_heel_rows() {
    let default = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 2, 3);
    assert!(default.swing_heel_clearance > 0.0);
    let mut literal = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 2, 3);
    literal.swing_heel_clearance = 0.0;
    let x = probe(&literal);
    let m = literal.n_eq() + literal.n_ineq();
    let (mut g0, mut g1) = (vec![0.0; m], vec![0.0; m]);
    literal.constraints(&x, &mut g0);
    default.constraints(&x, &mut g1);
    let moved: Vec<usize> = (0..m).filter(|&i| g0[i] != g1[i]).collect();
    assert_eq!(moved.len(), 5, "one row per FA point: {moved:?}");
    for &i in &moved {
        assert_eq!(literal.row_label(i).0, "clearance");
        assert!((g0[i] - g1[i] - default.swing_heel_clearance).abs() < 1e-15);
    }
    assert_eq!(literal.bounds(), default.bounds());
}

/// planar7's defaults are SPEC §7's constants exactly; a robot twice planar7's size (every
/// length doubled) gets twice the lengths and √2 times the durations (pendulum time √(ℓ/g)).
#[test]
fn size_dependent_defaults_scale_with_the_robot() {
    use gaitlab_planner::transcription::problem::{
        ScaledDefaults, DURATION_BOUNDS, STEP_LENGTH_BOUNDS, TOE_CLEARANCE, X0,
    };
    let planar7 = ScaledDefaults::for_robot(&RobotModel::planar7());
    assert_eq!(planar7.x0, X0);
    assert_eq!(planar7.toe_clearance, TOE_CLEARANCE);
    assert_eq!(planar7.step_length_bounds, STEP_LENGTH_BOUNDS);
    assert_eq!(planar7.duration_bounds.fa, DURATION_BOUNDS.fa);
    let mut big = RobotModel::planar7();
    big.thigh.length *= 2.0;
    big.shank.length *= 2.0;
    for p in [&mut big.foot.heel, &mut big.foot.toe] {
        p[0] *= 2.0;
        p[1] *= 2.0;
    }
    let d = ScaledDefaults::for_robot(&big);
    assert!((d.length_scale - 2.0).abs() < 1e-12, "{}", d.length_scale);
    assert!(
        (d.time_scale - 2f64.sqrt()).abs() < 1e-12,
        "{}",
        d.time_scale
    );
    assert!((d.x0 - 2.0 * X0).abs() < 1e-12);
    assert!((d.toe_clearance - 2.0 * TOE_CLEARANCE).abs() < 1e-12);
    assert!((d.duration_bounds.ua[1] - 2f64.sqrt() * DURATION_BOUNDS.ua[1]).abs() < 1e-12);
    let p = GaitProblem::new(big, 0.2, d.x0, 2, 5);
    assert_eq!(p.toe_clearance, d.toe_clearance);
    assert_eq!(p.step_length_bounds, d.step_length_bounds);
}
