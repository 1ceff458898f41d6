//! Closed-loop and hybrid-simulator checks that need no planned gait.
#![allow(non_snake_case)]

use gaitlab_sim::control::outputs::{
    evaluate_outputs, output_names, phase_variable, tracks_global_position, DesiredPosition,
    DomainOutputs,
};
use gaitlab_sim::files::gait::{Gait, StoredOutputs, StoredState, GAIT_SCHEMA};
use gaitlab_sim::hybrid::{simulate, InitialCondition, SimOptions, SimResult};
use gaitlab_sim::model::dynamics::{actuate, mass_matrix_and_bias};
use gaitlab_sim::model::kinematics::Kinematics;
use gaitlab_sim::model::reset::{project_onto_held, reset_map, Impact};
use gaitlab_sim::topology::PerDomain;
use gaitlab_sim::topology::{Axis, Domain};
use gaitlab_sim::topology::{Body, ContactPoint};
use gaitlab_sim::{RobotModel, VectorQ};

/// A configuration with the stance toe at the origin, the stance foot at pitch `foot_pitch`.
fn configuration(
    m: &RobotModel,
    torso: f64,
    st: [f64; 2],
    foot_pitch: f64,
    sw: [f64; 3],
) -> VectorQ {
    let ankle = foot_pitch - torso - st[0] - st[1];
    let mut q =
        VectorQ::from_column_slice(&[0.0, 0.0, torso, st[0], st[1], ankle, sw[0], sw[1], sw[2]]);
    let toe = Kinematics::new(m, &q, &VectorQ::zeros())
        .contact(m, ContactPoint::StToe)
        .p;
    q[0] = -toe.x;
    q[1] = -toe.y;
    q
}

/// Desired outputs whose Bézier rows start `offset` away from h_c(q0) and rise by `slope`
/// over the phase range [θ(q0) − 0.02, θ(q0) + 0.3].
fn outputs_near(m: &RobotModel, d: Domain, q0: &VectorQ, offset: f64, slope: f64) -> DomainOutputs {
    let theta = phase_variable(m, q0);
    let rows = output_names(d).len() - tracks_global_position(d) as usize;
    let mut probe = DomainOutputs {
        theta_plus: theta - 0.02,
        theta_minus: theta + 0.3,
        alpha: vec![vec![0.0; 6]; rows],
        planned_torques: None,
    };
    let xd = DesiredPosition {
        x: 0.0,
        dx: 0.0,
        ddx: 0.0,
    };
    let hc = evaluate_outputs(m, d, &probe, q0, &VectorQ::zeros(), &xd).y;
    let skip = tracks_global_position(d) as usize;
    for (i, row) in probe.alpha.iter_mut().enumerate() {
        for (k, a) in row.iter_mut().enumerate() {
            *a = hc[i + skip] + offset + slope * k as f64 / 5.0;
        }
    }
    probe
}

fn gait_with(
    m: &RobotModel,
    d: Domain,
    outputs: DomainOutputs,
    q0: &VectorQ,
    x0: f64,
    speed: f64,
) -> Gait {
    let stored = |d: Domain, o: DomainOutputs| StoredOutputs {
        names: output_names(d)[tracks_global_position(d) as usize..]
            .iter()
            .map(|s| s.to_string())
            .collect(),
        outputs: o,
    };
    let mut all =
        [Domain::FA, Domain::UA, Domain::OA].map(|k| stored(k, outputs_near(m, k, q0, 0.0, 0.0)));
    all[d as usize] = stored(d, outputs);
    let [fa, ua, oa] = all;
    Gait {
        schema: GAIT_SCHEMA.into(),
        robot: m.clone(),
        speed,
        x0,
        step_length: 0.3,
        durations: PerDomain {
            fa: 0.5,
            ua: 0.5,
            oa: 0.5,
        },
        outputs: PerDomain { fa, ua, oa },
        initial_state: StoredState {
            q: q0.as_slice().to_vec(),
            dq: vec![0.0; 9],
        },
        planner: None,
        verification: None,
    }
}

fn first_domain_rows(r: &SimResult, d: Domain) -> Vec<&gaitlab_sim::hybrid::TraceRow> {
    r.trace
        .iter()
        .take_while(|row| row.domain == d && row.step == 0)
        .collect()
}

