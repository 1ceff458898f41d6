//! What `plan` does when the seed's plan falls short of a gait to walk: plan again from the
//! built-in P1 ([`from_p1_if_the_seed_fails`]), or at twice the intervals
//! ([`refine_if_unverified`]).

use gaitlab_planner::solver::sqp::SqpStatus;
use gaitlab_sim::analysis::stability::poincare;
use gaitlab_sim::analysis::verify::{verify, walk_options, ConditionKind, VerifyTolerances};
use gaitlab_sim::files::gait::Gait;
use gaitlab_sim::hybrid::SimOptions;
use gaitlab_sim::RobotModel;

use super::{plan_gait, PlanRequest, Planned, Stage};
use crate::commands::verify::POINCARE_STEP;
use crate::commands::SHIPPED_P1;
use crate::error::CliError;

/// What keeps a plan from being a gait to walk, if anything.
enum Shortfall {
    /// The last iterate is not a gait (e.g. OA's phase does not increase along it): why.
    NoGait(String),
    NotConverged(SqpStatus),
    NotVerified,
    /// Converged and verified, but its orbit is not stable under the default controller
    /// (the Poincaré spectral radius, ∞ when it could not be computed).
    Unstable(f64),
}

impl std::fmt::Display for Shortfall {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Shortfall::NoGait(why) => write!(f, "{why}"),
            Shortfall::NotConverged(status) => write!(f, "{}", status.as_str()),
            Shortfall::NotVerified => write!(f, "converged but does not verify"),
            Shortfall::Unstable(r) => write!(
                f,
                "converged and verifies, but its orbit is unstable (Poincaré spectral radius {r:.3})"
            ),
        }
    }
}

/// The plan's shortfall; `None` when it converged, verifies and its orbit is stable.
fn shortfall(planned: &Planned) -> Option<Shortfall> {
    if planned.status != SqpStatus::Converged {
        return Some(Shortfall::NotConverged(planned.status));
    }
    if !planned
        .gait
        .verification
        .as_ref()
        .is_some_and(|v| v.verified)
    {
        return Some(Shortfall::NotVerified);
    }
    let base = SimOptions::default();
    let radius = poincare(&planned.gait, &walk_options(&base), POINCARE_STEP)
        .map_or(f64::INFINITY, |p| p.spectral_radius);
    (radius >= 1.0).then_some(Shortfall::Unstable(radius))
}

/// The seed's stages, or, when their last plan for a robot other than planar7 did not converge,
/// verify or reach a stable orbit, the plan warm-started from the built-in P1 if that one does
/// better: the motion of a walking robot of the same topology is a better start than a
/// kinematic seed for proportions the seed was not shaped on (docs/decisions/042-p1-fallback.md).
/// Says which it keeps.
pub fn from_p1_if_the_seed_fails(
    model: &RobotModel,
    req: &PlanRequest,
    seeded: Result<Vec<Stage>, CliError>,
) -> Result<Vec<Stage>, CliError> {
    if *model == RobotModel::planar7() {
        return seeded;
    }
    let (stages, seed_shortfall) = match seeded {
        Ok(stages) => match shortfall(&stages.last().expect("a stage").planned) {
            None => return Ok(stages),
            Some(s) => (Some(stages), s),
        },
        Err(CliError::Failed(why)) => (None, Shortfall::NoGait(why)),
        Err(e) => return Err(e),
    };
    let what = match &stages {
        Some(stages) if stages.len() > 1 => "the seed's continuation",
        _ => "the seed's plan",
    };
    println!(
        "{what}: {seed_shortfall}; planning again from the built-in P1 (planar7's gait at \
         0.2 m/s) as the warm start"
    );
    let p1 = Gait::from_json(SHIPPED_P1).expect("the built-in P1 reads");
    let (retry, retry_shortfall) =
        match plan_gait(model.clone(), req, Some((&p1, "the built-in P1"))) {
            Ok(planned) => {
                let s = shortfall(&planned);
                (Some(planned), s)
            }
            Err(CliError::Failed(why)) => (None, Some(Shortfall::NoGait(why))),
            Err(e) => return Err(e),
        };
    match (retry, stages) {
        (Some(retry), Some(stages)) => Ok(if better(retry_shortfall.as_ref(), &seed_shortfall) {
            vec![from_p1(req, &p1, retry, retry_shortfall)]
        } else {
            keep_the_seed(what, stages, retry_shortfall)
        }),
        (Some(retry), None) => Ok(vec![from_p1(req, &p1, retry, retry_shortfall)]),
        (None, Some(stages)) => Ok(keep_the_seed(what, stages, retry_shortfall)),
        (None, None) => Err(CliError::Failed(format!(
            "{what}: {seed_shortfall}; from P1: {}; nothing written",
            retry_shortfall.map_or_else(String::new, |s| s.to_string())
        ))),
    }
}

