//! The seed's double support stays clear of coincident contacts (docs/decisions/055).
//!
//! In OA the stance toe and the swing heel are held. Their forces act on the base through the
//! 3 × 4 block of J_cᵀ; where the two points coincide, the forces exert no moment about them.
//! [B J_cᵀ] (9 × 10) then has rank 8, and OA's dynamics rows at every collocation point are
//! dependent on its held-contact and virtual-constraint rows. The heel is L − ℓ_f ahead of the
//! toe (step length L, foot length ℓ_f), so a seed with L = ℓ_f sits exactly on that singularity.

use gaitlab_planner::seed::{seed, SeedShape, SEED_CONTACT_GAP};
use gaitlab_planner::solver::dependent_rows::{independent_rows, DEPENDENCE_TOLERANCES};
use gaitlab_planner::solver::nlp::{Jacobian, Nlp};
use gaitlab_planner::solver::sqp::{solve, StepSpace};
use gaitlab_planner::transcription::problem::{GaitProblem, ScaledDefaults};
use gaitlab_sim::model::dynamics::{actuation_matrix, held_rows};
use gaitlab_sim::topology::VectorQ;
use gaitlab_sim::{ContactPoint, Domain, Kinematics, RobotModel};
use nalgebra::DMatrix;

/// planar7 at P1's speed with 4 intervals, its natural seed shape and that shape's UA + OA time.
fn planar7_seed() -> (RobotModel, GaitProblem, SeedShape, f64) {
    let model = RobotModel::planar7();
    let p = GaitProblem::new(model.clone(), 0.2, -0.14, 4, 5);
    let natural = SeedShape::for_problem(&p);
    let rest = natural.durations.ua + natural.durations.oa;
    (model, p, natural, rest)
}

/// q at every collocation point of OA in the seed x.
fn oa_configurations(p: &GaitProblem, x: &[f64]) -> Vec<VectorQ> {
    let d = p.layout.domain(Domain::OA);
    (0..d.points.len())
        .map(|k| VectorQ::from_fn(|i, _| x[d.q(k, i)]))
        .collect()
}

/// The smallest singular value of [B J_cᵀ] at q (OA's held rows), over its largest.
fn relative_rank_margin(model: &RobotModel, q: &VectorQ) -> f64 {
    let kin = Kinematics::new(model, q, &VectorQ::zeros());
    let (j, _) = held_rows::<f64, 4>(model, &kin, Domain::OA.contacts());
    let mut a = DMatrix::zeros(9, 10);
    a.view_mut((0, 0), (9, 6))
        .copy_from(&actuation_matrix::<f64>());
    a.view_mut((0, 6), (9, 4)).copy_from(&j.transpose());
    let s = a.singular_values();
    s.min() / s.max()
}

/// The swing heel's x less the stance toe's at q (m).
fn contact_offset(model: &RobotModel, q: &VectorQ) -> f64 {
    let kin = Kinematics::new(model, q, &VectorQ::zeros());
    kin.contact(model, ContactPoint::SwHeel).p.x - kin.contact(model, ContactPoint::StToe).p.x
}

#[test]
fn coincident_oa_contacts_leave_the_dynamics_rank_deficient() {
    let (model, p, natural, rest) = planar7_seed();
    // FA stretched so that v·T = ℓ_f: the heel lands on the stance toe's x.
    let mut coincident = natural;
    coincident.durations.fa = model.foot.length() / p.speed - rest;
    for (shape, offset_expected) in [(natural, None), (coincident, Some(0.0))] {
        let x = seed(&p, &shape);
        for q in oa_configurations(&p, &x) {
            let offset = contact_offset(&model, &q);
            let margin = relative_rank_margin(&model, &q);
            match offset_expected {
                Some(o) => {
                    assert!((offset - o).abs() < 1e-9, "offset {offset}");
                    assert!(
                        margin < 1e-12,
                        "σ_min/σ_max {margin:e} with coincident contacts"
                    );
                }
                None => {
                    assert!(
                        offset < -0.06,
                        "planar7's seed: heel {offset} m from the toe"
                    );
                    assert!(margin > 1e-2, "σ_min/σ_max {margin:e} {offset} m apart");
                }
            }
        }
    }
}

