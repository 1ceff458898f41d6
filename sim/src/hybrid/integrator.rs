//! Adaptive Dormand–Prince 8(5,3) steps (DOP853) for the closed-loop dynamics.
//!
//! Why this integrator: the closed loop is smooth within a domain (a kink in x̄_d's blend is
//! stepped onto, not across) and its guards must be found to ≤ 1e-9 s. At the simulator's 1e-9
//! tolerance an eighth-order pair takes 3–5× longer steps than Dormand–Prince 5(4) did (FA is
//! then held at the sample spacing, 20 ms at the time), at 12 evaluations per step instead of 6: 40 steps of
//! P1 took 2480 samples instead of 8120, and the state agreed with a 1e-12 run to 1.4e-10
//! instead of 3.4e-9 (measured). A guard inside an accepted step is located by re-stepping from
//! the step's start with a shorter step, so the root is one of the integrator's own solution,
//! not of an interpolant.

use nalgebra::SVector;

/// The state x = [q, q̇] (dim 18).
pub type State = SVector<f64, 18>;

// The coefficients below are the published ones of DOP853 (Hairer, Nørsett & Wanner, *Solving
// Ordinary Differential Equations I*, §II.5), kept with all their digits.

/// Nodes c₁…c₁₂ (c₁₂ = 1).
#[allow(clippy::excessive_precision)]
const C8: [f64; 12] = [
    0.0,
    0.526001519587677318785587544488e-1,
    0.789002279381515978178381316732e-1,
    0.118350341907227396726757197510,
    0.281649658092772603273242802490,
    0.333333333333333333333333333333,
    0.25,
    0.307692307692307692307692307692,
    0.651282051282051282051282051282,
    0.6,
    0.857142857142857142857142857142,
    1.0,
];

