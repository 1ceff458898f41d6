//! Figures: `gaitlab simulate --plot` and `gaitlab plot` write every figure; each SVG parses
//! and holds the expected series; the animation page holds every frame.

use std::path::Path;
use std::process::Command;

mod common;
use common::{gaitlab, p1};

/// Data curves of an SVG: polylines of more than two points (mesh and limit lines have two).
fn curves(path: &Path) -> Vec<usize> {
    let text = std::fs::read_to_string(path).unwrap();
    let doc =
        roxmltree::Document::parse(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    doc.descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .map(|n| {
            n.attribute("points")
                .unwrap_or("")
                .split_whitespace()
                .count()
        })
        .collect()
}

fn count_tag(path: &Path, tag: &str) -> usize {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    doc.descendants().filter(|n| n.has_tag_name(tag)).count()
}

fn texts(path: &Path) -> String {
    let text = std::fs::read_to_string(path).unwrap();
    let doc = roxmltree::Document::parse(&text).unwrap();
    doc.descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text().map(str::trim))
        .collect::<Vec<_>>()
        .join("|")
}

#[test]
fn every_figure_is_written_parses_and_holds_its_series() {
    let dir = tempfile::tempdir().unwrap();
    let figs = dir.path().join("figs");
    let trace = dir.path().join("trace.csv");
    let o = gaitlab(&[
        "simulate",
        &p1(),
        "--no-stability",
        "--steps",
        "3",
        "--initial-error",
        "0.02",
        "--trace",
        trace.to_str().unwrap(),
        "--plot",
        figs.to_str().unwrap(),
    ]);
    assert!(
        o.status.code().is_some(),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let long = |p: &Path| curves(p).into_iter().filter(|&n| n > 2).count();
    // Fig. 3: x_b, x_d, x̄_d above; x_b − x_d and x_b − x̄_d below; the domains shaded.
    let fig3 = figs.join("fig3_global_position.svg");
    assert_eq!(long(&fig3), 5);
    assert!(
        count_tag(&fig3, "rect") >= 9,
        "three steps of three domains shaded"
    );
    let labels = texts(&fig3);
    for l in ["x_b", "x_d", "x̄_d", "t (s)", "x (m)"] {
        assert!(labels.contains(l), "{l} in {labels}");
    }
    // Fig. 4: one curve per joint.
    let fig4 = figs.join("fig4_phase_portraits.svg");
    assert_eq!(long(&fig4), 6);
    assert!(texts(&fig4).contains("q̇ (rad/s)"));
    // Torques: one curve per joint and ± its limit (two-point lines).
    let torques = figs.join("torques.svg");
    assert_eq!(long(&torques), 6);
    assert!(texts(&torques).contains("u (N·m)"));
    // Contact forces and friction margins: a point per held sample; tracking errors per domain.
    assert!(count_tag(&figs.join("contact_forces.svg"), "circle") > 100);
    let errors = figs.join("tracking_errors.svg");
    for d in ["FA", "UA", "OA"] {
        assert!(texts(&errors).contains(&format!("Tracking error in {d}")));
    }
    // Stick figures: a labelled frame ("FA 0.42 s") per instant, at least 10, and per frame a
    // stance and a swing leg (hip, knee, ankle, heel, toe, ankle: six points each).
    let strip = figs.join("stick_figures.svg");
    let labels = texts(&strip);
    let frames = labels
        .split('|')
        .filter(|t| ["FA ", "UA ", "OA "].iter().any(|d| t.starts_with(d)) && t.ends_with(" s"))
        .count();
    let legs = curves(&strip).iter().filter(|&&n| n == 6).count();
    assert!(frames >= 10, "{labels}");
    assert_eq!(legs, 2 * frames);
    // The animation holds ⌈30 T⌉ + 1 frames of three polylines each.
    let html = std::fs::read_to_string(figs.join("walk.html")).unwrap();
    let json = html
        .split("const frames = ")
        .nth(1)
        .and_then(|r| r.split(";\n").next())
        .unwrap();
    let frames: Vec<serde_json::Value> = serde_json::from_str(json).unwrap();
    let t_end = frames.last().unwrap()["t"].as_f64().unwrap();
    assert!(
        frames.len() >= (t_end * 30.0) as usize,
        "{} frames to {t_end} s",
        frames.len()
    );
    assert!(frames.iter().all(|f| f["l"].as_array().unwrap().len() == 3));
    // `gaitlab plot` of the trace, x_d fitted to the FA rows, draws the same figures.
    let again = dir.path().join("again");
    let o = gaitlab(&[
        "plot",
        trace.to_str().unwrap(),
        "--out",
        again.to_str().unwrap(),
    ]);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    for name in gaitlab::figures::FIGURES {
        assert_eq!(
            std::fs::read(figs.join(name)).unwrap(),
            std::fs::read(again.join(name)).unwrap(),
            "{name}"
        );
    }
}

#[test]
fn bad_plot_input_is_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let bogus = dir.path().join("bogus.csv");
    std::fs::write(&bogus, "a,b,c\n1,2,3\n").unwrap();
    let out = dir.path().join("out");
    let o = gaitlab(&[
        "plot",
        bogus.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("line 1"));
    let trace = dir.path().join("trace.csv");
    gaitlab(&[
        "simulate",
        &p1(),
        "--no-stability",
        "--steps",
        "1",
        "--trace",
        trace.to_str().unwrap(),
    ]);
    let o = gaitlab(&[
        "plot",
        trace.to_str().unwrap(),
        "--step",
        "7",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("no step 7"));
}

/// The animation page plays in a browser: headless Chromium loads it, the script runs, and after
/// two seconds of virtual time it shows a later frame. Ignored by `cargo test` (it needs a
/// browser); `.ci/run` runs it with `--ignored`, and without a Chromium it fails.
#[test]
#[ignore = "needs headless Chromium (GAITLAB_CHROMIUM, default `chromium`); .ci/run runs it"]
fn the_animation_plays_in_headless_chromium() {
    let browser = std::env::var("GAITLAB_CHROMIUM").unwrap_or_else(|_| "chromium".into());
    assert!(
        Command::new(&browser).arg("--version").output().is_ok(),
        "no `{browser}` to open the animation in (install Chromium or set GAITLAB_CHROMIUM)"
    );
    let dir = tempfile::tempdir().unwrap();
    let figs = dir.path().join("figs");
    let o = gaitlab(&[
        "simulate",
        &p1(),
        "--no-stability",
        "--steps",
        "3",
        "--plot",
        figs.to_str().unwrap(),
    ]);
    assert!(o.status.code().is_some());
    let page = format!("file://{}", figs.join("walk.html").display());
    let out = Command::new(&browser)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--virtual-time-budget=2000",
            "--dump-dom",
            &page,
        ])
        .output()
        .unwrap();
    let dom = String::from_utf8_lossy(&out.stdout);
    let attr = |name: &str| -> usize {
        dom.split(&format!("{name}=\""))
            .nth(1)
            .and_then(|r| r.split('"').next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no {name} in the page: {dom}"))
    };
    // Three steps at 30 frames per second: the frames at 0, 1/30, … up to the walk's end.
    let gait = gaitlab::sim::files::gait::Gait::from_file(Path::new(&p1())).unwrap();
    let frames = (3.0 * gait.period() * 30.0).ceil() as usize + 1;
    assert_eq!(attr("data-frames"), frames);
    let frame = attr("data-frame");
    assert!(
        frame > 30,
        "the animation advanced to frame {frame} after 2 s"
    );
    assert!(dom.contains("t = "), "the frame's time is shown");
}