/// Solution of ÿ = −K_p y − K_d ẏ with K_p = 225, K_d = 15 (ζ = 0.5, ω_n = 15).
fn analytic(y0: f64, dy0: f64, t: f64) -> f64 {
    let (a, wd) = (7.5, (225.0f64 - 56.25).sqrt());
    (-a * t).exp() * (y0 * (wd * t).cos() + (dy0 + a * y0) / wd * (wd * t).sin())
}

fn closed_loop_run(d: Domain) -> (RobotModel, SimResult) {
    let m = RobotModel::planar7();
    let foot = if d == Domain::UA { 0.2 } else { 0.0 };
    let q0 = configuration(&m, 0.05, [-0.25, 0.3], foot, [0.35, 0.5, -0.3]);
    let dq0 = project_onto_held(
        &m,
        d,
        &q0,
        &(VectorQ::from_column_slice(&[0.1, 0.0, 0.2, -0.3, 0.1, 0.0, 0.5, -0.4, 0.2]) * 0.2),
    )
    .unwrap();
    let outputs = outputs_near(&m, d, &q0, 0.005, 0.05);
    let gait = gait_with(&m, d, outputs, &q0, q0[0] - 0.01, 0.0);
    let init = InitialCondition {
        t: 0.0,
        q: q0,
        dq: dq0,
        domain: d,
    };
    let opts = SimOptions {
        steps: 1,
        atol: 1e-12,
        rtol: 1e-12,
        max_step: 0.005,
        ..SimOptions::default()
    };
    (m, simulate(&gait, &init, &opts))
}

#[test]
fn closed_loop_outputs_follow_the_linear_error_dynamics_in_every_domain() {
    for d in Domain::ALL {
        let (_, r) = closed_loop_run(d);
        let rows = first_domain_rows(&r, d);
        let first = rows[0];
        let last = rows.last().unwrap();
        assert!(
            last.t > 0.25,
            "{d}: domain ended at {} ({:?})",
            last.t,
            r.termination
        );
        assert!(
            first.y.iter().any(|y| y.abs() > 0.004),
            "{d}: the run starts with an error"
        );
        let mut worst: f64 = 0.0;
        for row in &rows {
            for i in 0..first.y.len() {
                let e = (row.y[i] - analytic(first.y[i], first.dy[i], row.t - first.t)).abs();
                worst = worst.max(e);
            }
        }
        eprintln!(
            "{d}: {} samples over {:.3} s, worst |y − y_analytic| = {worst:.2e}",
            rows.len(),
            last.t
        );
        assert!(
            worst <= 1e-6,
            "{d}: worst deviation from the analytic solution {worst:e}"
        );
    }
}

#[test]
fn every_trace_row_satisfies_the_constrained_dynamics() {
    for d in Domain::ALL {
        let (m, r) = closed_loop_run(d);
        for row in first_domain_rows(&r, d) {
            let kin = Kinematics::new(&m, &row.q, &row.dq);
            let (M, c) = mass_matrix_and_bias(&m, &kin);
            let u = gaitlab_sim::VectorU::from_column_slice(&row.u);
            let mut residual = M * row.ddq + c - actuate(&u);
            for r in d.contacts().rows {
                let k = (r.axis == Axis::Z) as usize;
                let lam = row.lambda[2 * r.point as usize + k];
                residual -= kin.contact(&m, r.point).J.row(k).transpose() * lam;
                let acc = kin.contact(&m, r.point);
                assert!(((acc.J * row.ddq + acc.Jdot_qdot)[k]).abs() < 1e-8);
            }
            assert!(
                residual.abs().max() < 1e-8,
                "{d} at t = {}: {residual}",
                row.t
            );
        }
    }
}

/// A link's COM (x, z), mass and inertia about its COM.
type LinkPoints = (f64, f64, f64, f64);

/// Independent link COMs (x, z) and the heel of the swing foot, for the pendulum reference.
fn rigid_points(m: &RobotModel, q: &VectorQ) -> (Vec<LinkPoints>, (f64, f64)) {
    let kin = Kinematics::new(m, q, &VectorQ::zeros());
    let bodies = Body::ALL
        .iter()
        .map(|&b| {
            let p = kin.com(m, b).p;
            let (mass, inertia) = gaitlab_sim::model::kinematics::body_inertia(m, b);
            (p.x, p.y, mass, inertia)
        })
        .collect();
    let heel = kin.contact(m, ContactPoint::SwHeel).p;
    (bodies, (heel.x, heel.y))
}