/// Whether the plan from P1, short by `retry` (none: a gait to walk), beats the seed's.
fn better(retry: Option<&Shortfall>, seed: &Shortfall) -> bool {
    match (retry, seed) {
        (None, _) | (Some(_), Shortfall::NoGait(_)) => true,
        (Some(Shortfall::NoGait(_) | Shortfall::NotConverged(_)), _) => false,
        (Some(_), Shortfall::NotConverged(_)) => true,
        (Some(Shortfall::Unstable(_)), Shortfall::NotVerified) => true,
        _ => false,
    }
}

/// The plan from P1 as the one stage, saying what it still lacks.
fn from_p1(req: &PlanRequest, p1: &Gait, retry: Planned, shortfall: Option<Shortfall>) -> Stage {
    if let Some(s) = shortfall {
        println!("from P1: {s}; keeping it");
    }
    Stage {
        speed: req.speed,
        from: Some(p1.speed),
        kept: true,
        planned: retry,
    }
}

/// The seed's stages, saying why the plan from P1 was not kept.
fn keep_the_seed(what: &str, stages: Vec<Stage>, retry: Option<Shortfall>) -> Vec<Stage> {
    println!(
        "from P1: {}; keeping {what} (a gait of a robot closer to this one may serve as --init)",
        retry.map_or_else(String::new, |s| s.to_string())
    );
    stages
}

/// The most intervals per domain `plan` takes (`--intervals`).
pub const MAX_INTERVALS: usize = 100;

/// `req` at twice its intervals per domain; `None` past [`MAX_INTERVALS`].
pub fn finer_request(req: &PlanRequest) -> Option<PlanRequest> {
    let fine = PlanRequest {
        intervals: 2 * req.intervals,
        ..req.clone()
    };
    (fine.intervals <= MAX_INTERVALS).then_some(fine)
}

