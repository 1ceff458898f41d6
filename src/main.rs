use clap::Parser;

use gaitlab::cli::{BatchCommand, Cli, Command, LibraryCommand, RobotCommand, StabilityCommand};
use gaitlab::commands::{
    batch, library, load_robot, plan, plot, reproduce, robot, simulate, stability, verify,
};
use gaitlab::error::CliError;
use gaitlab_sim::RobotModel;

fn run(cli: Cli) -> Result<i32, CliError> {
    // A robot file named on the command line is read first, whatever the command, so that a
    // missing or invalid one is exit 2 naming it even where the command would not use it.
    let robot = match &cli.robot {
        Some(path) => {
            Some(load_robot(path).map_err(|e| CliError::BadInput(format!("--robot: {e}")))?)
        }
        None => None,
    };
    if let (Some(path), Some(command)) = (&cli.robot, reads_gait(&cli.command)) {
        return Err(CliError::BadInput(format!(
            "--robot {}: `{command}` walks the robot stored in the gait file; --robot applies to \
             robot, plan, library build and plot without --gait{}",
            path.display(),
            if command == "simulate" {
                " (simulate --model-mismatch walks the gait on another robot deliberately)"
            } else {
                ""
            }
        )));
    }
    if let Some(r) = &robot {
        tracing::debug!(target: "gaitlab::cli", "robot `{}` from --robot", r.name);
    }
    let model = || robot.clone().unwrap_or_else(RobotModel::planar7);
    match cli.command {
        Command::Simulate(a) => simulate::run(robot.as_ref(), &a),
        Command::Verify(a) => verify::run(&a),
        Command::Reproduce(a) => reproduce::run(&a),
        Command::Batch(mut a) => {
            a.run.quiet = cli.quiet;
            batch::run_command(&a)
        }
        Command::Plan(mut a) => {
            a.quiet = cli.quiet;
            plan::run(model(), &a)
        }
        Command::Library(c) => library::run(model(), &c),
        Command::Plot(a) => plot::run(model(), &a),
        Command::Robot(RobotCommand::Show(a)) => robot::show(&model(), a.out.as_deref()),
        Command::Robot(RobotCommand::Urdf(a)) => robot::urdf(&model(), a.out.as_deref()),
        Command::Robot(RobotCommand::Eval(a)) => robot::eval(&model(), &a),
        Command::Stability(c) => stability::run(&c),
    }
}

/// The name of a command that reads its robot from a gait file (so `--robot` beside it is
/// refused, unless `simulate --model-mismatch` asks for a walk on another robot).
fn reads_gait(command: &Command) -> Option<&'static str> {
    match command {
        Command::Simulate(a) if !a.model_mismatch => Some("simulate"),
        Command::Verify(_) => Some("verify"),
        Command::Reproduce(_) => Some("reproduce"),
        Command::Batch(a) => Some(match a.command {
            Some(BatchCommand::Merge(_)) => "batch merge",
            None => "batch",
        }),
        Command::Plot(a) if a.gait.is_some() => Some("plot --gait"),
        Command::Library(LibraryCommand::Plot(_)) => Some("library plot"),
        Command::Stability(StabilityCommand::Sweep(_)) => Some("stability sweep"),
        _ => None,
    }
}

fn main() {
    restore_sigpipe();
    let cli = Cli::parse();
    gaitlab::logging::init(cli.verbose, cli.quiet);
    let code = match run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("gaitlab: error: {e}");
            e.exit_code()
        }
    };
    std::process::exit(code);
}

/// Rust ignores SIGPIPE, so a write to a closed pipe fails and println! panics; with the default
/// action the process ends when the reader goes away.
#[cfg(unix)]
fn restore_sigpipe() {
    // SAFETY: called first thing in main, before any thread exists; SIG_DFL is a valid action.
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
}

#[cfg(not(unix))]
fn restore_sigpipe() {}