#[test]
fn heel_strike_of_a_rigid_pendulum_is_located_to_a_nanosecond() {
    // UA with the joints held where they are is one rigid body pivoting on the stance toe:
    // I_P δ̈ = Σ m g (r_x cos δ + r_z sin δ). Its heel-strike time, computed here
    // independently, is where the simulator must place the UA → OA guard.
    let m = RobotModel::planar7();
    let q0 = configuration(&m, 0.0, [0.2, 0.1], 0.3, [-0.3, 0.1, -0.2]);
    let (bodies, heel) = rigid_points(&m, &q0);
    assert!(
        heel.1 > 0.005 && heel.0 > 0.05,
        "swing heel ahead and above ground: {heel:?}"
    );
    let omega0 = 0.4;
    // Rigid rotation about the toe at the origin: v = ω (r_z, −r_x), θ̇_b = ω, joints still.
    let dq0 = VectorQ::from_column_slice(&[
        omega0 * q0[1],
        -omega0 * q0[0],
        omega0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
        0.0,
    ]);
    let mut outputs = outputs_near(&m, Domain::UA, &q0, 0.0, 0.0);
    outputs.theta_minus = outputs.theta_plus + 0.4;
    let gait = gait_with(&m, Domain::UA, outputs, &q0, 0.0, 0.2);
    let init = InitialCondition {
        t: 0.0,
        q: q0,
        dq: dq0,
        domain: Domain::UA,
    };
    let opts = SimOptions {
        steps: 1,
        atol: 1e-12,
        rtol: 1e-12,
        max_step: 0.005,
        ..SimOptions::default()
    };
    let r = simulate(&gait, &init, &opts);
    let t_sim = r.steps[0].switch_times[0];

    let g = m.gravity;
    let ip: f64 = bodies
        .iter()
        .map(|b| b.2 * (b.0 * b.0 + b.1 * b.1) + b.3)
        .sum();
    let acc = |d: f64| {
        bodies
            .iter()
            .map(|b| b.2 * g * (b.0 * d.cos() + b.1 * d.sin()))
            .sum::<f64>()
            / ip
    };
    let height = |d: f64| -heel.0 * d.sin() + heel.1 * d.cos();
    let rk4 = |(d, w): (f64, f64), h: f64| {
        let k1 = (w, acc(d));
        let k2 = (w + 0.5 * h * k1.1, acc(d + 0.5 * h * k1.0));
        let k3 = (w + 0.5 * h * k2.1, acc(d + 0.5 * h * k2.0));
        let k4 = (w + h * k3.1, acc(d + h * k3.0));
        (
            d + h / 6.0 * (k1.0 + 2.0 * k2.0 + 2.0 * k3.0 + k4.0),
            w + h / 6.0 * (k1.1 + 2.0 * k2.1 + 2.0 * k3.1 + k4.1),
        )
    };
    let (h, mut t, mut s) = (1e-4, 0.0, (0.0, omega0));
    while height(rk4(s, h).0) > 0.0 {
        s = rk4(s, h);
        t += h;
    }
    let (mut lo, mut hi) = (0.0, h);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if height(rk4(s, mid).0) > 0.0 {
            lo = mid
        } else {
            hi = mid
        }
    }
    let t_ref = t + lo;
    assert!(t_ref > 0.05, "the pendulum falls for a while: {t_ref}");
    eprintln!(
        "heel strike: simulator {t_sim:.12} s, pendulum {t_ref:.12} s, Δ = {:.2e} s",
        t_sim - t_ref
    );
    assert!(
        (t_sim - t_ref).abs() < 1e-9,
        "simulator {t_sim}, pendulum {t_ref}, Δ = {:e}",
        t_sim - t_ref
    );

    // The impact rows in the trace: pre and post at the same time, related by the reset map.
    let k = r
        .trace
        .iter()
        .position(|row| row.domain == Domain::OA)
        .unwrap();
    let (pre, post) = (&r.trace[k - 1], &r.trace[k]);
    assert_eq!(pre.t, post.t);
    assert_eq!(pre.domain, Domain::UA);
    let expected = reset_map(&m, Impact::HeelStrike, &pre.q, &pre.dq).unwrap();
    assert!((post.dq - expected.dq_plus).abs().max() < 1e-12);
    assert_eq!(post.q, pre.q);
}

