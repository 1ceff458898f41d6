//! Writes the automatic seed of P1 as a gait file (to inspect it with `gaitlab simulate`).
//! `cargo run --release -p gaitlab-planner --example seed_gait -- OUT.json [T_F T_U T_O]`;
//! `GAITLAB_ROBOT=robot.json` seeds that robot at its scaled x_0 instead.
use gaitlab_planner::seed::{seed, SeedShape};
use gaitlab_planner::transcription::problem::{GaitProblem, ScaledDefaults};
use gaitlab_planner::transcription::solution::to_gait;
use gaitlab_sim::{Domain, RobotModel};

fn main() {
    let out = std::env::args().nth(1).expect("OUT.json");
    let model = match std::env::var("GAITLAB_ROBOT") {
        Ok(path) => RobotModel::from_file(std::path::Path::new(&path)).expect("a robot file"),
        Err(_) => RobotModel::planar7(),
    };
    let x0 = ScaledDefaults::for_robot(&model).x0;
    let p = GaitProblem::new(model, 0.2, x0, 10, 5);
    let mut shape = SeedShape::for_problem(&p);
    for (i, a) in std::env::args().skip(2).take(3).enumerate() {
        shape.durations[Domain::ALL[i]] = a.parse().expect("a duration");
    }
    let x = seed(&p, &shape);
    std::fs::write(&out, to_gait(&p, &x).to_json()).expect("writable");
}
