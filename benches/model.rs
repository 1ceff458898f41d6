//! Model benches: M + c + contact kinematics, constrained dynamics per domain, reset maps and
//! the exact-derivative calls. States are built once, outside the timed closures.

use std::hint::black_box;

use criterion::{criterion_group, criterion_main, Criterion};
use gaitlab::sim::model::derivatives;
use gaitlab::sim::model::derivatives::{
    contact_derivatives, point, point_residual_hvp, point_residual_jacobian, PointResiduals,
    PointVariables, VelocityKinematics,
};
use gaitlab::sim::model::dynamics::{constrained_dynamics, mass_matrix_and_bias};
use gaitlab::sim::model::reset::{reset_map, Impact};
use gaitlab::sim::{ContactPoint, Domain, Kinematics, RobotModel, VectorQ, VectorU};

fn state() -> (VectorQ, VectorQ, VectorU) {
    let q = VectorQ::from_column_slice(&[0.05, 0.84, 0.04, -0.35, 0.25, 0.1, 0.3, 0.45, -0.2]);
    let dq = VectorQ::from_column_slice(&[0.3, -0.05, 0.1, 0.8, -0.6, 0.2, -1.2, 1.5, 0.4]);
    let u = VectorU::from_column_slice(&[10.0, -20.0, 5.0, 3.0, 8.0, -2.0]);
    (q, dq, u)
}

fn bench_model(c: &mut Criterion) {
    let m = RobotModel::planar7();
    let (q, dq, u) = state();
    c.bench_function("M + c + 4 contact Jacobians", |b| {
        b.iter(|| {
            let kin = Kinematics::new(&m, black_box(&q), black_box(&dq));
            let mc = mass_matrix_and_bias(&m, &kin);
            let contacts = ContactPoint::ALL.map(|p| kin.contact(&m, p));
            black_box((mc, contacts))
        })
    });
    for domain in Domain::ALL {
        c.bench_function(&format!("constrained dynamics {domain}"), |b| {
            b.iter(|| {
                constrained_dynamics(&m, domain, black_box(&q), black_box(&dq), black_box(&u))
                    .unwrap()
            })
        });
    }
    for impact in [Impact::HeelStrike, Impact::ToeStrike] {
        c.bench_function(&format!("reset map {impact:?}"), |b| {
            b.iter(|| reset_map(&m, impact, black_box(&q), black_box(&dq)).unwrap())
        });
    }
}

fn bench_derivatives(c: &mut Criterion) {
    let m = RobotModel::planar7();
    let (q, dq, u) = state();
    let mut z = PointVariables::zeros();
    z.fixed_rows_mut::<9>(point::Q.start).copy_from(&q);
    z.fixed_rows_mut::<9>(point::DQ.start).copy_from(&dq);
    z.fixed_rows_mut::<6>(point::U.start).copy_from(&u);
    z[point::LAMBDA.start + 1] = 150.0;
    for domain in Domain::ALL {
        c.bench_function(&format!("point residual Jacobian {domain}"), |b| {
            b.iter(|| point_residual_jacobian(&m, domain.contacts(), black_box(&z)))
        });
    }
    let w = PointResiduals::from_element(0.5);
    let v = PointVariables::from_element(0.1);
    c.bench_function("point residual HVP OA", |b| {
        b.iter(|| point_residual_hvp(&m, Domain::OA.contacts(), black_box(&z), &w, &v))
    });
    c.bench_function(
        "held-contact kinematics (both stance points, dual over q)",
        |b| {
            b.iter(|| {
                let kin = VelocityKinematics::new(&m, black_box(&q), black_box(&dq));
                (
                    kin.contact(&m, ContactPoint::StToe),
                    kin.contact(&m, ContactPoint::StHeel),
                )
            })
        },
    );
    c.bench_function("contact derivatives (one point)", |b| {
        b.iter(|| {
            contact_derivatives(
                &m,
                ContactPoint::SwToe,
                black_box(&q),
                black_box(&dq),
                black_box(&dq),
            )
        })
    });
    c.bench_function("reset map derivatives HeelStrike", |b| {
        b.iter(|| {
            derivatives::reset_derivatives(&m, Impact::HeelStrike, black_box(&q), black_box(&dq))
                .unwrap()
        })
    });
}

