//! Continuation in speed from the automatic seed: how a plan without a given gait reaches a
//! speed away from its seed's. The automatic seed is tuned at P1's speed: planned directly from
//! their own seeds, 0.15 m/s and 0.30–0.60 m/s do not converge (README, "The planner"), while
//! each is one or a few warm starts away from P1.

use gaitlab_sim::files::gait::Gait;

use crate::error::PlannerError;
use crate::solver::sqp::{IterationLog, SqpStatus};

/// A planned gait (with its planner record) and how the solve went.
pub struct Planned {
    pub gait: Gait,
    pub log: Vec<IterationLog>,
    pub status: SqpStatus,
    /// Wall time of the solve (s).
    pub seconds: f64,
    /// The constraint rows the last iterate violates most (largest first; empty when none is).
    pub worst_rows: Vec<crate::transcription::problem::RowViolation>,
    /// The last iterate's toe strike (`None` where singular or not computed).
    pub toe_strike: Option<crate::transcription::problem::ToeStrike>,
    /// The equality rows the SQP's last basis found dependent on the others, with |g| at the
    /// last iterate (docs/decisions/057).
    pub dependent_rows: Vec<crate::transcription::problem::RowViolation>,
}

/// One plan of a continuation.
pub struct Stage {
    pub speed: f64,
    /// The speed of the gait it was warm-started from; none for a seed.
    pub from: Option<f64>,
    /// Whether the continuation went on from it (a converged stage).
    pub kept: bool,
    pub planned: Planned,
}

/// What plans one stage: from the automatic seed, or warm-started from a stage's gait.
pub trait StagePlanner {
    type Error;
    /// Plans `speed` from the automatic seed with the request's iteration limit.
    fn seeded(&mut self, speed: f64) -> Result<Planned, Self::Error>;
    /// Plans `speed` warm-started from `from` in at most `max_iterations`; the inner `Err` when
    /// `from` does not walk a step (no warm start).
    fn warm_started(
        &mut self,
        speed: f64,
        from: &Gait,
        max_iterations: usize,
    ) -> Result<Result<Planned, PlannerError>, Self::Error>;
}

/// The seed's speed and the largest speed change of one stage (`gaitlab plan --seed-speed
/// --continuation-step`).
#[derive(Clone, Copy, Debug)]
pub struct SeedContinuation {
    /// The speed the seed is built and planned at (m/s).
    pub seed_speed: f64,
    /// The largest speed change of one warm-started stage (m/s).
    pub step: f64,
}

impl Default for SeedContinuation {
    fn default() -> Self {
        SeedContinuation {
            seed_speed: 0.2,
            step: 0.05,
        }
    }
}

/// Most stages of one continuation; how often a stage that fails is retried through the
/// midpoint of its step; most SQP iterations of a stage but the last try (warm starts converge
/// in 10–25, and one that has not in 40 is retried closer, as `library build` does).
pub const MAX_STAGES: usize = 100;
const MAX_HALVINGS: usize = 2;
const STAGE_ITERATIONS: usize = 40;

impl SeedContinuation {
    /// The smallest `step` that reaches `speed` within [`MAX_STAGES`] stages (m/s).
    pub fn least_step(&self, speed: f64) -> f64 {
        (speed - self.seed_speed).abs() / MAX_STAGES as f64
    }

    /// The stages' speeds after the seed's: equal steps of at most `step` to `speed`, rounded
    /// to 1e-6 m/s like `library build`'s members.
    fn speeds(&self, speed: f64) -> Vec<f64> {
        let span = speed - self.seed_speed;
        let n = (span.abs() / self.step - 1e-9).ceil().max(0.0) as usize;
        (1..=n)
            .map(|k| round_speed(self.seed_speed + span * k as f64 / n as f64))
            .collect()
    }
}

