//! The dense state-space realizations the certified loops of
//! [`crate::control::chain::feedback`] are checked against in tests: every matrix of the
//! model formed, poles by dense eigenvalues, norms by the reference
//! method. Slow on fine meshes, which is why the stages do not use them.

use crate::control::chain::feedback::Controller;
use crate::control::norm;
use crate::dynamics::ModalLoop;
use crate::dynamics::SensorChain;
use faer::{Mat, MatRef, c64};
use std::f64::consts::PI;

/// A single-input single-output realization `(A, b, c)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Siso {
    pub a: Mat<f64>,
    pub b: Vec<f64>,
    pub c: Vec<f64>,
}

/// `a` followed by `b`: `b`'s input is `a`'s output.
fn series(first: Siso, second: Siso) -> Siso {
    let (n1, n2) = (first.b.len(), second.b.len());
    let a = Mat::from_fn(n1 + n2, n1 + n2, |i, j| match (i < n1, j < n1) {
        (true, true) => first.a[(i, j)],
        (false, false) => second.a[(i - n1, j - n1)],
        (false, true) => second.b[i - n1] * first.c[j],
        (true, false) => 0.0,
    });
    let mut b = first.b;
    b.extend(std::iter::repeat_n(0.0, n2));
    let mut c = vec![0.0; n1];
    c.extend(second.c);
    Siso { a, b, c }
}

/// The chain's lag `F(s)` as a state-space, in balanced states (entries
/// O(ω)); `None` when the chain has neither a corner nor a filter.
pub fn realization(chain: &SensorChain) -> Option<Siso> {
    let mut sections = Vec::new();
    if let Some(d) = chain.differentiator {
        let wc = 2.0 * PI * d.corner_hz;
        sections.push(Siso {
            a: Mat::from_fn(1, 1, |_, _| -wc),
            b: vec![wc],
            c: vec![1.0],
        });
    }
    if let Some(f) = chain.anti_alias {
        let wb = 2.0 * PI * f.cutoff_hz;
        let n = f.order;
        for k in 1..=n.div_ceil(2) {
            let p = c64::cis(PI * (2.0 * k as f64 + n as f64 - 1.0) / (2.0 * n as f64));
            if 2 * k - 1 == n {
                // The real pole −1 of an odd order: ω_b/(s + ω_b).
                sections.push(Siso {
                    a: Mat::from_fn(1, 1, |_, _| -wb),
                    b: vec![wb],
                    c: vec![1.0],
                });
            } else {
                // ω_b²/(s² − 2Re(p)ω_b s + ω_b²) in states (z, ż/ω_b).
                sections.push(Siso {
                    a: Mat::from_fn(2, 2, |i, j| match (i, j) {
                        (0, 1) => wb,
                        (1, 0) => -wb,
                        (1, 1) => 2.0 * p.re * wb,
                        _ => 0.0,
                    }),
                    b: vec![0.0, wb],
                    c: vec![1.0, 0.0],
                });
            }
        }
    }
    sections.into_iter().reduce(series)
}

/// The loop closed by `gain` through the lag on every pair's sensor:
/// input at the actuators, output after the chain.
pub fn through_lag(
    l: &ModalLoop,
    gain: MatRef<'_, f64>,
    f: &Siso,
) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let (ap, bp, cp) = norm::first_order(l, Mat::<f64>::zeros(l.pairs(), l.pairs()).as_ref());
    let (np, p, nf) = (ap.nrows(), l.pairs(), f.b.len());
    let n = np + p * nf;
    // States: plant, then each channel's filter.
    let mut a = Mat::<f64>::zeros(n, n);
    for i in 0..np {
        for j in 0..np {
            a[(i, j)] = ap[(i, j)];
        }
    }
    for ch in 0..p {
        let o = np + ch * nf;
        for i in 0..nf {
            for j in 0..nf {
                a[(o + i, o + j)] = f.a[(i, j)];
            }
            // The filter's input: the plant's output on this channel.
            for j in 0..np {
                a[(o + i, j)] += f.b[i] * cp[(ch, j)];
            }
        }
    }
    // u = −G y_m: the plant's input from every channel's filter output.
    for i in 0..np {
        for ch in 0..p {
            let o = np + ch * nf;
            let drive: f64 = (0..p).map(|a_| bp[(i, a_)] * gain[(a_, ch)]).sum();
            for j in 0..nf {
                a[(i, o + j)] -= drive * f.c[j];
            }
        }
    }
    let b = Mat::from_fn(n, p, |i, j| if i < np { bp[(i, j)] } else { 0.0 });
    let c = Mat::from_fn(p, n, |ch, j| {
        let o = np + ch * nf;
        if (o..o + nf).contains(&j) {
            f.c[j - o]
        } else {
            0.0
        }
    });
    (a, b, c)
}