/// Leg joint angles (hip, knee ≥ 0, ankle) reaching a foot whose point `local` is at `world` with
/// pitch `pitch`, from a hip at `hip` with the torso upright.
fn leg_ik(m: &RobotModel, hip: [f64; 2], world: [f64; 2], local: [f64; 2], pitch: f64) -> [f64; 3] {
    let r = |phi: f64, v: [f64; 2]| {
        [
            v[0] * phi.cos() + v[1] * phi.sin(),
            -v[0] * phi.sin() + v[1] * phi.cos(),
        ]
    };
    let off = r(pitch, local);
    let ankle = [world[0] - off[0], world[1] - off[1]];
    let (l1, l2) = (m.thigh.length, m.shank.length);
    let d = [ankle[0] - hip[0], ankle[1] - hip[1]];
    let dist = (d[0] * d[0] + d[1] * d[1]).sqrt();
    let knee = ((dist * dist - l1 * l1 - l2 * l2) / (2.0 * l1 * l2))
        .clamp(-1.0, 1.0)
        .acos();
    let thigh = (-d[0]).atan2(-d[1]) - (l2 * knee.sin()).atan2(l1 + l2 * knee.cos());
    [thigh, knee, pitch - thigh - knee]
}

/// A double-support state at rest on OA's desired outputs.
struct OaCase {
    q: VectorQ,
    outputs: DomainOutputs,
    xd: DesiredPosition,
}

impl OaCase {
    /// The paper's controller at this state with `m`'s limits and the default gains.
    fn control(
        &self,
        m: &RobotModel,
        solver: gaitlab_sim::control::controller::TorqueSolver,
    ) -> gaitlab_sim::Result<gaitlab_sim::control::controller::ControlOutput> {
        use gaitlab_sim::control::controller::{control_with, Gains};
        let dq = VectorQ::zeros();
        control_with(
            m,
            Domain::OA,
            &self.outputs,
            Gains::default(),
            solver,
            &self.q,
            &dq,
            &self.xd,
        )
    }
}

/// Double support: the stance foot rolling on its toe at the origin, the swing heel down ahead.
fn oa_case(m: &RobotModel) -> OaCase {
    let hip = [0.07, 0.80];
    let st = leg_ik(m, hip, [0.0, 0.0], m.foot.toe, 0.35);
    let sw = leg_ik(m, hip, [0.14, 0.0], m.foot.heel, -0.2);
    let q0 = VectorQ::from_column_slice(&[
        hip[0], hip[1], 0.0, st[0], st[1], st[2], sw[0], sw[1], sw[2],
    ]);
    let kin = Kinematics::new(m, &q0, &VectorQ::zeros());
    assert!(
        kin.contact(m, ContactPoint::StToe).p.norm() < 1e-9
            && kin.contact(m, ContactPoint::SwHeel).p.y.abs() < 1e-9
    );
    // At rest, on the desired outputs: a static double support with the weight on both feet.
    let outputs = outputs_near(m, Domain::OA, &q0, 0.0, 0.0);
    let xd = DesiredPosition {
        x: q0[0],
        dx: 0.0,
        ddx: 0.0,
    };
    OaCase { q: q0, outputs, xd }
}

#[test]
fn torque_qp_equals_the_minimum_norm_solution_when_no_limit_binds() {
    use gaitlab_sim::control::controller::TorqueSolver;
    let m = RobotModel::planar7();
    let case = oa_case(&m);
    let mn = case.control(&m, TorqueSolver::MinimumNorm).unwrap();
    let qp = case.control(&m, TorqueSolver::Qp).unwrap();
    let limits = m.torque_limits_u();
    assert!(
        mn.u.iter().zip(limits).all(|(u, l)| u.abs() < 0.9 * l),
        "no limit binds: {:?}",
        mn.u
    );
    let margin = gaitlab_sim::model::domain::cone_margin(
        Domain::OA.contacts(),
        mn.dynamics.lambda.as_slice(),
        m.friction_coefficient,
    );
    assert!(margin > 1.0, "no cone binds: {margin}");
    // clarabel's default tolerances are 1e-8 relative; torques are O(10–100) N·m.
    assert!((qp.u - mn.u).abs().max() < 1e-5, "{:?} vs {:?}", qp.u, mn.u);
}

