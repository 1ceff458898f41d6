//! The whole walk as a self-contained HTML page: the page is `animation.html`, the frames are
//! injected into it as JSON.

use serde::Serialize;

use super::stick::skeleton;
use super::Walk;

/// Frames per simulated second of the animation.
const FPS: f64 = 30.0;

/// The page; `__FRAMES__`, `__FRAME_COUNT__` and `__DURATION__` are replaced.
const TEMPLATE: &str = include_str!("animation.html");

/// One frame, named as the page's script reads it.
#[derive(Serialize)]
struct Frame {
    /// Time of the trace sample shown (s).
    t: f64,
    /// Its step.
    s: usize,
    /// Its domain (`FA`, `UA`, `OA`).
    d: String,
    /// Torso, stance leg, swing leg as polylines [x, z, x, z, …] (m), to 0.1 mm.
    l: [Vec<f64>; 3],
}

/// To 4 decimals: 0.1 mm and 0.1 ms, finer than a pixel or a frame, and a smaller page.
fn round4(v: f64) -> f64 {
    (v * 1e4).round() / 1e4
}

/// The frames at t₀, t₀ + 1/30 s, … through the walk's end: each the last sample at or before
/// its time.
fn frames(walk: &Walk) -> Vec<Frame> {
    let (t0, t1) = walk.t_range();
    let n = ((t1 - t0) * FPS).ceil() as usize + 1;
    let mut k = 0;
    (0..n)
        .map(|i| {
            let t = t0 + i as f64 / FPS;
            while k + 1 < walk.rows.len() && walk.rows[k + 1].t <= t {
                k += 1;
            }
            let r = &walk.rows[k];
            Frame {
                t: round4(r.t),
                s: r.step,
                d: r.domain.to_string(),
                l: skeleton(walk.model, r).map(|p| p.into_iter().map(round4).collect()),
            }
        })
        .collect()
}

/// The whole walk as a self-contained HTML page that plays in a browser (30 frames per
/// simulated second, the camera following the hip; play/pause and speed controls).
pub fn animation_html(walk: &Walk) -> String {
    let frames = frames(walk);
    let (t0, t1) = walk.t_range();
    // Numbers and domain names only: nothing in the JSON can close the <script> element.
    let json = serde_json::to_string(&frames).expect("finite frames serialize");
    TEMPLATE
        .replace("__FRAME_COUNT__", &frames.len().to_string())
        .replace("__DURATION__", &format!("{:.2}", t1 - t0))
        .replace("__FRAMES__", &json)
}