/// A converged plan that misses a verify tolerance is planned again at twice the intervals per
/// domain, warm-started from it, and the refined plan replaces it when it converges, verifies
/// and is stable. Collocation error falls by about 2⁴ per doubling: the zoo's long-legs and
/// high-torso-com miss invariance or the planned OA torques at 10 intervals by that error alone
/// and verify at 20 (docs/measurements/robot-zoo.md). An unstable orbit is not refined (more
/// intervals do not change it), nor is an unconverged plan, nor one whose walk leaves its orbit
/// ([`orbit_departure`]); a plan from P1 that is no warm start is replaced by P1 planned at the
/// finer intervals.
pub fn refine_if_unverified(
    model: &RobotModel,
    req: &PlanRequest,
    mut stages: Vec<Stage>,
) -> Result<Vec<Stage>, CliError> {
    let last = &stages.last().expect("a stage").planned;
    let Some(fine) = finer_request(req) else {
        return Ok(stages);
    };
    if !matches!(shortfall(last), Some(Shortfall::NotVerified)) {
        return Ok(stages);
    }
    // A coarse plan that does not walk a step is no warm start, nor is one whose walk leaves
    // its orbit by more than one doubling of the intervals can remove. When it came from P1
    // (the fallback's single stage), P1 is planned again at the finer intervals instead.
    let from_p1 = stages.len() == 1 && stages[0].from.is_some();
    let (n, m) = (req.intervals, fine.intervals);
    let unverified = Shortfall::NotVerified;
    let mut refined = match orbit_departure(&last.gait) {
        None => {
            println!("{unverified} at {n} intervals per domain; planning again at {m} from it");
            plan_finer(model, &fine, &last.gait, "the coarser plan")?
        }
        Some(why) => {
            println!("{unverified} at {n} intervals per domain, and {why}");
            let why = "a finer plan from it would not verify either".to_string();
            Err(Refinement::NoWarmStart(why))
        }
    };
    if let (Err(Refinement::NoWarmStart(why)), true) = (&refined, from_p1) {
        println!("at {n} intervals: {why}; planning again at {m} from the built-in P1");
        let p1 = Gait::from_json(SHIPPED_P1).expect("the built-in P1 reads");
        refined = plan_finer(model, &fine, &p1, "the built-in P1")?;
    }
    match refined {
        Ok(refined) => stages.last_mut().expect("a stage").planned = refined,
        Err(Refinement::NoWarmStart(why) | Refinement::Short(why)) => {
            println!("at {m} intervals: {why}; keeping the plan at {n}")
        }
    }
    Ok(stages)
}

/// How far a collocation error can put a walk's switch from its planned moment and still be
/// removed by one doubling of the intervals: the error falls by about 2⁴ per doubling.
const REFINABLE_SWITCH_ERROR: f64 = 16.0;

/// Why `gait`'s own walk says a finer plan warm-started from it will not verify either: a
/// switch more than [`REFINABLE_SWITCH_ERROR`] of verify's tolerances from its planned moment
/// (its orbit is not the plan's: long-legs' coarse plan from P1 reached heel-off 43 ms early,
/// and the refinement from it ran to the iteration limit in 14 s). `None` when its walk stays
/// near the plan.
pub fn orbit_departure(gait: &Gait) -> Option<String> {
    let report = verify(gait, &SimOptions::default(), &VerifyTolerances::default());
    report
        .conditions
        .iter()
        .filter(|c| {
            matches!(
                c.kind,
                ConditionKind::SwitchTimeFaUa
                    | ConditionKind::SwitchTimeUaOa
                    | ConditionKind::SwitchTimeOaFa
            )
        })
        .find(|c| c.residual.is_nan() || c.residual > REFINABLE_SWITCH_ERROR * c.tolerance)
        .map(|c| {
            format!(
                "its walk leaves the plan ({} {:.3e}, more than {REFINABLE_SWITCH_ERROR} × {:.1e})",
                c.name, c.residual, c.tolerance
            )
        })
}

/// Why a finer plan is not kept.
enum Refinement {
    /// The warm start does not walk a step (the planner's message).
    NoWarmStart(String),
    /// The finer plan falls short (its [`Shortfall`]).
    Short(String),
}