#[test]
fn torque_qp_keeps_tightened_limits_and_the_exact_linearization() {
    use gaitlab_sim::control::controller::TorqueSolver;
    let case = oa_case(&RobotModel::planar7());
    let base = case
        .control(&RobotModel::planar7(), TorqueSolver::MinimumNorm)
        .unwrap();
    let peak = base.u.amax();
    let mut binding = 0;
    for shrink in [0.99, 0.97, 0.95, 0.9, 0.8] {
        let mut m = RobotModel::planar7();
        let l = shrink * peak;
        m.torque_limits = gaitlab_sim::model::robot::PerJoint {
            hip: l,
            knee: l,
            ankle: l,
        };
        match case.control(&m, TorqueSolver::Qp) {
            Ok(c) => {
                assert!(c.u.amax() <= l * (1.0 + 1e-6), "limit {l}: {:?}", c.u);
                assert!(
                    c.u.norm() >= base.u.norm() - 1e-6,
                    "the minimum-norm solution is the unconstrained optimum"
                );
                // Still ÿ = −K_p y − K_d ẏ: the QP only moves u along A's null space.
                let ddy = c.outputs.H * c.dynamics.ddq + c.outputs.drift;
                for i in 0..c.outputs.n {
                    let v = -225.0 * c.outputs.y[i] - 15.0 * c.outputs.dy[i];
                    assert!(
                        (ddy[i] - v).abs() < 1e-5 * (1.0 + v.abs()),
                        "output {i}: {} vs {v}",
                        ddy[i]
                    );
                }
                binding += 1;
            }
            Err(e) => assert!(
                matches!(e, gaitlab_sim::SimError::TorqueQpInfeasible { .. }),
                "{e}"
            ),
        }
    }
    assert!(binding > 0, "some tightened limit is feasible and binds");
}

#[test]
fn a_hip_push_obeys_the_impulse_balance_with_contacts_held() {
    use gaitlab_sim::hybrid::Push;
    let m = RobotModel::planar7();
    let q0 = configuration(&m, 0.05, [-0.25, 0.3], 0.0, [0.35, 0.5, -0.3]);
    let gait = gait_with(
        &m,
        Domain::FA,
        outputs_near(&m, Domain::FA, &q0, 0.0, 0.0),
        &q0,
        q0[0],
        0.0,
    );
    let init = InitialCondition {
        t: 0.0,
        q: q0,
        dq: VectorQ::zeros(),
        domain: Domain::FA,
    };
    let push = Push {
        time: 0.1,
        impulse: [4.0, -2.0],
    };
    let opts = SimOptions {
        steps: 1,
        pushes: vec![push],
        ..SimOptions::default()
    };
    let r = simulate(&gait, &init, &opts);
    let k = r
        .trace
        .windows(2)
        .position(|w| w[0].t == push.time && w[1].t == push.time)
        .expect("pre- and post-push rows");
    let (pre, post) = (&r.trace[k], &r.trace[k + 1]);
    assert_eq!(pre.q, post.q);
    let kin = Kinematics::new(&m, &post.q, &post.dq);
    let (M, _) = mass_matrix_and_bias(&m, &kin);
    let mut force = M * (post.dq - pre.dq);
    force[0] -= push.impulse[0];
    force[1] -= push.impulse[1];
    // What is left must be a contact impulse J_hᵀ δF; and the held rows stay at rest.
    let rows = Domain::FA.contacts().rows;
    let jt = nalgebra::DMatrix::from_fn(9, rows.len(), |i, j| {
        let r = rows[j];
        kin.contact(&m, r.point).J[((r.axis == Axis::Z) as usize, i)]
    });
    let impulse = jt
        .clone()
        .svd(true, true)
        .solve(
            &nalgebra::DVector::from_column_slice(force.as_slice()),
            1e-12,
        )
        .unwrap();
    let residual = &jt * &impulse - nalgebra::DVector::from_column_slice(force.as_slice());
    assert!(residual.amax() < 1e-9, "{residual}");
    for r in rows {
        let v = kin.contact(&m, r.point).velocity(&post.dq)[(r.axis == Axis::Z) as usize];
        assert!(v.abs() < 1e-10, "{:?} moves at {v}", r.point);
    }
    assert!(post.dq[0] - pre.dq[0] > 0.01, "the hip is pushed forward");
}

