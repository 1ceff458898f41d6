//! `library plot` over members whose values plotters cannot place on a log or linear axis.

use super::{library, member};
use crate::common::sandbox::Sandbox;

#[test]
fn library_plot_with_extreme_values_finishes_and_marks_them() {
    let sb = Sandbox::new();
    let cases = [
        ("rho", 1e308),
        ("rho", 5e-324),
        ("rho", f64::MIN_POSITIVE),
        ("objective", 1e308),
        ("objective", -1e308),
        ("step_length", 1e-300),
    ];
    for (key, value) in cases {
        let (mut a, mut b) = (member("a", "m.json"), member("b", "m2.json"));
        a["rho"] = 0.5.into();
        b["speed"] = 0.3.into();
        b["rho"] = 0.7.into();
        b[key] = value.into();
        library(&sb, serde_json::json!([a, b]));
        std::fs::copy(sb.path("lib/m.json"), sb.path("lib/m2.json")).unwrap();
        // run() fails the test past 10 s: plotters' log axis looped on 1e308.
        let (_, err) = sb.run(&["library", "plot", "lib"], 0);
        let svg = std::fs::read_to_string(sb.path("lib/library.svg")).unwrap();
        roxmltree::Document::parse(&svg).expect("a well-formed SVG");
        if key == "rho" && !(1e-300..=1e300).contains(&value) {
            assert!(
                err.contains("ρ") && err.contains("out of range"),
                "{key}={value}: {err}"
            );
            assert!(
                svg.contains("out of range"),
                "{key}={value}: the figure says so"
            );
        }
    }
}