/// The full model `l` closed by `k`, from the actuator disturbance to
/// the differentiated sensor.
pub fn closed_loop(l: &ModalLoop, k: &Controller) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let (a, b, c) = norm::first_order(l, l.no_gain().as_ref());
    close(&a, &b, &c, k, 1.0)
}

/// `k`, its output scaled by `scale`, closed around `(a, b, c)` (input at
/// the actuators, output the sensors; `u = scale·K y + w`).
pub fn close(
    a: &Mat<f64>,
    b: &Mat<f64>,
    c: &Mat<f64>,
    k: &Controller,
    scale: f64,
) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
    let (n, p, nk) = (a.nrows(), b.ncols(), k.a.nrows());
    let drive = b * &k.c * faer::Scale(scale);
    let kc = &k.b * c;
    let acl = Mat::from_fn(n + nk, n + nk, |i, j| match (i < n, j < n) {
        (true, true) => a[(i, j)],
        (true, false) => drive[(i, j - n)],
        (false, true) => kc[(i - n, j)],
        (false, false) => k.a[(i - n, j - n)],
    });
    let bcl = Mat::from_fn(n + nk, p, |i, j| if i < n { b[(i, j)] } else { 0.0 });
    let ccl = Mat::from_fn(p, n + nk, |i, j| if j < n { c[(i, j)] } else { 0.0 });
    (acl, bcl, ccl)
}

/// Closed-loop poles in the right half plane and the rightmost real part.
pub fn unstable(a: MatRef<'_, f64>) -> (usize, f64) {
    let ev = a.eigenvalues().unwrap();
    (
        ev.iter().filter(|l| l.re >= 0.0).count(),
        ev.iter().map(|l| l.re).fold(f64::NEG_INFINITY, f64::max),
    )
}

/// The reference norm of a stable realization.
pub fn reference(a: &Mat<f64>, b: &Mat<f64>, c: &Mat<f64>) -> norm::Norm {
    norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref()).unwrap()
}

/// A realization's transfer at `jω`.
pub fn transfer(a: &Mat<f64>, b: &Mat<f64>, c: &Mat<f64>, omega: f64) -> Mat<c64> {
    norm::transfer(a.as_ref(), b.as_ref(), c.as_ref(), omega)
}

/// `(a, b)` held over `period` and sampled: `(Φ, Γ)` from one exponential
/// of the whole realization's Van Loan matrix (the target check takes one
/// per mode instead).
pub fn held(a: &Mat<f64>, b: &Mat<f64>, period: f64) -> (Mat<f64>, Mat<f64>) {
    let (n, p) = (a.nrows(), b.ncols());
    let x = Mat::from_fn(n + p, n + p, |i, j| match (i < n, j < n) {
        (true, true) => a[(i, j)] * period,
        (true, false) => b[(i, j - n)] * period,
        _ => 0.0,
    });
    let e = crate::dynamics::exponential::expm(&x);
    (
        Mat::from_fn(n, n, |i, j| e[(i, j)]),
        Mat::from_fn(n, p, |i, j| e[(i, n + j)]),
    )
}

