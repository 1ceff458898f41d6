//! Batch evaluation of gait families: gaits × scenarios (initial errors, pushes, model mismatch,
//! ground-height offsets), in parallel with rayon, one row per (gait, scenario).
//!
//! Tasks are numbered gait-major (task = gait · scenarios + scenario), evaluated independently
//! and collected in task order, so the rows are the same bytes whatever the thread count. A
//! shard K/N evaluates the tasks with task mod N = K − 1; [`merge`] puts shards back together
//! into exactly the rows of the unsharded run.

use std::path::PathBuf;

use gaitlab_sim::analysis::stability::{lyapunov_ratio, RatioOptions};
use gaitlab_sim::files::gait::Gait;
use gaitlab_sim::hybrid::{simulate, InitialCondition, Push, SimOptions, Termination};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// One scenario: what differs from the gait's nominal walk.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    /// Global-position error at the start (m).
    pub initial_error: f64,
    /// A hip impulse, if any.
    pub push: Option<Push>,
    /// Factors on every link's mass and on every link's pitch inertia of the simulated robot.
    pub mass_scale: f64,
    pub inertia_scale: f64,
    /// Height of the ground where the feet land (m): a step up (> 0) or down.
    pub ground_offset: f64,
}

/// The scenario lists; the batch runs their Cartesian product.
#[derive(Clone, Debug, PartialEq)]
pub struct ScenarioGrid {
    pub initial_errors: Vec<f64>,
    pub pushes: Vec<Option<Push>>,
    pub mass_scales: Vec<f64>,
    pub inertia_scales: Vec<f64>,
    pub ground_offsets: Vec<f64>,
}

impl ScenarioGrid {
    /// How many scenarios the product holds, counted without building it (saturating).
    pub fn count(&self) -> u128 {
        [
            self.initial_errors.len(),
            self.pushes.len(),
            self.mass_scales.len(),
            self.inertia_scales.len(),
            self.ground_offsets.len(),
        ]
        .iter()
        .fold(1u128, |a, &n| a.saturating_mul(n as u128))
    }

    /// Every combination, initial error outermost, ground offset innermost.
    pub fn scenarios(&self) -> Vec<Scenario> {
        let mut out = Vec::new();
        for &initial_error in &self.initial_errors {
            for push in &self.pushes {
                for &mass_scale in &self.mass_scales {
                    for &inertia_scale in &self.inertia_scales {
                        for &ground_offset in &self.ground_offsets {
                            out.push(Scenario {
                                initial_error,
                                push: *push,
                                mass_scale,
                                inertia_scale,
                                ground_offset,
                            });
                        }
                    }
                }
            }
        }
        out
    }
}

/// Most steps of one walk (simulate, reproduce, batch): a walk keeps its per-step summaries and
/// its trace in memory, about 35 kB per step for planar7 (peak RSS measured: 6.6 MB at 10 steps,
/// 9.9 MB at 100, 40 MB at 1000), and `--trace` adds its text, 72 kB per step, built whole
/// before its atomic write; so 1000 steps bound a walk to about 0.15 GB. The longest walk the
/// paper and SPEC ask for is 40 steps.
pub const MAX_WALK_STEPS: usize = 1000;

/// Most walks (gaits × scenarios) of one batch: each keeps a result row of a few hundred bytes,
/// and 100 000 walks are already hours of work on a laptop.
pub const MAX_BATCH_WALKS: u128 = 100_000;

/// The number of walks of `gaits` gaits over `grid`, refused above [`MAX_BATCH_WALKS`] with the
/// count in the message, before anything is built.
pub fn check_work(gaits: usize, grid: &ScenarioGrid) -> Result<usize, String> {
    let walks = grid.count().saturating_mul(gaits as u128);
    if walks > MAX_BATCH_WALKS {
        return Err(format!(
            "{gaits} gaits × {} scenarios = {walks} walks: at most {MAX_BATCH_WALKS} in one batch (split it with --shard or fewer values)",
            grid.count()
        ));
    }
    Ok(walks as usize)
}

/// A gait of the batch: its name in the output and where it is read from.
#[derive(Clone, Debug, PartialEq)]
pub struct Member {
    pub name: String,
    pub path: PathBuf,
}

/// How every walk of the batch runs.
#[derive(Clone, Debug)]
pub struct BatchOptions {
    pub steps: usize,
    /// The controller and simulator settings (gains, torque solver, x̄_d).
    pub sim: SimOptions,
    /// The Lyapunov ratio of each gait, once per gait (`None`: not computed).
    pub ratio: Option<RatioOptions>,
    /// Shard `(k, n)`, 1 ≤ k ≤ n: the tasks with task mod n = k − 1.
    pub shard: (usize, usize),
}

