//! Writes the automatic seed of P1 as a gait file (to inspect it with `gaitlab simulate`).
//! `cargo run --release -p gaitlab-planner --example seed_gait -- OUT.json [T_F T_U T_O]`
use gaitlab_planner::seed::{seed, SeedShape};
use gaitlab_planner::transcription::problem::GaitProblem;
use gaitlab_planner::transcription::solution::to_gait;
use gaitlab_sim::{Domain, RobotModel};

fn main() {
    let out = std::env::args().nth(1).expect("OUT.json");
    let p = GaitProblem::new(RobotModel::planar7(), 0.2, -0.14, 10, 5);
    let mut shape = SeedShape::for_speed(0.2, -0.14);
    for (i, a) in std::env::args().skip(2).take(3).enumerate() {
        shape.durations[Domain::ALL[i]] = a.parse().expect("a duration");
    }
    let x = seed(&p, &shape);
    std::fs::write(&out, to_gait(&p, &x).to_json()).expect("writable");
}