/// A discrete controller's sections as one state space `(A, B, C, D)`,
/// `u = K_d(z) y`: each section in transposed direct form II (states
/// `s₁, s₂`: `y = b₀x + s₁`, `s₁⁺ = (b₁ − a₁b₀)x − a₁s₁ + s₂`,
/// `s₂⁺ = (b₂ − a₂b₀)x − a₂s₁`), channel `(i, j)`'s reading `y_j` and
/// adding to `u_i`.
pub fn sections(k: &crate::control::target::discrete::DiscreteController) -> [Mat<f64>; 4] {
    let p = k.pairs;
    let all: Vec<(usize, usize, [f64; 6])> = (0..p)
        .flat_map(|i| (0..p).flat_map(move |j| k.sections[i][j].iter().map(move |s| (i, j, *s))))
        .collect();
    let n = 2 * all.len();
    let (mut a, mut b, mut c) = (
        Mat::<f64>::zeros(n, n),
        Mat::<f64>::zeros(n, p),
        Mat::<f64>::zeros(p, n),
    );
    let mut d = Mat::from_fn(p, p, |i, j| k.feedthrough[i][j]);
    for (m, (i, j, s)) in all.iter().enumerate() {
        let [b0, b1, b2, _, a1, a2] = *s;
        let o = 2 * m;
        a[(o, o)] = -a1;
        a[(o, o + 1)] = 1.0;
        a[(o + 1, o)] = -a2;
        b[(o, *j)] = b1 - a1 * b0;
        b[(o + 1, *j)] = b2 - a2 * b0;
        c[(*i, o)] = 1.0;
        d[(*i, *j)] += b0;
    }
    [a, b, c, d]
}

/// The sampled plant `(Φ, Γ, C)` closed by `v = scale·(C_k x_k + D_k y)`
/// (a controller `[A_k, B_k, C_k, D_k]`), the drive `u = v` delayed by
/// `delay` samples: the closed loop's state matrix.
pub fn sampled_loop(
    (phi, gamma, c): (&Mat<f64>, &Mat<f64>, &Mat<f64>),
    [ak, bk, ck, dk]: &[Mat<f64>; 4],
    delay: usize,
    scale: f64,
) -> Mat<f64> {
    let (n, nk, p) = (phi.nrows(), ak.nrows(), gamma.ncols());
    let total = n + nk + delay * p;
    let mut m = Mat::<f64>::zeros(total, total);
    // v as a row block over the states: scale·(D_k C x + C_k x_k).
    let dc = dk * c;
    let v = Mat::from_fn(p, total, |i, j| {
        scale
            * if j < n {
                dc[(i, j)]
            } else if j < n + nk {
                ck[(i, j - n)]
            } else {
                0.0
            }
    });
    // u: v itself, or the delay line's last stage.
    let u = if delay == 0 {
        v.clone()
    } else {
        let last = n + nk + (delay - 1) * p;
        Mat::from_fn(p, total, |i, j| if j == last + i { 1.0 } else { 0.0 })
    };
    let gu = gamma * &u;
    let bkc = bk * c;
    for i in 0..n {
        for j in 0..total {
            m[(i, j)] = gu[(i, j)] + if j < n { phi[(i, j)] } else { 0.0 };
        }
    }
    for i in 0..nk {
        for j in 0..n {
            m[(n + i, j)] = bkc[(i, j)];
        }
        for j in 0..nk {
            m[(n + i, n + j)] = ak[(i, j)];
        }
    }
    for stage in 0..delay {
        let o = n + nk + stage * p;
        for i in 0..p {
            if stage == 0 {
                for j in 0..total {
                    m[(o + i, j)] = v[(i, j)];
                }
            } else {
                m[(o + i, o - p + i)] = 1.0;
            }
        }
    }
    m
}

/// Eigenvalues outside the unit circle, and the spectral radius.
pub fn outside(m: &Mat<f64>) -> (usize, f64) {
    let ev = m.eigenvalues().unwrap();
    (
        ev.iter().filter(|l| l.norm() > 1.0).count(),
        ev.iter().map(|l| l.norm()).fold(0.0, f64::max),
    )
}

/// `C(zI − A)⁻¹B + D` at `z`.
pub fn discrete_transfer(
    a: &Mat<f64>,
    b: &Mat<f64>,
    c: &Mat<f64>,
    d: &Mat<f64>,
    z: c64,
) -> Mat<c64> {
    use faer::linalg::solvers::Solve;
    let n = a.nrows();
    let lhs = Mat::from_fn(n, n, |i, j| {
        let e = c64::new(-a[(i, j)], 0.0);
        if i == j { e + z } else { e }
    });
    let rhs = Mat::from_fn(n, b.ncols(), |i, j| c64::new(b[(i, j)], 0.0));
    let x = lhs.partial_piv_lu().solve(rhs);
    let cc = Mat::from_fn(c.nrows(), n, |i, j| c64::new(c[(i, j)], 0.0));
    let mut out = cc * x;
    for i in 0..out.nrows() {
        for j in 0..out.ncols() {
            out[(i, j)] += d[(i, j)];
        }
    }
    out
}
