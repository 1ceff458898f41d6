//! `gaitlab batch`: gaits × scenarios in parallel, and `gaitlab batch merge` for shards.

use std::io::IsTerminal;
use std::path::{Path, PathBuf};

use gaitlab_sim::analysis::stability::RatioOptions;
use gaitlab_sim::files::schema;
use gaitlab_sim::hybrid::{Push, SimOptions};
use indicatif::{ProgressBar, ProgressStyle};

use crate::batch::{check_work, merge, render, run, BatchOptions, BatchRow, Member, ScenarioGrid};
use crate::cli::{BatchArgs, BatchCommand, BatchRunArgs, MergeArgs};
use crate::error::CliError;
use crate::files::{refuse_output_equal_input, verify_set, write_set};
use crate::library::LibraryIndex;

/// `gaitlab batch …`.
pub fn run_command(args: &BatchArgs) -> Result<i32, CliError> {
    match &args.command {
        Some(BatchCommand::Merge(m)) => merge_command(m),
        None => batch(&args.run),
    }
}

/// The batch's gaits: the files given, or the members of an index.
fn members(args: &BatchRunArgs) -> Result<Vec<Member>, CliError> {
    let list = match &args.index {
        Some(path) => LibraryIndex::from_file(path)
            .map_err(CliError::BadInput)?
            .member_paths(path),
        None => args
            .gaits
            .iter()
            .map(|p| (p.display().to_string(), p.clone()))
            .collect(),
    };
    if list.is_empty() {
        return Err(CliError::BadInput(
            "no gaits: give gait files or --index DIR/index.json".into(),
        ));
    }
    Ok(list
        .into_iter()
        .map(|(name, path)| Member { name, path })
        .collect())
}

/// The scenario lists of the command line (clap parsed and range-checked each value).
fn grid(args: &BatchRunArgs) -> ScenarioGrid {
    let mut pushes: Vec<Option<Push>> = vec![None];
    pushes.extend(args.push.iter().map(|p| Some(p.0)));
    ScenarioGrid {
        initial_errors: args.initial_error.clone(),
        pushes,
        mass_scales: args.mass_scale.clone(),
        inertia_scales: args.inertia_scale.clone(),
        ground_offsets: args.ground_offset.clone(),
    }
}

fn write_outputs(prefix: &Path, rows: &[BatchRow]) -> Result<(), CliError> {
    let (csv, jsonl) = render(rows);
    let with = |ext: &str| -> PathBuf {
        let mut name = prefix.as_os_str().to_owned();
        name.push(ext);
        PathBuf::from(name)
    };
    write_set(&[
        (&with(".csv"), csv.as_bytes()),
        (&with(".jsonl"), jsonl.as_bytes()),
    ])
}

/// Refuses an output prefix whose `.csv`, `.jsonl` or `.set.json` (the set's manifest) is one
/// of the `inputs`.
fn refuse_prefix_equal_input(prefix: &Path, inputs: &[&Path]) -> Result<(), CliError> {
    let with = |ext: &str| -> PathBuf {
        let mut name = prefix.as_os_str().to_owned();
        name.push(ext);
        PathBuf::from(name)
    };
    let (csv, jsonl, set) = (with(".csv"), with(".jsonl"), with(".set.json"));
    refuse_output_equal_input(&[&csv, &jsonl, &set], inputs)
}

/// One line per gait: scenarios, how they ended, the largest final error, ρ.
fn print_summary(rows: &[BatchRow]) {
    println!(
        "{:<40} {:>9} {:>5} {:>10} {:>8} {:>13} {:>11}",
        "gait", "scenarios", "ok", "violations", "stopped", "max final |e|", "ρ"
    );
    let mut names: Vec<&str> = rows.iter().map(|r| r.gait.as_str()).collect();
    names.dedup();
    for name in names {
        let mine: Vec<&BatchRow> = rows.iter().filter(|r| r.gait == name).collect();
        let count = |s: &str| mine.iter().filter(|r| r.status == s).count();
        let worst = mine
            .iter()
            .filter_map(|r| r.final_position_error)
            .fold(None, |a: Option<f64>, e| Some(a.map_or(e, |a| a.max(e))));
        println!(
            "{:<40} {:>9} {:>5} {:>10} {:>8} {:>13} {:>11}",
            name,
            mine.len(),
            count("ok"),
            count("violations"),
            count("stopped"),
            worst.map_or("—".into(), |e| format!("{e:.3e}")),
            mine[0].rho.map_or("—".into(), |r| format!("{r:.3e}"))
        );
    }
}

