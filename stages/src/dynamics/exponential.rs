//! The matrix exponential of a small dense matrix, the one way every
//! exact discretisation here is taken (a mode's ramp step for the
//! Duhamel kernel, a mode behind the sensor chain under a zero-order
//! hold for the target check): Van Loan's block matrices
//! (*Computing integrals involving the matrix exponential*, IEEE TAC
//! 1978) put the convolution integrals in one exponential's blocks.
//!
//! Scaling and squaring a Taylor series: the matrix scaled by `2⁻ˢ` to a
//! 1-norm at most ½, 20 terms (a truncation error below `½²¹/21! < 1e-25`
//! of the scaled exponential), then squared `s` times. The matrices it is
//! used on are block triangular with well-separated, stable spectra, where
//! squaring loses nothing worth a Padé approximant's extra machinery.

use faer::Mat;

/// `exp(x)` of a square matrix (Taylor, scaled and squared).
pub fn expm(x: &Mat<f64>) -> Mat<f64> {
    let n = x.nrows();
    debug_assert_eq!(n, x.ncols(), "the exponential of a square matrix");
    let norm = (0..n)
        .map(|j| (0..n).map(|i| x[(i, j)].abs()).sum::<f64>())
        .fold(0.0, f64::max);
    // A non-finite entry has no exponential; its NaNs propagate to the
    // caller's checks instead of driving the squaring count.
    let squarings = if norm.is_finite() && norm > 0.5 {
        (norm / 0.5).log2().ceil() as i32
    } else {
        0
    };
    let scale = 0.5f64.powi(squarings);
    let a = Mat::from_fn(n, n, |i, j| x[(i, j)] * scale);
    let mut term = Mat::<f64>::identity(n, n);
    let mut sum = Mat::<f64>::identity(n, n);
    for k in 1..=20 {
        term = product(&term, &a);
        for i in 0..n {
            for j in 0..n {
                term[(i, j)] /= k as f64;
                sum[(i, j)] += term[(i, j)];
            }
        }
    }
    for _ in 0..squarings {
        sum = product(&sum, &sum);
    }
    sum
}

/// `p·q`, accumulated row by row in a fixed order (so that a result does
/// not depend on how a library blocks its products).
fn product(p: &Mat<f64>, q: &Mat<f64>) -> Mat<f64> {
    let n = p.nrows();
    let mut out = Mat::<f64>::zeros(n, q.ncols());
    for i in 0..n {
        for k in 0..p.ncols() {
            let pik = p[(i, k)];
            for j in 0..q.ncols() {
                out[(i, j)] += pik * q[(k, j)];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_exponential_of_a_rotation_generator_is_the_rotation() {
        for t in [0.3, 2.0, 40.0, 1e4] {
            let e = expm(&Mat::from_fn(2, 2, |i, j| match (i, j) {
                (0, 1) => t,
                (1, 0) => -t,
                _ => 0.0,
            }));
            // Squaring doubles the angle's rounding each time: an
            // absolute error of order ε·t.
            let scale = 1.0 + t;
            crate::assert_close!(e[(0, 0)], t.cos(), eps_n = 16, scale = scale);
            crate::assert_close!(e[(0, 1)], t.sin(), eps_n = 16, scale = scale);
            crate::assert_close!(e[(1, 0)], -t.sin(), eps_n = 16, scale = scale);
        }
    }

    #[test]
    fn the_exponential_of_a_jordan_block_and_its_inverse_reconstruct_the_identity() {
        // exp([[a, 1], [0, a]]) = e^a [[1, 1], [0, 1]], and exp(X)exp(−X) = I.
        let a = -3.5;
        let x = Mat::from_fn(2, 2, |i, j| match (i, j) {
            (0, 0) | (1, 1) => a,
            (0, 1) => 1.0,
            _ => 0.0,
        });
        let e = expm(&x);
        crate::assert_close!(e[(0, 0)], a.exp(), eps_n = 32, scale = a.exp());
        crate::assert_close!(e[(0, 1)], a.exp(), eps_n = 32, scale = a.exp());
        crate::assert_close!(e[(1, 0)], 0.0, abs = 0.0);
        let identity = product(&e, &expm(&Mat::from_fn(2, 2, |i, j| -x[(i, j)])));
        for i in 0..2 {
            for j in 0..2 {
                let want = if i == j { 1.0 } else { 0.0 };
                crate::assert_close!(identity[(i, j)], want, eps_n = 64, scale = 1.0);
            }
        }
    }
}
