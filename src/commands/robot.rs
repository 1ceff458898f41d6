//! `gaitlab robot show | urdf | eval`.

use std::path::Path;

use gaitlab_sim::model::dynamics::{constrained_dynamics, mass_matrix_and_bias};
use gaitlab_sim::model::kinematics::standing_configuration;
use gaitlab_sim::model::urdf;
use gaitlab_sim::topology::Axis;
use gaitlab_sim::{ContactPoint, Kinematics, RobotModel, VectorQ, VectorU};
use serde_json::{json, Map, Value};

use super::exactly;
use crate::cli::EvalArgs;
use crate::error::CliError;
use crate::files::emit;

/// Schema tag of `robot eval`'s output.
pub const EVAL_SCHEMA: &str = "gaitlab.robot-eval/1";

/// Prints (or writes) the robot file.
pub fn show(model: &RobotModel, out: Option<&Path>) -> Result<i32, CliError> {
    emit(&(model.to_json() + "\n"), out)?;
    Ok(0)
}

/// Prints (or writes) the URDF of the robot.
pub fn urdf(model: &RobotModel, out: Option<&Path>) -> Result<i32, CliError> {
    emit(&urdf::to_urdf(model), out)?;
    Ok(0)
}

fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Value {
    Value::Array(
        (0..R)
            .map(|i| json!((0..C).map(|j| m[(i, j)]).collect::<Vec<_>>()))
            .collect(),
    )
}

/// The model at one state as one JSON object.
pub fn evaluate(model: &RobotModel, args: &EvalArgs) -> Result<Value, CliError> {
    let q = match &args.q {
        Some(v) => VectorQ::from_vec(exactly("q", v, 9)?),
        None => standing_configuration(model),
    };
    let dq = match &args.dq {
        Some(v) => VectorQ::from_vec(exactly("dq", v, 9)?),
        None => VectorQ::zeros(),
    };
    let kin = Kinematics::new(model, &q, &dq);
    let (m, c) = mass_matrix_and_bias(model, &kin);
    let mut contacts = Map::new();
    for point in ContactPoint::ALL {
        let pk = kin.contact(model, point);
        contacts.insert(
            point.name().into(),
            json!({ "p": [pk.p.x, pk.p.y], "J": rows(&pk.J), "Jdot_qdot": [pk.Jdot_qdot.x, pk.Jdot_qdot.y] }),
        );
    }
    let mut out = json!({
        "schema": EVAL_SCHEMA,
        "robot": model.name,
        "q": q.as_slice(),
        "dq": dq.as_slice(),
        "M": rows(&m),
        "bias": c.as_slice(),
        "contacts": contacts,
    });
    if let Some(domain) = args.domain {
        let u = match &args.u {
            Some(v) => VectorU::from_vec(exactly("u", v, 6)?),
            None => VectorU::zeros(),
        };
        let sol = constrained_dynamics(model, domain, &q, &dq, &u)?;
        let names: Vec<String> = domain
            .contacts()
            .rows
            .iter()
            .map(|r| {
                format!(
                    "{}_{}",
                    r.point.name(),
                    if r.axis == Axis::X { "x" } else { "z" }
                )
            })
            .collect();
        out["domain"] = json!(domain.name());
        out["u"] = json!(u.as_slice());
        out["ddq"] = json!(sol.ddq.as_slice());
        out["lambda"] = json!(sol.lambda.as_slice());
        out["lambda_rows"] = json!(names);
    }
    crate::files::refuse_non_finite(&out)?;
    Ok(out)
}

/// `gaitlab robot eval`.
pub fn eval(model: &RobotModel, args: &EvalArgs) -> Result<i32, CliError> {
    let v = evaluate(model, args)?;
    println!(
        "{}",
        serde_json::to_string_pretty(&v).expect("finite values serialize")
    );
    Ok(0)
}