fn batch(args: &BatchRunArgs) -> Result<i32, CliError> {
    let members = members(args)?;
    let grid = grid(args);
    let shard = (args.shard.k, args.shard.n);
    check_work(members.len(), &grid).map_err(CliError::BadInput)?;
    if let Some(prefix) = &args.out {
        let inputs: Vec<&Path> = members
            .iter()
            .map(|m| m.path.as_path())
            .chain(args.index.as_deref())
            .collect();
        refuse_prefix_equal_input(prefix, &inputs)?;
    }
    let opts = BatchOptions {
        steps: args.steps,
        sim: SimOptions {
            torque_solver: args.oa_torques.solver(),
            ..SimOptions::default()
        },
        ratio: (!args.no_rho).then(RatioOptions::default),
        shard,
    };
    let scenarios = grid.scenarios().len();
    let tasks = members.len() * scenarios;
    let mine = (0..tasks).filter(|t| t % shard.1 == shard.0 - 1).count() as u64;
    let bar = if std::io::stderr().is_terminal() && !args.quiet {
        let bar = ProgressBar::new(mine);
        bar.set_style(
            ProgressStyle::with_template("{bar:40} {pos}/{len} walks, {per_sec}, ETA {eta}")
                .expect("a valid template"),
        );
        bar
    } else {
        ProgressBar::hidden()
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads.unwrap_or(0))
        .build()
        .map_err(|e| CliError::Failed(format!("thread pool: {e}")))?;
    let clock = std::time::Instant::now();
    let rows = pool
        .install(|| run(&members, &grid, &opts, &|| bar.inc(1)))
        .map_err(CliError::BadInput)?;
    bar.finish_and_clear();
    let seconds = clock.elapsed().as_secs_f64();
    print_summary(&rows);
    println!(
        "{} walks of {} steps ({} gaits × {} scenarios{}) in {seconds:.2} s on {} threads: {:.1} walks/s",
        rows.len(),
        args.steps,
        members.len(),
        scenarios,
        if shard.1 > 1 {
            format!(", shard {}/{}", shard.0, shard.1)
        } else {
            String::new()
        },
        pool.current_num_threads(),
        rows.len() as f64 / seconds
    );
    if let Some(prefix) = &args.out {
        write_outputs(prefix, &rows)?;
    }
    Ok(0)
}

fn merge_command(args: &MergeArgs) -> Result<i32, CliError> {
    let inputs: Vec<&Path> = args.shards.iter().map(|p| p.as_path()).collect();
    refuse_prefix_equal_input(&args.out, &inputs)?;
    let mut rows = Vec::new();
    for path in &args.shards {
        verify_set(path)?;
        let text = schema::read_text(path)
            .map_err(|e| CliError::BadInput(format!("{}: {e}", path.display())))?;
        for (i, line) in text
            .lines()
            .enumerate()
            .filter(|(_, l)| !l.trim().is_empty())
        {
            let row: BatchRow = schema::parse_json(line, "batch row")
                .and_then(|v| schema::deserialize_value(v, "batch row"))
                .map_err(|e| {
                    CliError::BadInput(format!("{} line {}: {e}", path.display(), i + 1))
                })?;
            rows.push(row);
        }
    }
    let rows = merge(rows).map_err(|e| CliError::BadInput(format!("merge: {}", e.0)))?;
    write_outputs(&args.out, &rows)?;
    println!(
        "merged {} rows from {} shards",
        rows.len(),
        args.shards.len()
    );
    Ok(0)
}
