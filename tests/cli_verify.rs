//! `gaitlab verify` (and the stability report that ends `simulate`) on the shipped P1 gait: it verifies, a nudged Bézier coefficient breaks
//! impact invariance at the switch it belongs to, and the step-to-step map tells a stable
//! controller from an unstable one.

mod common;
use common::{gaitlab, p1};

#[test]
fn the_shipped_gait_verifies() {
    let o = gaitlab(&["verify", &p1()]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(0), "{out}");
    assert!(out.contains("verified: every condition holds"), "{out}");
    assert_eq!(
        out.matches("holds").count(),
        21,
        "20 conditions and the verdict: {out}"
    );
}

#[test]
fn a_nudged_coefficient_fails_invariance_at_its_switch() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("nudged.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(p1()).unwrap()).unwrap();
    // UA's first output (stance hip) at s = 0: its value right after FA → UA moves by 0.01 rad.
    let a = v["outputs"]["ua"]["alpha"][0][0].as_f64().unwrap();
    v["outputs"]["ua"]["alpha"][0][0] = (a + 0.01).into();
    std::fs::write(&path, v.to_string()).unwrap();
    let json = dir.path().join("report.json");
    let o = gaitlab(&[
        "verify",
        path.to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}");
    let line = out
        .lines()
        .find(|l| l.starts_with("impact invariance after FA → UA"))
        .expect("the FA → UA row");
    assert!(line.ends_with("FAILS"), "{line}");
    assert!(
        out.contains("NOT verified: impact invariance after FA → UA"),
        "{out}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(report["verified"], false);
}

#[test]
fn the_step_to_step_map_is_stable_at_the_papers_gains_and_not_at_tiny_ones() {
    let report = |extra: &[&str]| -> (f64, String, Option<i32>) {
        let mut args = vec!["verify", "--stability"];
        let path = p1();
        args.push(&path);
        args.extend_from_slice(extra);
        let o = gaitlab(&args);
        let out = String::from_utf8_lossy(&o.stdout).to_string();
        let line = out
            .lines()
            .find(|l| l.contains("spectral radius"))
            .unwrap_or_else(|| panic!("{out}"));
        let radius = line
            .split("spectral radius ")
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .and_then(|r| r.parse().ok())
            .unwrap_or_else(|| panic!("{line}"));
        (radius, out, o.status.code())
    };
    let (nominal, out, code) = report(&[]);
    assert!(nominal < 1.0, "{nominal}");
    assert_eq!(code, Some(0));
    // c₂ of ÿ = −225y − 15ẏ (closed form 7.5667) and the measured contraction are reported.
    assert!(out.contains("c2 = 7.566667e0"), "{out}");
    assert!(out.contains("measured contraction"), "{out}");
    assert!(!out.contains("perturbed walk stopped"), "{out}");
    // At 9/3 the orbit is unstable and the perturbed walk stops within a few steps (measured on
    // the shipped P1): the contraction is reported up to there, with the reason, and `verify`
    // fails on the stable-orbit condition alone.
    let (weak, out, code) = report(&["--kp", "9", "--kd", "3"]);
    assert!(weak > 1.0, "{weak}");
    assert_eq!(code, Some(1), "{out}");
    assert!(out.contains("then the perturbed walk stopped"), "{out}");
    assert!(
        out.contains("NOT verified: stable orbit: Poincaré spectral radius (< 1)\n"),
        "{out}"
    );
}

#[test]
fn bad_input_is_exit_2() {
    assert_eq!(
        gaitlab(&["verify", "/nonexistent.json"]).status.code(),
        Some(2)
    );
    assert_eq!(
        gaitlab(&["verify", &p1(), "--kp", "0"]).status.code(),
        Some(2)
    );
}

#[test]
fn simulate_ends_with_the_stability_report() {
    let dir = tempfile::tempdir().unwrap();
    let json = dir.path().join("run.json");
    let o = gaitlab(&[
        "simulate",
        &p1(),
        "--steps",
        "2",
        "--oa-torques",
        "qp",
        "--json",
        json.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let radius = v["stability"]["poincare"]["spectral_radius"]
        .as_f64()
        .unwrap();
    assert!(radius > 0.0 && radius < 1.0, "{radius}");
    // The quadratic certificate of (A3) on the step-to-step map: below 1, at or above the floor
    // r², seen to hold on perturbed walks (a first-order certificate is local).
    let cert = &v["stability"]["certificate"];
    let rho_cert = cert["rho_cert"].as_f64().unwrap();
    assert!(rho_cert < 1.0 && cert["certified"] == true, "{cert}");
    assert!(rho_cert >= cert["floor"].as_f64().unwrap(), "{cert}");
    assert!((cert["floor"].as_f64().unwrap() - radius * radius).abs() < 1e-12 * radius);
    assert!(cert["observed"]["radius"].as_f64().unwrap() > 0.0, "{cert}");
    // The three-phase chain: three stage ratios whose product is ρ_chain, at or above what P_F
    // certifies for the whole step and the floor, below 1, seen to hold on perturbed walks.
    let chain = &v["stability"]["chain"];
    let stages: Vec<f64> = chain["stage_ratios"]
        .as_array()
        .unwrap()
        .iter()
        .map(|g| g.as_f64().unwrap())
        .collect();
    let rho_chain = chain["rho_chain"].as_f64().unwrap();
    assert_eq!(stages.len(), 3);
    assert!((stages.iter().product::<f64>() - rho_chain).abs() <= 1e-12 * rho_chain);
    assert!(
        rho_chain >= chain["rho_step"].as_f64().unwrap() * (1.0 - 1e-9),
        "{chain}"
    );
    assert!(chain["rho_step"].as_f64().unwrap() >= radius * radius * (1.0 - 1e-9));
    assert!(rho_chain < 1.0 && chain["certified"] == true, "{chain}");
    assert!(
        chain["observed"]["radius"].as_f64().unwrap() > 0.0,
        "{chain}"
    );
    assert_eq!(v["stability"]["lyapunov"].as_array().unwrap().len(), 3);
    // The Lyapunov ratio of Eq. (44) with its ingredients.
    let ratio = &v["stability"]["ratio"];
    let rho = ratio["rho"].as_f64().unwrap();
    assert!(rho.is_finite() && rho > 0.0, "{ratio}");
    assert_eq!(ratio["a3_holds"].as_bool().unwrap(), rho < 1.0);
    assert_eq!(ratio["switches"].as_array().unwrap().len(), 3);
    assert_eq!(ratio["corrections"].as_array().unwrap().len(), 4);
}

#[test]
fn stability_sampling_options_are_checked() {
    for bad in [["--samples", "0"], ["--radius", "-1"]] {
        let o = gaitlab(&["verify", "--stability", &p1(), bad[0], bad[1]]);
        assert_eq!(o.status.code(), Some(2), "{bad:?}");
        assert!(
            String::from_utf8_lossy(&o.stderr).contains(bad[0]),
            "{bad:?}"
        );
    }
}

/// A reader that goes away (`gaitlab verify GAIT.json | head -1`) ends the process quietly: no
/// panic message, and on Unix the death by SIGPIPE that other tools have.
#[test]
fn a_closed_stdout_is_no_panic() {
    use std::process::{Command, Stdio};
    let mut child = Command::new(env!("CARGO_BIN_EXE_gaitlab"))
        .args(["verify", &p1()])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(out.status.signal(), Some(libc::SIGPIPE), "{:?}", out.status);
    }
}

/// The stability report's walks run in parallel; its bytes do not depend on the thread count.
#[test]
fn the_stability_report_is_the_same_on_one_and_two_threads() {
    use std::process::Command;
    let dir = tempfile::tempdir().unwrap();
    let report = |threads: &str| {
        let path = dir.path().join(format!("report-{threads}.json"));
        let o = Command::new(env!("CARGO_BIN_EXE_gaitlab"))
            .args([
                "verify",
                &p1(),
                "--stability",
                "--json",
                path.to_str().unwrap(),
            ])
            .env("RAYON_NUM_THREADS", threads)
            .output()
            .unwrap();
        assert_eq!(
            o.status.code(),
            Some(0),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        std::fs::read(&path).unwrap()
    };
    let one = report("1");
    assert!(String::from_utf8_lossy(&one).contains("spectral_radius"));
    assert_eq!(one, report("2"));
}

/// A gait file written before transversal touch-downs and planned torques (the P1 shipped until
/// 2026-12-18, kept as `tests/data/p1-grazing-toe-strike.json`) still reads. `verify` fails it
/// and names why: its toe strikes at zero speed (grazing), the height guard never fires, so the
/// walk runs past its planned OA; and it stores no planned OA torques.
#[test]
fn an_older_gait_with_a_grazing_toe_strike_reads_and_fails_verify_naming_it() {
    let path = format!(
        "{}/tests/data/p1-grazing-toe-strike.json",
        env!("CARGO_MANIFEST_DIR")
    );
    let o = gaitlab(&["verify", &path]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(o.status.code(), Some(1), "{out}");
    let row = |name: &str| {
        out.lines()
            .find(|l| l.starts_with(name))
            .unwrap_or_else(|| panic!("no row {name}: {out}"))
            .to_string()
    };
    assert!(row("transversal toe strike").ends_with("FAILS"), "{out}");
    assert!(
        row("OA torques reproduce the plan").contains("inf"),
        "{out}"
    );
    assert!(out.contains("NOT verified:"), "{out}");
}