/// The stage coefficients a_ij of DOP853, row i = stage i + 1 (zeros where the method has none).
#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
const A8: [[f64; 11]; 12] = [
    [0.0; 11],
    [5.26001519587677318785587544488e-2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [1.97250569845378994544595329183e-2, 5.91751709536136983633785987549e-2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [2.95875854768068491816892993775e-2, 0.0, 8.87627564304205475450678981324e-2, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [2.41365134159266685502369798665e-1, 0.0, -8.84549479328286085344864962717e-1, 9.24834003261792003115737966543e-1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.7037037037037037037037037037e-2, 0.0, 0.0, 1.70828608729473871279604482173e-1, 1.25467687566822425016691814123e-1, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.7109375e-2, 0.0, 0.0, 1.70252211019544039314978060272e-1, 6.02165389804559606850219397283e-2, -1.7578125e-2, 0.0, 0.0, 0.0, 0.0, 0.0],
    [3.70920001185047927108779319836e-2, 0.0, 0.0, 1.70383925712239993810214054705e-1, 1.07262030446373284651809199168e-1, -1.53194377486244017527936158236e-2, 8.27378916381402288758473766002e-3, 0.0, 0.0, 0.0, 0.0],
    [6.24110958716075717114429577812e-1, 0.0, 0.0, -3.36089262944694129406857109825, -8.68219346841726006818189891453e-1, 2.75920996994467083049415600797e1, 2.01540675504778934086186788979e1, -4.34898841810699588477366255144e1, 0.0, 0.0, 0.0],
    [4.77662536438264365890433908527e-1, 0.0, 0.0, -2.48811461997166764192642586468, -5.90290826836842996371446475743e-1, 2.12300514481811942347288949897e1, 1.52792336328824235832596922938e1, -3.32882109689848629194453265587e1, -2.03312017085086261358222928593e-2, 0.0, 0.0],
    [-9.3714243008598732571704021658e-1, 0.0, 0.0, 5.18637242884406370830023853209, 1.09143734899672957818500254654, -8.14978701074692612513997267357, -1.85200656599969598641566180701e1, 2.27394870993505042818970056734e1, 2.49360555267965238987089396762, -3.0467644718982195003823669022, 0.0],
    [2.27331014751653820792359768449, 0.0, 0.0, -1.05344954667372501984066689879e1, -2.00087205822486249909675718444, -1.79589318631187989172765950534e1, 2.79488845294199600508499808837e1, -2.85899827713502369474065508674, -8.87285693353062954433549289258, 1.23605671757943030647266201528e1, 6.43392746015763530355970484046e-1],
];

/// 8th-order weights b₁…b₁₂.
#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
const B8: [f64; 12] = [
    5.42937341165687622380535766363e-2, 0.0, 0.0, 0.0, 0.0,
    4.45031289275240888144113950566, 1.89151789931450038304281599044,
    -5.8012039600105847814672114227, 3.1116436695781989440891606237e-1,
    -1.52160949662516078556178806805e-1, 2.01365400804030348374776537501e-1,
    4.47106157277725905176885569043e-2,
];

/// The 5th-order error weights (b − b̂⁽⁵⁾) and the 3rd-order solution's weights on k₁, k₉, k₁₂.
#[rustfmt::skip]
#[allow(clippy::excessive_precision)]
const E5: [f64; 12] = [
    0.1312004499419488073250102996e-1, 0.0, 0.0, 0.0, 0.0,
    -0.1225156446376204440720569753e1, -0.4957589496572501915214079952,
    0.1664377182454986536961530415e1, -0.3503288487499736816886487290,
    0.3341791187130174790297318841, 0.8192320648511571246570742613e-1,
    -0.2235530786388629525884427845e-1,
];
#[allow(clippy::excessive_precision)]
const BHH: [f64; 3] = [
    0.244094488188976377952755905512,
    0.733846688281611857341361741547,
    0.220588235294117647058823529412e-1,
];

/// One trial step of DOP853 of size h from (t, x) with `first` = f(t, x): the 8th-order
/// solution and its error norm. The norm combines the 5th- and 3rd-order estimates as DOP853
/// does, err₅² / √(err₅² + 0.01 err₃²), each the max over components of |err| / (atol +
/// rtol·|x|). Eleven evaluations of f; f at the new point is the caller's (the next step's
/// first stage).
pub fn dop853_step<E>(
    f: &mut impl FnMut(f64, &State) -> Result<State, E>,
    t: f64,
    x: &State,
    h: f64,
    atol: f64,
    rtol: f64,
    first: &State,
) -> Result<(State, f64), E> {
    let mut k = [State::zeros(); 12];
    k[0] = *first;
    for i in 1..12 {
        let mut xi = *x;
        for (j, kj) in k.iter().enumerate().take(i) {
            if A8[i][j] != 0.0 {
                xi += kj * (h * A8[i][j]);
            }
        }
        k[i] = f(t + C8[i] * h, &xi)?;
    }
    let mut slope = State::zeros();
    let mut e5 = State::zeros();
    for i in 0..12 {
        if B8[i] != 0.0 {
            slope += k[i] * B8[i];
        }
        if E5[i] != 0.0 {
            e5 += k[i] * E5[i];
        }
    }
    let e3 = slope - k[0] * BHH[0] - k[8] * BHH[1] - k[11] * BHH[2];
    let xn = x + slope * h;
    let (mut n5, mut n3): (f64, f64) = (0.0, 0.0);
    for i in 0..18 {
        let scale = atol + rtol * x[i].abs().max(xn[i].abs());
        n5 = n5.max((h * e5[i]).abs() / scale);
        n3 = n3.max((h * e3[i]).abs() / scale);
    }
    let deno = n5 * n5 + 0.01 * n3 * n3;
    let err = if deno > 0.0 {
        n5 * n5 / deno.sqrt()
    } else {
        0.0
    };
    Ok((xn, err))
}

/// Step-size update of DOP853 after a trial with error norm `err` (order 8, safety 0.9,
/// factor in [1/3, 6]).
pub fn next_step_size(h: f64, err: f64) -> f64 {
    let factor = if err == 0.0 {
        6.0
    } else {
        (0.9 * err.powf(-1.0 / 8.0)).clamp(1.0 / 3.0, 6.0)
    };
    h * factor
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ẋ = A x with a rotation-and-decay A in each pair of components: x(t) = e^{At} x₀ is
    /// known in closed form.
    fn damped_oscillator() -> (
        impl FnMut(f64, &State) -> Result<State, ()>,
        impl Fn(f64) -> State,
    ) {
        let (a, w) = (0.4, 3.0);
        let f = move |_t: f64, x: &State| -> Result<State, ()> {
            let mut d = State::zeros();
            for i in 0..9 {
                d[i] = -a * x[i] + w * x[9 + i];
                d[9 + i] = -w * x[i] - a * x[9 + i];
            }
            Ok(d)
        };
        let exact = move |t: f64| {
            let mut x = State::zeros();
            for i in 0..9 {
                let x0 = 1.0 + i as f64 * 0.1;
                x[i] = (-a * t).exp() * x0 * (w * t).cos();
                x[9 + i] = -(-a * t).exp() * x0 * (w * t).sin();
            }
            x
        };
        (f, exact)
    }

    #[test]
    fn dop853_is_eighth_order() {
        // Fixed steps over [0, 1]: halving h must divide the global error by about 2⁸ = 256 (a
        // wrong coefficient drops the order and the ratio to 2⁵ or less).
        let (mut f, exact) = damped_oscillator();
        let mut error = |n: usize| {
            let h = 1.0 / n as f64;
            let mut x = exact(0.0);
            for k in 0..n {
                let t = k as f64 * h;
                let first = f(t, &x).unwrap();
                x = dop853_step(&mut f, t, &x, h, 1.0, 0.0, &first).unwrap().0;
            }
            (x - exact(1.0)).amax()
        };
        let (e1, e2) = (error(4), error(8));
        assert!(e1 > 1e-12, "measurable error {e1}");
        let ratio = e1 / e2;
        assert!(
            (180.0..360.0).contains(&ratio),
            "ratio {ratio} ({e1}, {e2})"
        );
    }

    #[test]
    fn dop853_meets_its_tolerance_with_step_control() {
        let (mut f, exact) = damped_oscillator();
        let mut x = exact(0.0);
        let (mut t, mut h, mut steps) = (0.0f64, 1e-3f64, 0);
        while t < 2.0 {
            let h_try = h.min(2.0 - t);
            let first = f(t, &x).unwrap();
            let (xn, err) = dop853_step(&mut f, t, &x, h_try, 1e-10, 1e-10, &first).unwrap();
            assert!(err > 0.0);
            if err <= 1.0 {
                t += h_try;
                x = xn;
                steps += 1;
            }
            h = next_step_size(h_try, err);
        }
        let e = (x - exact(2.0)).amax();
        assert!(e < 1e-9, "{e}");
        // Eighth order: about 20 steps for two periods at 1e-10 (measured 21).
        assert!(steps < 40, "{steps} steps");
    }
}