#[test]
fn the_rank_margin_grows_with_the_contacts_distance() {
    let (model, p, natural, rest) = planar7_seed();
    let margin_at = |offset: f64| {
        let mut shape = natural;
        shape.durations.fa = (model.foot.length() + offset) / p.speed - rest;
        let q = oa_configurations(&p, &seed(&p, &shape))[0];
        (contact_offset(&model, &q), relative_rank_margin(&model, &q))
    };
    let (o1, m1) = margin_at(-0.005);
    let (o2, m2) = margin_at(-0.010);
    assert!(
        (o1 + 0.005).abs() < 1e-9 && (o2 + 0.010).abs() < 1e-9,
        "{o1} {o2}"
    );
    // Linear in the distance near the singularity: double the distance, double the margin.
    assert!(m1 > 0.0 && (m2 / m1 - 2.0).abs() < 0.05, "{m1:e} {m2:e}");
}

/// Every robot of the zoo, at the speeds `plan --seed-speed` allows: the seed's heel lands at
/// least [`SEED_CONTACT_GAP`] foot lengths from the stance toe, or FA sits at a duration bound.
#[test]
fn the_seed_keeps_its_oa_contacts_apart() {
    let zoo = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../robots/zoo");
    let mut robots: Vec<_> = std::fs::read_dir(&zoo)
        .expect("robots/zoo")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "json"))
        .collect();
    robots.sort();
    assert!(robots.len() >= 8, "{} robot files", robots.len());
    let mut moved = 0;
    for path in &robots {
        let model = RobotModel::from_file(path).expect("a robot file");
        let foot = model.foot.length();
        for speed in [0.15, 0.2, 0.3, 0.4, 0.5] {
            let x0 = ScaledDefaults::for_robot(&model).x0;
            let p = GaitProblem::new(model.clone(), speed, x0, 2, 5);
            let shape = SeedShape::for_problem(&p);
            let natural =
                (0.88 * (-x0 / speed)).clamp(p.duration_bounds.fa[0], p.duration_bounds.fa[1]);
            moved += usize::from(shape.durations.fa != natural);
            let q = oa_configurations(&p, &seed(&p, &shape))[0];
            let offset = contact_offset(&model, &q);
            let at_bound = p.duration_bounds.fa.contains(&shape.durations.fa);
            assert!(
                offset.abs() >= SEED_CONTACT_GAP * foot - 1e-9 || at_bound,
                "{}: heel {offset:.4} m from the toe at {speed} m/s (foot {foot} m)",
                path.display()
            );
        }
    }
    // The rule is not idle: long-legs at 0.2 m/s and planar7 at 0.4 m/s sit near L = ℓ_f.
    assert!(moved >= 2, "{moved} seeds moved");
}

/// J_E's rows at a seed (the equality rows of the Jacobian) as triplets.
fn equality_triplets(p: &GaitProblem, x: &[f64]) -> Vec<(usize, usize, f64)> {
    let jacobian = Jacobian::at(p, x);
    jacobian.triplets().filter(|t| t.0 < p.n_eq()).collect()
}

/// The SQP survives the coincident contacts' rank-deficient J_E (docs/decisions/057). At 10
/// intervals the seed's row-scaled J_E has singular values down to 2e-15 of its largest (dense
/// SVD), and the first basis used to be singular (`numerical_failure` at iteration 0). Now the
/// dependent rows are dropped, the SQP steps, and the violation falls a hundredfold (measured:
/// converged in 21 iterations, cost 16 706).
#[test]
fn a_seed_with_coincident_contacts_is_planned_past_its_dependent_rows() {
    let model = RobotModel::planar7();
    let p = GaitProblem::new(model.clone(), 0.2, -0.14, 10, 5);
    let natural = SeedShape::for_problem(&p);
    let rest = natural.durations.ua + natural.durations.oa;
    let mut coincident = natural;
    coincident.durations.fa = model.foot.length() / p.speed - rest;
    let dropped = |x: &[f64]| {
        let kept = independent_rows(
            p.n(),
            p.n_eq(),
            &equality_triplets(&p, x),
            DEPENDENCE_TOLERANCES[0],
        )
        .expect("factored");
        kept.iter().filter(|k| !**k).count()
    };
    assert_eq!(
        dropped(&seed(&p, &natural)),
        0,
        "planar7's seed has independent rows"
    );
    let x = seed(&p, &coincident);
    assert!(dropped(&x) > 0, "the coincident seed's rows are dependent");
    let r = solve(&p, &x, &GaitProblem::sqp_settings(StepSpace::Reduced, 200));
    let first = r.log.first().expect("an iteration").violation;
    assert!(
        r.log.len() > 5,
        "{:?} after {} iterations",
        r.status,
        r.log.len()
    );
    assert!(
        r.violation < first / 100.0,
        "{:?}: violation {} from {first}",
        r.status,
        r.violation
    );
}
