//! `gaitlab library build`: a gait family by continuation over speed, each member verified.

use gaitlab_sim::analysis::stability::{lyapunov_ratio, poincare, RatioOptions};
use gaitlab_sim::analysis::verify::{verify, walk_options, ConditionKind, VerifyTolerances};
use gaitlab_sim::files::gait::{Gait, VerificationRecord};
use gaitlab_sim::hybrid::SimOptions;
use gaitlab_sim::RobotModel;
use rayon::prelude::*;

use super::load_gait;
use super::plan::{
    check, finer_request, from_p1_if_the_seed_fails, orbit_departure, plan_from_seed, plan_gait,
    refine_if_unverified, scaled_defaults_text, PlanRequest, SeedContinuation,
};
use super::verify::POINCARE_STEP;
use crate::cli::{LibraryBuildArgs, LibraryCommand, LibraryPlotArgs};
use crate::error::CliError;
use crate::figures::{family, FamilyPoint};
use crate::files::{refuse_output_equal_input, write_atomic, StagedDir};
use crate::library::{check_file_stem, LibraryIndex, LibraryMember, LIBRARY_SCHEMA};
use gaitlab_planner::solver::sqp::SqpStatus;
use gaitlab_planner::transcription::problem::ScaledDefaults;

/// `gaitlab library …`.
pub fn run(model: RobotModel, command: &LibraryCommand) -> Result<i32, CliError> {
    match command {
        LibraryCommand::Build(a) => build(model, a),
        LibraryCommand::Plot(a) => plot(a),
    }
}

/// `gaitlab library plot DIR`.
fn plot(args: &LibraryPlotArgs) -> Result<i32, CliError> {
    let index_path = args.dir.join("index.json");
    let index = LibraryIndex::from_file(&index_path).map_err(CliError::BadInput)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.dir.join("library.svg"));
    let paths = index.member_paths(&index_path);
    let inputs: Vec<&std::path::Path> = paths
        .iter()
        .map(|(_, p)| p.as_path())
        .chain([index_path.as_path()])
        .collect();
    refuse_output_equal_input(&[&out], &inputs)?;
    let mut points = Vec::new();
    for (m, (_, path)) in index.members.iter().zip(paths.iter()) {
        let gait = load_gait(path)?;
        points.push(FamilyPoint {
            speed: m.speed,
            objective: m.objective,
            step_length: m.step_length,
            durations: [gait.durations.fa, gait.durations.ua, gait.durations.oa],
            rho: m.rho,
        });
    }
    points.sort_by(|a, b| a.speed.total_cmp(&b.speed));
    let svg = family(&points).map_err(CliError::BadInput)?;
    write_atomic(&out, svg.as_bytes())?;
    println!("wrote {}", out.display());
    Ok(0)
}

/// A member's name: `v0.20`, or `v0.175` when the speed needs a third decimal.
fn member_name(speed: f64) -> String {
    let cents = speed * 100.0;
    if (cents - cents.round()).abs() < 1e-6 {
        format!("v{speed:.2}")
    } else {
        format!("v{speed:.3}")
    }
}

/// The member nearest `start` (m/s): where the continuation begins.
fn nearest(speeds: &[f64], start: f64) -> usize {
    (0..speeds.len())
        .min_by(|&i, &j| {
            (speeds[i] - start)
                .abs()
                .total_cmp(&(speeds[j] - start).abs())
        })
        .expect("at least one speed")
}

/// The member files stay inside `--out` (the robot's name is their stem) and the index is not
/// the `--init` gait.
fn check_outputs(model: &RobotModel, args: &LibraryBuildArgs) -> Result<(), CliError> {
    check_file_stem("name", &model.name)
        .map_err(|e| CliError::BadInput(format!("robot: {e} (it names the member files)")))?;
    match &args.init {
        Some(p) => refuse_output_equal_input(&[&args.out.join("index.json")], &[p]),
        None => Ok(()),
    }
}