criterion_group!(benches, bench_model, bench_derivatives);

fn bench_controller(c: &mut Criterion) {
    use gaitlab::sim::control::controller::{closed_loop_acceleration, control, Gains};
    use gaitlab::sim::control::outputs::{
        evaluate_outputs, output_names, phase_variable, tracks_global_position, DesiredPosition,
        DomainOutputs,
    };
    let m = RobotModel::planar7();
    let (q, dq, _) = state();
    let xd = DesiredPosition {
        x: 0.0,
        dx: 0.2,
        ddx: 0.0,
    };
    for domain in Domain::ALL {
        let theta = phase_variable(&m, &q);
        let rows = output_names(domain).len() - tracks_global_position(domain) as usize;
        let mut o = DomainOutputs {
            theta_plus: theta - 0.05,
            theta_minus: theta + 0.2,
            alpha: vec![vec![0.0; 6]; rows],
            planned_torques: None,
        };
        let hc = evaluate_outputs(&m, domain, &o, &q, &dq, &xd).y;
        let skip = tracks_global_position(domain) as usize;
        for (i, row) in o.alpha.iter_mut().enumerate() {
            for (k, a) in row.iter_mut().enumerate() {
                *a = hc[i + skip] + 0.01 * k as f64;
            }
        }
        c.bench_function(&format!("controller {domain} (u, q̈, λ)"), |b| {
            b.iter(|| {
                control(
                    &m,
                    domain,
                    &o,
                    Gains::default(),
                    black_box(&q),
                    black_box(&dq),
                    &xd,
                )
                .unwrap()
            })
        });
        c.bench_function(&format!("closed-loop q̈ {domain}"), |b| {
            b.iter(|| {
                closed_loop_acceleration(
                    &m,
                    domain,
                    &o,
                    Gains::default(),
                    black_box(&q),
                    black_box(&dq),
                    &xd,
                )
                .unwrap()
            })
        });
    }
}

criterion_group!(controller, bench_controller);

/// The hand-written Gaussian elimination of `model::dense` against nalgebra's LU on the systems
/// the simulator solves per stage: 9×9 (FA, OA) and 11×11 (UA), diagonally weighted like
/// [H; J_h] (entries of a smooth sequence, fixed, built outside the timed closures).
fn bench_dense(c: &mut Criterion) {
    use gaitlab::sim::model::dense::solve_in_place;
    use nalgebra::{SMatrix, SVector};
    macro_rules! case {
        ($n:literal) => {{
            const N: usize = $n;
            let a = SMatrix::<f64, N, N>::from_fn(|i, j| {
                ((i * 7 + j * 3) as f64 * 0.37).sin() + if i == j { 3.0 } else { 0.0 }
            });
            let b = SVector::<f64, N>::from_fn(|i, _| i as f64 - 2.0);
            let rows: [[f64; N]; N] = std::array::from_fn(|i| std::array::from_fn(|j| a[(i, j)]));
            let rhs: [f64; N] = std::array::from_fn(|i| b[i]);
            c.bench_function(&format!("dense LU {N}×{N} (model::dense)"), |bench| {
                bench.iter(|| {
                    let (mut k, mut r) = (black_box(rows), black_box(rhs));
                    assert!(solve_in_place(&mut k, &mut r));
                    r
                })
            });
            c.bench_function(&format!("dense LU {N}×{N} (nalgebra LU)"), |bench| {
                bench.iter(|| black_box(a).lu().solve(&black_box(b)).unwrap())
            });
        }};
    }
    case!(9);
    case!(11);
}

criterion_group!(dense, bench_dense);
criterion_main!(benches, controller, dense);