/// A step down of 0.2 mm where the feet land: the swing heel strikes on the lowered ground, the
/// landing foot is placed on it, and the next steps stand on it. (The shipped P1 has no margins
/// for it: measured, a step down of 0.5 mm makes OA's decoupling matrix singular in the first
/// step, the heel landing late on a stance leg near its knee margin.)
#[test]
fn a_ground_offset_is_where_the_feet_land() {
    const LEVEL: f64 = -0.0002;
    use gaitlab_sim::hybrid::{simulate, InitialCondition, SimOptions};
    let gait = shipped_p1();
    let m = &gait.robot;
    let opts = SimOptions {
        steps: 3,
        ground_offset: LEVEL,
        ..SimOptions::default()
    };
    let run = simulate(&gait, &InitialCondition::from_gait(&gait, 0.0), &opts);
    assert_eq!(run.steps_completed(), 3, "{:?}", run.termination);
    let height = |row: &gaitlab_sim::hybrid::TraceRow, c: ContactPoint| {
        Kinematics::new(m, &row.q, &row.dq).contact(m, c).p.y
    };
    // In step 0's OA the swing heel is held where it struck: on the raised ground.
    let oa = run
        .trace
        .iter()
        .find(|r| r.step == 0 && r.domain == Domain::OA)
        .unwrap();
    assert!((height(oa, ContactPoint::SwHeel) - LEVEL).abs() < 1e-9);
    // From step 1 on, the stance foot (the foot that landed) stands on it, flat.
    for row in run
        .trace
        .iter()
        .filter(|r| r.step >= 1 && r.domain == Domain::FA)
    {
        for c in [ContactPoint::StHeel, ContactPoint::StToe] {
            assert!(
                (height(row, c) - LEVEL).abs() < 1e-8,
                "{c:?} at t = {}",
                row.t
            );
        }
    }
    // Step 0's stance foot stayed on z = 0.
    let fa = run.trace.iter().find(|r| r.step == 0).unwrap();
    assert!(height(fa, ContactPoint::StHeel).abs() < 1e-9);
}

/// A written trace reads back to the same samples, bit for bit.
#[test]
fn a_trace_round_trips_through_its_csv() {
    use gaitlab_sim::files::trace::{parse_trace_csv, trace_csv};
    let gait = shipped_p1();
    let opts = SimOptions {
        steps: 1,
        ..SimOptions::default()
    };
    let run = simulate(&gait, &InitialCondition::from_gait(&gait, 0.01), &opts);
    let back = parse_trace_csv(&trace_csv(&run.trace)).expect("our own trace reads");
    assert_eq!(back.len(), run.trace.len());
    for (a, b) in run.trace.iter().zip(&back) {
        assert_eq!((a.t, a.step, a.domain), (b.t, b.step, b.domain));
        assert_eq!((a.q, a.dq, a.ddq), (b.q, b.dq, b.ddq));
        assert_eq!((a.u, a.lambda), (b.u, b.lambda));
        assert_eq!((&a.y, &a.dy), (&b.y, &b.dy));
    }
    assert!(parse_trace_csv("t,step\n1,2\n").is_err());
}