fn build(model: RobotModel, args: &LibraryBuildArgs) -> Result<i32, CliError> {
    let speeds = &args.speeds.0;
    let x0 = args.x0.unwrap_or(ScaledDefaults::for_robot(&model).x0);
    let request = |speed: f64| PlanRequest {
        speed,
        x0,
        intervals: args.intervals,
        bezier_order: args.bezier_order,
        max_iterations: args.max_iterations,
        solver: args.solver,
    };
    check(&model, &request(speeds[0]))?;
    check_outputs(&model, args)?;
    println!("{}", scaled_defaults_text(&model, &request(speeds[0])));
    let init = match &args.init {
        Some(p) => Some(load_gait(p).map_err(|e| CliError::BadInput(format!("--init: {e}")))?),
        None => None,
    };
    // Members and index.json are one set: built in a staging folder, swapped in at once.
    let staged = StagedDir::begin(&args.out)?;
    let clock = std::time::Instant::now();
    let ctx = Context {
        model: &model,
        speeds,
        request: &request,
        args,
        dir: staged.path(),
    };
    let planned = ctx.plan_all(init.as_ref())?;
    let mut all: Vec<Described> = planned
        .par_iter()
        .map(|p| ctx.describe(p))
        .collect::<Result<_, _>>()?;
    print_table(&all);
    all.sort_by_key(|p| p.index);
    let index = LibraryIndex {
        schema: LIBRARY_SCHEMA.into(),
        robot: model.name.clone(),
        members: all.into_iter().map(|p| p.member).collect(),
    };
    let index_path = args.out.join("index.json");
    let text = serde_json::to_string_pretty(&index).expect("an index serializes") + "\n";
    write_atomic(&staged.path().join("index.json"), text.as_bytes())?;
    staged.commit()?;
    let failed = index.members.iter().filter(|m| !m.verified).count();
    println!(
        "{} members in {:.1} s, {} verified; wrote {}",
        index.members.len(),
        clock.elapsed().as_secs_f64(),
        index.members.len() - failed,
        index_path.display()
    );
    Ok(if failed == 0 { 0 } else { 1 })
}

/// The members' table, one line each, in the order they were described.
fn print_table(all: &[Described]) {
    println!(
        "{:<8} {:>8} {:>6} {:>16} {:>12} {:>10} {:>8} {:>9} {:>11} {:>8}  verified",
        "member",
        "from",
        "iters",
        "status",
        "objective",
        "violation",
        "L (m)",
        "T (s)",
        "ρ",
        "|λ|max"
    );
    for p in all {
        println!("{}", p.line);
    }
}

/// What every member's planning shares.
struct Context<'a> {
    model: &'a RobotModel,
    speeds: &'a [f64],
    request: &'a (dyn Fn(f64) -> PlanRequest + Sync),
    args: &'a LibraryBuildArgs,
    /// Where the members are written (the staging folder of `args.out`).
    dir: &'a std::path::Path,
}

/// A planned member: its index, its gait and its warm-start chain (see
/// [`LibraryMember::planned_from`]).
struct Planned {
    index: usize,
    gait: Gait,
    chain: Vec<String>,
}

/// A described member: written, with its index entry and table line.
struct Described {
    index: usize,
    member: LibraryMember,
    line: String,
}

