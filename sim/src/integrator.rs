//! Adaptive Dormand–Prince 5(4) steps for the closed-loop dynamics.
//!
//! Why this integrator: the closed loop is smooth within a domain and its guards must be found
//! to ≤ 1e-9 s. An embedded 5(4) pair gives error control at a few right-hand sides per step,
//! and a guard inside an accepted step is located by re-stepping from the step's start with a
//! shorter step (secant/bisection on the guard), so the root is one of the integrator's own
//! solution, not of an interpolant.

use nalgebra::SVector;

/// The state x = [q, q̇] (dim 18).
pub type State = SVector<f64, 18>;

/// Butcher tableau of Dormand–Prince 5(4).
const C: [f64; 7] = [0.0, 0.2, 0.3, 0.8, 8.0 / 9.0, 1.0, 1.0];
const A: [[f64; 6]; 7] = [
    [0.0; 6],
    [0.2, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.0 / 40.0, 9.0 / 40.0, 0.0, 0.0, 0.0, 0.0],
    [44.0 / 45.0, -56.0 / 15.0, 32.0 / 9.0, 0.0, 0.0, 0.0],
    [
        19372.0 / 6561.0,
        -25360.0 / 2187.0,
        64448.0 / 6561.0,
        -212.0 / 729.0,
        0.0,
        0.0,
    ],
    [
        9017.0 / 3168.0,
        -355.0 / 33.0,
        46732.0 / 5247.0,
        49.0 / 176.0,
        -5103.0 / 18656.0,
        0.0,
    ],
    [
        35.0 / 384.0,
        0.0,
        500.0 / 1113.0,
        125.0 / 192.0,
        -2187.0 / 6784.0,
        11.0 / 84.0,
    ],
];
/// 5th-order weights (= last row of A: first same as last).
const B5: [f64; 7] = [
    35.0 / 384.0,
    0.0,
    500.0 / 1113.0,
    125.0 / 192.0,
    -2187.0 / 6784.0,
    11.0 / 84.0,
    0.0,
];
/// 4th-order weights.
const B4: [f64; 7] = [
    5179.0 / 57600.0,
    0.0,
    7571.0 / 16695.0,
    393.0 / 640.0,
    -92097.0 / 339200.0,
    187.0 / 2100.0,
    1.0 / 40.0,
];

/// One trial step of size h from (t, x): the 5th-order solution, its error norm
/// (max over components of |err| / (atol + rtol·|x|)) and f at the new point. The pair is
/// first-same-as-last: the 7th stage is evaluated at the new point itself, so its f is the next
/// step's first stage, passed back in as `first` (f(t, x), computed here when `None`).
/// `f` may fail (e.g. a singular matrix).
pub fn dopri_step<E>(
    f: &mut impl FnMut(f64, &State) -> Result<State, E>,
    t: f64,
    x: &State,
    h: f64,
    atol: f64,
    rtol: f64,
    first: Option<State>,
) -> Result<(State, f64, State), E> {
    let mut k = [State::zeros(); 7];
    k[0] = match first {
        Some(k0) => k0,
        None => f(t, x)?,
    };
    let mut xi = *x;
    for i in 1..7 {
        xi = *x;
        for (j, kj) in k.iter().enumerate().take(i) {
            if A[i][j] != 0.0 {
                xi += kj * (h * A[i][j]);
            }
        }
        k[i] = f(t + C[i] * h, &xi)?;
    }
    // The 7th stage's state is the 5th-order solution (its row of A is B5).
    let x5 = xi;
    let mut err = State::zeros();
    for i in 0..7 {
        err += k[i] * (h * (B5[i] - B4[i]));
    }
    let mut norm: f64 = 0.0;
    for i in 0..18 {
        let scale = atol + rtol * x[i].abs().max(x5[i].abs());
        norm = norm.max(err[i].abs() / scale);
    }
    Ok((x5, norm, k[6]))
}

/// Step-size update after a trial with error norm `err` (order 5, safety 0.9, factor in [0.2, 5]).
pub fn next_step_size(h: f64, err: f64) -> f64 {
    let factor = if err == 0.0 {
        5.0
    } else {
        (0.9 * err.powf(-0.2)).clamp(0.2, 5.0)
    };
    h * factor
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integrates_a_harmonic_oscillator_to_tolerance() {
        // ẍ = −ω² x in every pair of components; exact solution cos(ω t).
        let w = 3.0;
        let mut f = |_t: f64, x: &State| -> Result<State, ()> {
            let mut d = State::zeros();
            for i in 0..9 {
                d[i] = x[9 + i];
                d[9 + i] = -w * w * x[i];
            }
            Ok(d)
        };
        let mut x = State::zeros();
        for i in 0..9 {
            x[i] = 1.0;
        }
        let (mut t, mut h) = (0.0f64, 1e-3f64);
        while t < 2.0 {
            let h_try = h.min(2.0 - t);
            let (xn, err, _) = dopri_step(&mut f, t, &x, h_try, 1e-12, 1e-12, None).unwrap();
            if err <= 1.0 {
                t += h_try;
                x = xn;
            }
            h = next_step_size(h_try, err);
        }
        assert!(
            (x[0] - (w * 2.0).cos()).abs() < 1e-10,
            "{}",
            x[0] - (w * 2.0).cos()
        );
    }
}
