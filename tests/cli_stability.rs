//! `gaitlab stability sweep`: the CSV and figure over a gain grid, each point equal to what
//! `verify --stability` reports at those gains, and bad input.

mod common;
use common::{gaitlab, p1};

#[test]
fn a_sweep_matches_verify_at_each_gain() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = dir.path().join("p1-gains");
    let o = gaitlab(&[
        "stability",
        "sweep",
        &p1(),
        "--kp",
        "100,225",
        "--kd",
        "15",
        "--out",
        prefix.to_str().unwrap(),
    ]);
    let out = String::from_utf8_lossy(&o.stdout);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{out}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let csv = std::fs::read_to_string(prefix.with_extension("csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(
        lines.next(),
        Some("kp,kd,spectral_radius,rho_cert,rho_chain,rho_paper")
    );
    let rows: Vec<Vec<f64>> = lines
        .map(|l| l.split(',').map(|c| c.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 2, "{csv}");
    let svg = std::fs::read_to_string(prefix.with_extension("svg")).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("K_d = 15"),
        "{}",
        &svg[..200]
    );
    for row in &rows {
        let (kp, kd, radius, rho_cert, rho_chain, rho) =
            (row[0], row[1], row[2], row[3], row[4], row[5]);
        assert!(radius > 0.0 && radius < 1.0, "{row:?}");
        assert!(rho_cert >= radius * radius && rho_cert < 1.0, "{row:?}");
        // The chain bounds the same step's fall stage by stage: never below the floor.
        assert!(rho_chain >= radius * radius && rho_chain < 1.0, "{row:?}");
        assert!(
            rho > 1.0,
            "the paper's ρ at these gains stays above 1: {row:?}"
        );
        let json = dir.path().join(format!("verify-{kp}.json"));
        let v = gaitlab(&[
            "verify",
            "--stability",
            &p1(),
            "--kp",
            &kp.to_string(),
            "--kd",
            &kd.to_string(),
            "--json",
            json.to_str().unwrap(),
        ]);
        assert_eq!(v.status.code(), Some(0));
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
        let stability = &report["stability"];
        let same = |a: f64, b: f64| (a - b).abs() <= 1e-6 * b.abs();
        assert!(same(
            radius,
            stability["poincare"]["spectral_radius"].as_f64().unwrap()
        ));
        assert!(same(
            rho_cert,
            stability["certificate"]["rho_cert"].as_f64().unwrap()
        ));
        assert!(same(
            rho_chain,
            stability["chain"]["rho_chain"].as_f64().unwrap()
        ));
        assert!(same(rho, stability["ratio"]["rho"].as_f64().unwrap()));
    }
}

#[test]
fn bad_gains_are_exit_2_naming_the_option() {
    let dir = tempfile::tempdir().unwrap();
    let prefix = dir.path().join("x");
    for (kp, kd, needle) in [
        ("-1", "15", "--kp"),
        ("225", "0", "--kd"),
        ("NaN", "15", "--kp"),
    ] {
        let o = gaitlab(&[
            "stability",
            "sweep",
            &p1(),
            "--kp",
            kp,
            "--kd",
            kd,
            "--out",
            prefix.to_str().unwrap(),
        ]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{err}");
        assert!(err.contains(needle), "{err}");
    }
    assert!(!prefix.with_extension("csv").exists());
}