impl Context<'_> {
    /// Plans every member: the anchor first (the member nearest `init`'s speed, or the seed
    /// speed); then the faster and the slower members as two chains in parallel, each member
    /// warm-started from its neighbour toward the anchor (the same results as one chain).
    /// Verification and stability reports need no neighbour: they run afterwards, all members in
    /// parallel, so a core whose chain finished early is not idle.
    fn plan_all(&self, init: Option<&Gait>) -> Result<Vec<Planned>, CliError> {
        let speeds = self.speeds;
        let start = init.map_or(SeedContinuation::default().seed_speed, |g| g.speed);
        let first = nearest(speeds, start);
        let anchor_name = if init.is_some() { "init" } else { "seed" };
        let anchor = self.plan(first, init.map(|g| (g, anchor_name.to_string())), true)?;
        let chain = |indices: Vec<usize>| -> Result<Vec<Planned>, CliError> {
            let mut out: Vec<Planned> = Vec::new();
            for i in indices {
                let from = out.last().unwrap_or(&anchor);
                let warm = (&from.gait, member_name(speeds[from.index]));
                out.push(self.plan(i, Some(warm), false)?);
            }
            Ok(out)
        };
        let up: Vec<usize> = (first + 1..speeds.len()).collect();
        let down: Vec<usize> = (0..first).rev().collect();
        let (faster, slower) = rayon::join(|| chain(up), || chain(down));
        let (faster, slower) = (faster?, slower?);
        let mut planned = vec![anchor];
        planned.extend(faster);
        planned.extend(slower);
        Ok(planned)
    }

    /// Plans member `i` from `warm` (a gait and its name; the seed when absent). With `anchor`,
    /// a warm gait of the same robot at the member's own speed, x_0, transcription and margins
    /// is taken as the member itself.
    fn plan(
        &self,
        i: usize,
        warm: Option<(&Gait, String)>,
        anchor: bool,
    ) -> Result<Planned, CliError> {
        let req = (self.request)(self.speeds[i]);
        let defaults = ScaledDefaults::for_robot(self.model);
        let same = |g: &Gait| {
            anchor
                && g.robot == *self.model
                && (g.speed - req.speed).abs() < 1e-9
                && (g.x0 - req.x0).abs() < 1e-12
                && g.planner.as_ref().is_some_and(|r| {
                    r.intervals == req.intervals
                        && r.bezier_order == req.bezier_order
                        && [
                            r.friction_margin,
                            r.torque_margin,
                            r.joint_margin,
                            r.knee_margin,
                            r.touchdown_speed.unwrap_or(-1.0),
                            r.toe_clearance.unwrap_or(defaults.toe_clearance),
                        ] == [
                            req.solver.friction_margin,
                            req.solver.torque_margin,
                            req.solver.joint_margin,
                            req.solver.knee_margin,
                            req.solver.touchdown_speed,
                            req.solver.toe_clearance.unwrap_or(defaults.toe_clearance),
                        ]
                })
        };
        let (gait, chain) = match warm {
            // A file's recorded verdict is not taken on trust: the copy is verified here.
            Some((g, _)) if same(g) => (
                Gait {
                    verification: Some(fresh_verification(g)),
                    ..g.clone()
                },
                vec!["copy".to_string()],
            ),
            Some((g, name)) => {
                let (gait, chain) =
                    continue_to(self.model, self.request, req.speed, g, &name, REFINEMENTS)?;
                (refined_if_unverified(self.model, &req, gait)?, chain)
            }
            None => from_seed(self.model, &req)?,
        };
        Ok(Planned {
            index: i,
            gait,
            chain,
        })
    }

    /// Verifies a planned member, computes its stability report, writes its file and makes its
    /// index entry and table line.
    fn describe(&self, planned: &Planned) -> Result<Described, CliError> {
        let (speeds, args) = (self.speeds, self.args);
        let i = planned.index;
        let from_name = planned.chain.last().expect("a chain has a start");
        let gait = &planned.gait;
        let (verification, rho, radius) = describe(gait, args.no_stability);
        let (verified, failed) = (verification.verified, verification.failed.first().cloned());
        let name = member_name(speeds[i]);
        let file = format!("{}-{name}.json", gait.robot.name);
        let gait = &Gait {
            verification: Some(verification),
            ..gait.clone()
        };
        write_atomic(&self.dir.join(&file), gait.to_json().as_bytes())?;
        let rec = gait.planner.clone().expect("a planned gait has its record");
        let line = format!(
            "{:<8} {:>8} {:>6} {:>16} {:>12.5e} {:>10.3e} {:>8.4} {:>9.4} {:>11} {:>8}  {}",
            name,
            from_name,
            rec.iterations,
            rec.status,
            rec.objective,
            rec.violation,
            gait.step_length,
            gait.period(),
            rho.map_or("—".into(), |r| format!("{r:.3e}")),
            radius.map_or("—".into(), |r| format!("{r:.4}")),
            if verified {
                "yes".to_string()
            } else {
                format!("NO: {}", failed.as_deref().unwrap_or(""))
            }
        );
        let member = LibraryMember {
            member: name,
            file,
            speed: speeds[i],
            x0: gait.x0,
            status: rec.status.clone(),
            objective: rec.objective,
            violation: rec.violation,
            step_length: gait.step_length,
            period: gait.period(),
            verified,
            failed_condition: failed,
            rho,
            spectral_radius: radius,
            planned_from: Some(planned.chain.join(" → ")),
        };
        Ok(Described {
            index: i,
            member,
            line,
        })
    }
}

/// How many times a failed continuation step is halved (a step from `from` to `speed` that
/// does not verify is retried through the midpoint speed).
const REFINEMENTS: usize = 2;

/// `gaitlab verify`'s verdict with its defaults, computed now.
fn fresh_verification(gait: &Gait) -> VerificationRecord {
    verify(gait, &SimOptions::default(), &VerifyTolerances::default()).record()
}

/// A planned gait's verdict: the one `plan_gait` recorded (every member's gait comes from it or
/// is verified on copying), else computed now.
fn verification_of(gait: &Gait) -> VerificationRecord {
    gait.verification
        .clone()
        .unwrap_or_else(|| fresh_verification(gait))
}

fn verifies(gait: &Gait) -> bool {
    verification_of(gait).verified
}

/// Whether the planner converged on `gait`.
fn converged(gait: &Gait) -> bool {
    gait.planner
        .as_ref()
        .is_some_and(|r| r.status == SqpStatus::Converged.as_str())
}

/// Whether `gait` is a member as planned should be: converged and verified.
fn planned_well(gait: &Gait) -> bool {
    converged(gait) && verifies(gait)
}

