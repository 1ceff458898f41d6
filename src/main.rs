use clap::Parser;

use gaitlab::cli::{Cli, Command, RobotCommand};
use gaitlab::commands::{
    batch, library, load_robot, plan, plot, reproduce, robot, simulate, verify,
};
use gaitlab::error::CliError;

fn run(cli: Cli) -> Result<i32, CliError> {
    if let Command::Simulate(a) = &cli.command {
        return simulate::run(cli.robot.as_deref(), a);
    }
    if let Command::Verify(a) = &cli.command {
        return verify::run(a);
    }
    if let Command::Reproduce(a) = &cli.command {
        return reproduce::run(a);
    }
    if let Command::Batch(a) = &cli.command {
        return batch::run_command(a);
    }
    let model = load_robot(cli.robot.as_deref())?;
    if let Command::Plan(a) = &cli.command {
        return plan::run(model, a);
    }
    if let Command::Library(c) = &cli.command {
        return library::run(model, c);
    }
    if let Command::Plot(a) = &cli.command {
        return plot::run(model, a);
    }
    match cli.command {
        Command::Robot(RobotCommand::Show(a)) => robot::show(&model, a.out.as_deref()),
        Command::Robot(RobotCommand::Urdf(a)) => robot::urdf(&model, a.out.as_deref()),
        Command::Robot(RobotCommand::Eval(a)) => robot::eval(&model, &a),
        Command::Simulate(_)
        | Command::Plan(_)
        | Command::Verify(_)
        | Command::Reproduce(_)
        | Command::Batch(_)
        | Command::Library(_)
        | Command::Plot(_) => {
            unreachable!("handled above")
        }
    }
}

fn main() {
    gaitlab::allocator::retain_freed_memory();
    restore_sigpipe();
    let code = match run(Cli::parse()) {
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
