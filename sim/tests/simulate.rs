//! Closed-loop and hybrid-simulator checks that need no planned gait.
#![allow(non_snake_case)]

use gaitlab_sim::domain::{Axis, Domain};
use gaitlab_sim::dynamics::{actuate, mass_matrix_and_bias};
use gaitlab_sim::gait::{Gait, PerDomain, StoredOutputs, StoredState, GAIT_SCHEMA};
use gaitlab_sim::kinematics::{Body, ContactPoint, Kinematics};
use gaitlab_sim::outputs::{
    evaluate_outputs, output_names, phase_variable, tracks_global_position, DesiredPosition,
    DomainOutputs,
};
use gaitlab_sim::reset::{project_onto_held, reset_map, Impact};
use gaitlab_sim::simulate::{simulate, InitialCondition, SimOptions, SimResult};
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
    }
}

fn first_domain_rows(r: &SimResult, d: Domain) -> Vec<&gaitlab_sim::simulate::TraceRow> {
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

/// Independent link COMs (x, z) and the heel of the swing foot, for the pendulum reference.
fn rigid_points(m: &RobotModel, q: &VectorQ) -> (Vec<(f64, f64, f64, f64)>, (f64, f64)) {
    let kin = Kinematics::new(m, q, &VectorQ::zeros());
    let bodies = Body::ALL
        .iter()
        .map(|&b| {
            let p = kin.com(m, b).p;
            let (mass, inertia) = gaitlab_sim::kinematics::body_inertia(m, b);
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