/// One result row.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchRow {
    pub task: usize,
    pub tasks: usize,
    pub gait: String,
    pub scenario: usize,
    pub initial_error: f64,
    /// "T:PX:PZ" or "none".
    pub push: String,
    pub mass_scale: f64,
    pub inertia_scale: f64,
    pub ground_offset: f64,
    /// "ok" (every step walked, no violation), "violations" (walked, with violations) or
    /// "stopped" (fell, a guard not reached, a model failure). A gait that cannot be read is no
    /// row: [`run`] refuses the batch (exit 2).
    pub status: String,
    pub steps: usize,
    pub steps_walked: usize,
    pub termination: String,
    pub max_position_error: Option<f64>,
    pub final_position_error: Option<f64>,
    pub final_modified_position_error: Option<f64>,
    pub violations: usize,
    pub first_violation: Option<String>,
    /// ρ = 2c₂F L̄²/c₁F of the gait (Eq. 44) under the batch's controller.
    pub rho: Option<f64>,
}

/// The CSV header of [`BatchRow`], in field order.
pub const CSV_HEADER: &str = "task,tasks,gait,scenario,initial_error,push,mass_scale,inertia_scale,ground_offset,status,steps,steps_walked,termination,max_position_error,final_position_error,final_modified_position_error,violations,first_violation,rho";

fn csv_field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

/// A result in scientific notation, shortest round trip (`4.38e-11`); empty when absent.
fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x:e}"))
}

impl BatchRow {
    /// One CSV line (every f64 in shortest round-trip notation, so exact).
    pub fn csv(&self) -> String {
        [
            self.task.to_string(),
            self.tasks.to_string(),
            csv_field(&self.gait),
            self.scenario.to_string(),
            self.initial_error.to_string(),
            csv_field(&self.push),
            self.mass_scale.to_string(),
            self.inertia_scale.to_string(),
            self.ground_offset.to_string(),
            self.status.clone(),
            self.steps.to_string(),
            self.steps_walked.to_string(),
            csv_field(&self.termination),
            opt(self.max_position_error),
            opt(self.final_position_error),
            opt(self.final_modified_position_error),
            self.violations.to_string(),
            csv_field(self.first_violation.as_deref().unwrap_or("")),
            opt(self.rho),
        ]
        .join(",")
    }
}

/// The rows as CSV (header first) and as JSON lines.
pub fn render(rows: &[BatchRow]) -> (String, String) {
    let mut csv = String::from(CSV_HEADER);
    csv.push('\n');
    let mut jsonl = String::new();
    for r in rows {
        csv.push_str(&r.csv());
        csv.push('\n');
        jsonl.push_str(&serde_json::to_string(r).expect("a row serializes"));
        jsonl.push('\n');
    }
    (csv, jsonl)
}

fn push_text(p: &Option<Push>) -> String {
    p.map_or("none".into(), |p| {
        format!("{}:{}:{}", p.time, p.impulse[0], p.impulse[1])
    })
}

/// The simulated plant of a scenario: the gait's robot with scaled masses and inertias.
pub fn plant(gait: &Gait, s: &Scenario) -> Gait {
    let mut g = gait.clone();
    let r = &mut g.robot;
    for link in [&mut r.torso, &mut r.thigh, &mut r.shank] {
        link.mass *= s.mass_scale;
        link.inertia *= s.inertia_scale;
    }
    r.foot.mass *= s.mass_scale;
    r.foot.inertia *= s.inertia_scale;
    g
}

/// A member's gait and its ρ (when the shard walks it and ρ is asked for).
struct Loaded {
    gait: Gait,
    rho: Option<f64>,
}

/// Reads `member`; a file that cannot be read or parsed is bad input, named in the message.
fn load(member: &Member, opts: &BatchOptions, needed: bool) -> Result<Loaded, String> {
    let gait = Gait::from_file(&member.path)
        .map_err(|e| crate::commands::with_path(&member.path, e.to_string()))?;
    let rho = match (&opts.ratio, needed) {
        (Some(ro), true) => lyapunov_ratio(&gait, &opts.sim, ro).ok().map(|r| r.rho),
        _ => None,
    };
    Ok(Loaded { gait, rho })
}