/// A speed rounded to 1e-6 m/s (the members' names of `library build`).
pub fn round_speed(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

/// Plans `speed` from the automatic seed. At the seed speed directly; elsewhere the seed is
/// planned at the seed speed and the plan continued to `speed` in warm-started stages
/// ([`SeedContinuation::speeds`]) of at most [`STAGE_ITERATIONS`] each. A stage that neither
/// converges nor verifies is retried through the midpoint of its step, up to [`MAX_HALVINGS`]
/// times (and all stages within a budget); then `speed` is planned from the last anchoring stage
/// with `max_iterations`, and when the seed's own plan neither converges nor verifies, directly
/// from its seed. So
/// the last stage is always at `speed`; its record lists the kept stages' speeds before it.
pub fn plan_from_seed<P: StagePlanner>(
    planner: &mut P,
    speed: f64,
    max_iterations: usize,
    continuation: SeedContinuation,
) -> Result<Vec<Stage>, P::Error> {
    let seed_speed = round_speed(continuation.seed_speed);
    let continuation = SeedContinuation {
        seed_speed,
        ..continuation
    };
    if (seed_speed - speed).abs() < 1e-9 {
        return Ok(vec![direct(planner, speed)?]);
    }
    let mut stages = vec![direct(planner, seed_speed)?];
    if !is_anchor(&stages[0].planned) {
        stages[0].kept = false;
        stages.push(direct(planner, speed)?);
        return Ok(stages);
    }
    let targets = continuation.speeds(speed);
    continue_stages(planner, &mut stages, targets, speed, max_iterations)?;
    record_chain(&mut stages);
    Ok(stages)
}

/// Whether a stage can anchor the next: it converged, or its gait verifies (a plan that ends
/// in a numerical failure at a feasible, verified iterate is a walking gait to continue from).
fn is_anchor(planned: &Planned) -> bool {
    planned.status == SqpStatus::Converged
        || planned
            .gait
            .verification
            .as_ref()
            .is_some_and(|v| v.verified)
}

fn direct<P: StagePlanner>(planner: &mut P, speed: f64) -> Result<Stage, P::Error> {
    Ok(Stage {
        speed,
        from: None,
        kept: true,
        planned: planner.seeded(speed)?,
    })
}

/// The warm-started stages after the converged seed's, to `targets` in turn with midpoint
/// retries; the last try is always at `speed`.
fn continue_stages<P: StagePlanner>(
    planner: &mut P,
    stages: &mut Vec<Stage>,
    mut targets: Vec<f64>,
    speed: f64,
    max_iterations: usize,
) -> Result<(), P::Error> {
    // Successes at midpoints can approach a speed that keeps failing without end: a budget.
    let budget = targets.len() + 4 * MAX_HALVINGS;
    let mut halvings = 0;
    while let Some(&target) = targets.first() {
        let from = stages
            .iter()
            .rev()
            .find(|s| s.kept)
            .expect("the seed's stage is kept");
        let last_try = halvings > MAX_HALVINGS || stages.len() >= budget;
        let (target, limit) = match last_try {
            true => (speed, max_iterations),
            false => (target, max_iterations.min(STAGE_ITERATIONS)),
        };
        let from_speed = from.speed;
        let attempt = planner.warm_started(target, &from.planned.gait, limit)?;
        let converged = matches!(&attempt, Ok(p) if is_anchor(p));
        match attempt {
            Ok(planned) => stages.push(Stage {
                speed: target,
                from: Some(from_speed),
                kept: converged,
                planned,
            }),
            // The last stage's warm start does not walk a step: the seed instead.
            Err(_) if last_try => stages.push(direct(planner, speed)?),
            Err(_) => {}
        }
        if last_try {
            break;
        }
        if converged {
            targets.remove(0);
            halvings = 0;
        } else {
            targets.insert(0, round_speed((from_speed + target) / 2.0));
            halvings += 1;
        }
    }
    Ok(())
}

/// The last stage's record lists the chain it was warm-started through: the kept stages
/// before it (none when it fell back to its own seed).
fn record_chain(stages: &mut [Stage]) {
    let kept: Vec<f64> = stages[..stages.len() - 1]
        .iter()
        .filter(|s| s.kept)
        .map(|s| s.speed)
        .collect();
    let last = stages.last_mut().expect("at least the seed's stage");
    if let (Some(record), Some(_)) = (last.planned.gait.planner.as_mut(), last.from) {
        record.continuation = kept;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A planner whose seed's plan ends in a numerical failure at a verified gait, and whose
    /// warm starts converge: the stages record what they were started from.
    struct VerifiedButUnconverged {
        gait: Gait,
        seeded: Vec<f64>,
    }

    impl VerifiedButUnconverged {
        fn planned(&self, status: SqpStatus) -> Planned {
            Planned {
                gait: self.gait.clone(),
                log: Vec::new(),
                status,
                seconds: 0.0,
                worst_rows: Vec::new(),
                dependent_rows: Vec::new(),
                toe_strike: None,
            }
        }
    }

    impl StagePlanner for VerifiedButUnconverged {
        type Error = ();
        fn seeded(&mut self, speed: f64) -> Result<Planned, ()> {
            self.seeded.push(speed);
            Ok(self.planned(SqpStatus::NumericalFailure))
        }
        fn warm_started(
            &mut self,
            _speed: f64,
            _from: &Gait,
            _max_iterations: usize,
        ) -> Result<Result<Planned, PlannerError>, ()> {
            Ok(Ok(self.planned(SqpStatus::Converged)))
        }
    }

    /// A verified seed plan anchors the continuation even though the SQP did not call it
    /// converged: 0.3 m/s is reached from it through 0.25, and the seed is planned once.
    #[test]
    fn a_verified_unconverged_seed_plan_anchors_the_continuation() {
        let mut gait = Gait::from_json(include_str!("../../../gaits/p1-planar7-v0.20.json"))
            .expect("P1 reads");
        gait.verification = Some(gaitlab_sim::files::gait::VerificationRecord {
            verified: true,
            failed: Vec::new(),
        });
        let mut planner = VerifiedButUnconverged {
            gait: gait.clone(),
            seeded: Vec::new(),
        };
        let stages = plan_from_seed(&mut planner, 0.3, 40, SeedContinuation::default()).unwrap();
        assert_eq!(planner.seeded, vec![0.2]);
        let route: Vec<(f64, Option<f64>)> = stages.iter().map(|s| (s.speed, s.from)).collect();
        assert_eq!(
            route,
            vec![(0.2, None), (0.25, Some(0.2)), (0.3, Some(0.25))]
        );
        // Unverified, the same seed plan is no anchor: 0.3 is planned from its own seed.
        gait.verification = None;
        let mut planner = VerifiedButUnconverged {
            gait,
            seeded: Vec::new(),
        };
        let stages = plan_from_seed(&mut planner, 0.3, 40, SeedContinuation::default()).unwrap();
        assert_eq!(planner.seeded, vec![0.2, 0.3]);
        assert!(!stages[0].kept);
    }
}