/// `fine` planned from `init`; the plan when it converges, verifies and is stable.
fn plan_finer(
    model: &RobotModel,
    fine: &PlanRequest,
    init: &Gait,
    label: &str,
) -> Result<Result<Planned, Refinement>, CliError> {
    match plan_gait(model.clone(), fine, Some((init, label))) {
        Ok(planned) => Ok(match shortfall(&planned) {
            None => Ok(planned),
            Some(s) => Err(Refinement::Short(s.to_string())),
        }),
        Err(CliError::BadInput(why)) => Ok(Err(Refinement::NoWarmStart(why))),
        Err(e) => Err(e),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    /// `plan`'s default request at `intervals` per domain.
    fn request(intervals: usize) -> PlanRequest {
        let cli = crate::cli::Cli::parse_from(["gaitlab", "plan", "--out", "unused.json"]);
        let crate::cli::Command::Plan(args) = cli.command else {
            unreachable!("parsed as plan")
        };
        PlanRequest {
            speed: args.speed,
            x0: -0.14,
            intervals,
            bezier_order: args.bezier_order,
            max_iterations: args.max_iterations,
            solver: args.solver,
        }
    }

    /// One converged stage whose gait is `gait` with its verification record saying it failed.
    fn unverified_stage(mut gait: Gait, from: Option<f64>) -> Vec<Stage> {
        gait.verification.as_mut().expect("a planned gait").verified = false;
        let planned = Planned {
            gait,
            log: Vec::new(),
            status: SqpStatus::Converged,
            seconds: 0.0,
            worst_rows: Vec::new(),
            toe_strike: None,
            dependent_rows: Vec::new(),
        };
        vec![Stage {
            speed: 0.2,
            from,
            kept: true,
            planned,
        }]
    }

    fn p1() -> Gait {
        Gait::from_json(SHIPPED_P1).expect("the built-in P1 reads")
    }

    /// A converged plan marked unverified whose walk stays on its orbit is planned again at twice
    /// the intervals from itself; the finer plan converges and verifies and replaces it.
    #[test]
    fn an_unverified_plan_near_its_orbit_is_refined_from_itself() {
        let gait = p1();
        assert!(orbit_departure(&gait).is_none());
        let stages = refine_if_unverified(
            &RobotModel::planar7(),
            &request(10),
            unverified_stage(gait, None),
        )
        .expect("plans");
        let planned = &stages[0].planned;
        assert_eq!(planned.status, SqpStatus::Converged);
        assert_eq!(planned.gait.planner.as_ref().unwrap().intervals, 20);
        assert!(planned.gait.verification.as_ref().unwrap().verified);
    }

    /// A plan from P1 whose walk leaves its orbit (here P1 with FA's nominal duration 10 %
    /// longer than its walk's) is no warm start: P1 itself is planned at the finer intervals.
    #[test]
    fn an_unverified_plan_from_p1_off_its_orbit_is_replaced_by_p1_refined() {
        let shipped = p1();
        let mut gait = shipped.clone();
        gait.durations.fa *= 1.1;
        assert!(orbit_departure(&gait).is_some());
        let stages = refine_if_unverified(
            &RobotModel::planar7(),
            &request(10),
            unverified_stage(gait, Some(0.2)),
        )
        .expect("plans");
        let planned = &stages[0].planned;
        assert_eq!(planned.status, SqpStatus::Converged);
        assert_eq!(planned.gait.planner.as_ref().unwrap().intervals, 20);
        assert!(planned.gait.verification.as_ref().unwrap().verified);
        let fa = shipped.durations.fa;
        assert!((planned.gait.durations.fa - fa).abs() < 0.05 * fa);
    }

    /// Anything beats no gait; a plan from P1 that is no gait or did not converge never beats
    /// the seed's plan; an unstable but verified orbit beats an unverified one.
    #[test]
    fn the_plan_from_p1_is_kept_only_when_it_is_further_along() {
        let no_gait = || Shortfall::NoGait("not a gait".into());
        let unconverged = || Shortfall::NotConverged(SqpStatus::NumericalFailure);
        assert!(better(None, &Shortfall::NotVerified));
        assert!(better(Some(&unconverged()), &no_gait()));
        assert!(!better(Some(&no_gait()), &unconverged()));
        assert!(!better(Some(&unconverged()), &Shortfall::NotVerified));
        assert!(better(Some(&Shortfall::NotVerified), &unconverged()));
        assert!(better(
            Some(&Shortfall::Unstable(2.0)),
            &Shortfall::NotVerified
        ));
        assert!(!better(
            Some(&Shortfall::NotVerified),
            &Shortfall::Unstable(2.0)
        ));
    }
}