#[test]
fn the_closed_loop_acceleration_equals_the_controllers_in_every_domain() {
    use gaitlab_sim::control::controller::{
        closed_loop_acceleration, control_with, Gains, TorqueSolver,
    };
    let m = RobotModel::planar7();
    let gains = Gains::default();
    // Both are solutions of well-conditioned systems in double precision (κ ≲ 1e4, so they
    // agree to ~1e-12 |q̈|); the QP's equality rows hold to clarabel's 1e-8 relative accuracy.
    let check = |d: Domain,
                 q: &VectorQ,
                 dq: &VectorQ,
                 o: &DomainOutputs,
                 xd: &DesiredPosition,
                 solver: TorqueSolver,
                 tol: f64| {
        let fast = closed_loop_acceleration(&m, d, o, gains, q, dq, xd).unwrap();
        let full = control_with(&m, d, o, gains, solver, q, dq, xd).unwrap();
        let ddq = full.dynamics.ddq;
        assert!(ddq.norm() > 1e-3, "a non-trivial q̈: {ddq}");
        let err = (fast - ddq).norm();
        assert!(
            err < tol * (1.0 + ddq.norm()),
            "{d} {solver:?}: {fast} vs {ddq}"
        );
    };
    for (k, d) in Domain::ALL.into_iter().enumerate() {
        for trial in 0..20 {
            let a = (k * 20 + trial) as f64;
            let q = configuration(
                &m,
                0.05 + 0.1 * (0.7 * a).sin(),
                [-0.25 + 0.1 * (1.3 * a).cos(), 0.3 + 0.1 * (0.4 * a).sin()],
                if d == Domain::UA { 0.2 } else { 0.0 },
                [0.35, 0.5 + 0.1 * (2.1 * a).cos(), -0.3],
            );
            let dq = VectorQ::from_fn(|i, _| 0.5 * ((i as f64 + 1.0) * (a + 0.3)).sin());
            let outputs = outputs_near(&m, d, &q, 0.01, 0.1);
            let xd = DesiredPosition {
                x: q[0] - 0.02,
                dx: 0.3,
                ddx: -0.1,
            };
            check(d, &q, &dq, &outputs, &xd, TorqueSolver::MinimumNorm, 1e-9);
        }
    }
    // The torque QP changes the internal force only, not the motion (static double support,
    // where it is feasible).
    let case = oa_case(&m);
    let o = DomainOutputs {
        alpha: case
            .outputs
            .alpha
            .iter()
            .map(|r| r.iter().map(|a| a + 0.01).collect())
            .collect(),
        ..case.outputs
    };
    let dq = VectorQ::zeros();
    check(
        Domain::OA,
        &case.q,
        &dq,
        &o,
        &case.xd,
        TorqueSolver::Qp,
        1e-5,
    );
}

/// x̄_d's blend at and just past its end, σ = 1: up to σ = 1 + 1e-9 it is the blend's left limit
/// (x and ẋ those of x_d, ẍ with the blend's 6e/half² jump still in it), beyond that x_d itself.
#[test]
fn the_blend_ends_at_sigma_one_up_to_rounding() {
    use gaitlab_sim::control::outputs::DesiredPosition;
    use gaitlab_sim::hybrid::ModifiedPosition;
    let m = ModifiedPosition {
        t0: 0.3,
        e0: 0.01,
        de0: 0.02,
        half: 0.04,
    };
    let base = DesiredPosition {
        x: 1.0,
        dx: 0.2,
        ddx: 0.0,
    };
    let e = m.e0 + m.de0 * m.half;
    let jump = 6.0 * e / (m.half * m.half);
    for sigma in [1.0, 1.0 + 1e-12, 1.0 + 5e-10] {
        let d = m.apply(base, m.t0 + sigma * m.half);
        assert!(
            (d.x - base.x).abs() < 1e-12 && (d.dx - base.dx).abs() < 1e-9,
            "{d:?}"
        );
        assert!(
            (d.ddx - jump).abs() < 1e-6 * jump,
            "σ = {sigma}: {} against {jump}",
            d.ddx
        );
    }
    let after = m.apply(base, m.t0 + (1.0 + 1e-6) * m.half);
    assert_eq!((after.x, after.dx, after.ddx), (base.x, base.dx, base.ddx));
}

/// The step that ends at x̄_d's blend end is accepted at once: on the shipped P1's orbit every OA
/// of 40 steps takes the same samples (measured 12). When that step's last stage fell on x_d's
/// side of the blend's end by rounding, its error estimate was 10–90 times the tolerance, and
/// 6 of the 40 OAs took 20 samples, shrinking toward the blend's end.
#[test]
fn every_oa_on_the_orbit_takes_the_same_samples() {
    let gait = shipped_p1();
    let opts = SimOptions {
        steps: 40,
        ..SimOptions::default()
    };
    let run = simulate(&gait, &InitialCondition::from_gait(&gait, 0.0), &opts);
    assert_eq!(run.steps_completed(), 40);
    let counts: Vec<usize> = (0..40)
        .map(|k| {
            run.trace
                .iter()
                .filter(|r| r.step == k && r.domain == Domain::OA)
                .count()
        })
        .collect();
    let (lo, hi) = (counts.iter().min().unwrap(), counts.iter().max().unwrap());
    assert!(hi - lo <= 1, "OA samples per step: {counts:?}");
}

/// The shipped P1 gait (`gaits/p1-planar7-v0.20.json`).
fn shipped_p1() -> Gait {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../gaits/p1-planar7-v0.20.json"
    );
    Gait::from_file(std::path::Path::new(path)).unwrap()
}