/// The gait at `speed` planned by continuation from `from` (named `from_name`), and the chain of
/// gaits it was warm-started through, `from_name` first: warm-started from `from`; when that does
/// not converge or verify, through the midpoint speed first (up to `depth` halvings). A neighbour that does
/// not walk a step is no warm start: then the seed.
fn continue_to(
    model: &RobotModel,
    request: &(dyn Fn(f64) -> PlanRequest + Sync),
    speed: f64,
    from: &Gait,
    from_name: &str,
    depth: usize,
) -> Result<(Gait, Vec<String>), CliError> {
    let req = request(speed);
    let label = format!("warm start from {from_name}");
    let direct = match plan_gait(model.clone(), &req, Some((from, &label))) {
        Err(CliError::BadInput(_)) => from_seed(model, &req)?,
        other => (other?.gait, vec![from_name.to_string()]),
    };
    if depth == 0 || planned_well(&direct.0) {
        return Ok(direct);
    }
    let mid = ((speed + from.speed) / 2.0 * 1e6).round() / 1e6;
    let (via, mut chain) = continue_to(model, request, mid, from, from_name, depth - 1)?;
    let (refined, rest) = continue_to(model, request, speed, &via, &format!("v{mid}"), depth - 1)?;
    chain.extend(rest);
    let violation = |g: &Gait| g.planner.as_ref().map_or(f64::INFINITY, |r| r.violation);
    Ok(
        if planned_well(&refined) || violation(&refined) < violation(&direct.0) {
            (refined, chain)
        } else {
            direct
        },
    )
}

/// A converged member that misses a verify tolerance, planned again at twice the intervals per
/// domain from itself, as `plan` does (docs/decisions/048-plan-refines-an-unverified-plan.md);
/// the refined plan is kept when it converges and verifies. Measured: short-legs' v0.15 left its
/// friction cones by 0.03 N at 10 intervals and verifies at 20. A member whose walk leaves its
/// orbit ([`orbit_departure`]) is no warm start, as for `plan`, and stays as it is.
fn refined_if_unverified(
    model: &RobotModel,
    req: &PlanRequest,
    gait: Gait,
) -> Result<Gait, CliError> {
    let Some(fine) = finer_request(req) else {
        return Ok(gait);
    };
    if !converged(&gait) || verifies(&gait) || orbit_departure(&gait).is_some() {
        return Ok(gait);
    }
    // A coarse plan that does not walk a step is no warm start (BadInput): the member stays.
    let refined = match plan_gait(model.clone(), &fine, Some((&gait, "the coarser plan"))) {
        Ok(refined) => refined,
        Err(CliError::BadInput(_)) => return Ok(gait),
        Err(e) => return Err(e),
    };
    Ok(if planned_well(&refined.gait) {
        refined.gait
    } else {
        gait
    })
}

/// The gait at `req.speed` from the automatic seed ([`plan_from_seed`]) and its chain: `seed`
/// when planned directly, else the continuation's kept stages, e.g. `seed v0.20`, `v0.25`. Its
/// fallback to P1 and its refinement are `plan`'s own ([`from_p1_if_the_seed_fails`],
/// [`refine_if_unverified`]).
fn from_seed(model: &RobotModel, req: &PlanRequest) -> Result<(Gait, Vec<String>), CliError> {
    let seeded = plan_from_seed(model, req, SeedContinuation::default());
    let stages = from_p1_if_the_seed_fails(model, req, seeded)?;
    let mut stages = refine_if_unverified(model, req, stages)?;
    let last = stages.pop().expect("a continuation has a stage");
    if last.from.is_some() && stages.is_empty() {
        return Ok((last.planned.gait, vec!["P1".into()]));
    }
    let mut chain: Vec<String> = stages
        .iter()
        .filter(|s| s.kept)
        .map(|s| match s.from {
            None => format!("seed {}", member_name(s.speed)),
            Some(_) => member_name(s.speed),
        })
        .collect();
    if chain.is_empty() {
        chain.push("seed".into());
    }
    Ok((last.planned.gait, chain))
}

/// `verification` with the stable-orbit condition: a member whose step-to-step map has a
/// spectral radius ≥ 1 (or none that could be computed) is not verified.
fn with_stability(mut verification: VerificationRecord, radius: Option<f64>) -> VerificationRecord {
    if !radius.is_some_and(|r| r < 1.0) {
        verification.verified = false;
        verification
            .failed
            .push(ConditionKind::StableOrbit.label().to_string());
    }
    verification
}

/// The verification (with the stable-orbit condition unless `no_stability`), ρ and Poincaré
/// spectral radius of a member.
fn describe(gait: &Gait, no_stability: bool) -> (VerificationRecord, Option<f64>, Option<f64>) {
    let base = SimOptions::default();
    let verification = verification_of(gait);
    if no_stability {
        return (verification, None, None);
    }
    let rho = lyapunov_ratio(gait, &base, &RatioOptions::default())
        .ok()
        .map(|r| r.rho);
    let radius = poincare(gait, &walk_options(&base), POINCARE_STEP)
        .ok()
        .map(|p| p.spectral_radius);
    (with_stability(verification, radius), rho, radius)
}