#[allow(clippy::too_many_arguments)]
fn evaluate(
    task: usize,
    tasks: usize,
    member: &Member,
    loaded: &Loaded,
    index: usize,
    scenario: &Scenario,
    opts: &BatchOptions,
) -> BatchRow {
    let mut row = BatchRow {
        task,
        tasks,
        gait: member.name.clone(),
        scenario: index,
        initial_error: scenario.initial_error,
        push: push_text(&scenario.push),
        mass_scale: scenario.mass_scale,
        inertia_scale: scenario.inertia_scale,
        ground_offset: scenario.ground_offset,
        status: String::new(),
        steps: opts.steps,
        steps_walked: 0,
        termination: String::new(),
        max_position_error: None,
        final_position_error: None,
        final_modified_position_error: None,
        violations: 0,
        first_violation: None,
        rho: loaded.rho,
    };
    let gait = plant(&loaded.gait, scenario);
    let sim = SimOptions {
        steps: opts.steps,
        pushes: scenario.push.into_iter().collect(),
        ground_offset: scenario.ground_offset,
        keep_trace: false,
        ..opts.sim.clone()
    };
    let run = simulate(
        &gait,
        &InitialCondition::from_gait(&gait, scenario.initial_error),
        &sim,
    );
    let violations: Vec<_> = run.violations().collect();
    row.status = match (&run.termination, violations.is_empty()) {
        (Termination::Completed, true) => "ok",
        (Termination::Completed, false) => "violations",
        _ => "stopped",
    }
    .into();
    row.steps_walked = run.steps_completed();
    row.termination = run.termination.to_string();
    row.max_position_error = Some(
        run.steps
            .iter()
            .map(|s| s.peak_position_error)
            .fold(0.0, f64::max),
    );
    row.final_position_error = Some(run.final_position_error);
    row.final_modified_position_error = Some(run.final_modified_position_error);
    row.violations = violations.len();
    row.first_violation = violations.first().map(|v| v.to_string());
    row
}

/// Runs the batch's shard on the current rayon pool; `progress` is called once per finished
/// task (from any thread). Every member is read first, in every shard (so each shard's exit
/// code is the same): one that cannot be read is the error, naming its file, and nothing walks.
pub fn run(
    members: &[Member],
    grid: &ScenarioGrid,
    opts: &BatchOptions,
    progress: &(dyn Fn() + Sync),
) -> Result<Vec<BatchRow>, String> {
    let scenarios = grid.scenarios();
    let (k, n) = opts.shard;
    let tasks = members.len() * scenarios.len();
    let selected: Vec<usize> = (0..tasks).filter(|t| t % n == k - 1).collect();
    let mut needed = vec![false; members.len()];
    for t in &selected {
        needed[t / scenarios.len()] = true;
    }
    // Each member read (and its ρ computed when needed) once, in member order.
    let loaded: Vec<Loaded> = members
        .par_iter()
        .zip(&needed)
        .map(|(m, &need)| load(m, opts, need))
        .collect::<Result<_, _>>()?;
    Ok(selected
        .par_iter()
        .map(|&task| {
            let (m, s) = (task / scenarios.len(), task % scenarios.len());
            let row = evaluate(task, tasks, &members[m], &loaded[m], s, &scenarios[s], opts);
            progress();
            row
        })
        .collect())
}

/// Why shards do not merge.
#[derive(Debug, PartialEq, Eq)]
pub struct MergeError(pub String);

/// Puts the rows of shards (in any order) back into task order, checking that every task of the
/// batch appears exactly once.
pub fn merge(mut rows: Vec<BatchRow>) -> Result<Vec<BatchRow>, MergeError> {
    let tasks = rows
        .first()
        .map(|r| r.tasks)
        .ok_or_else(|| MergeError("no rows to merge".into()))?;
    if let Some(r) = rows.iter().find(|r| r.tasks != tasks) {
        return Err(MergeError(format!(
            "task {} belongs to a batch of {} tasks, the others to one of {tasks}",
            r.task, r.tasks
        )));
    }
    rows.sort_by_key(|r| r.task);
    for (expected, r) in rows.iter().enumerate() {
        if r.task != expected {
            return Err(MergeError(if r.task < expected {
                format!("task {} appears twice", r.task)
            } else {
                format!("task {expected} is missing (no shard holds it)")
            }));
        }
    }
    if rows.len() != tasks {
        return Err(MergeError(format!(
            "tasks {}..{tasks} are missing (no shard holds them)",
            rows.len()
        )));
    }
    Ok(rows)
}
