//! The dense state-space realizations the certified loops of
//! [`super::feedback`] are checked against in tests: every matrix of the
//! model formed, poles by dense eigenvalues, norms by the reference
//! method. Slow on fine meshes, which is why the stages do not use them.

use super::dynamic::Controller;
use super::norm;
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
