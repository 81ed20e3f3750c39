//! Symmetric banded matrices and their Cholesky factorisation.
//!
//! The Galerkin mass and stiffness matrices of a spline beam couple each basis
//! function only with its three neighbours on either side. Storing just the
//! lower band keeps assembly, products and factorisations O(n·kd²) instead of
//! O(n³), which is what makes thousands of elements cheap (see
//! [`crate::beam::modal`]'s banded eigensolver).

use crate::error::{Error, Result};
use faer::Mat;
use serde::{Deserialize, Serialize};

/// A real symmetric matrix with half-bandwidth `kd`: `a[i][j] = 0` for `|i - j| > kd`.
///
/// Only the lower band is stored, row by row: entry `(i, j)`, `j <= i`, lives at
/// `data[i * (kd + 1) + (i - j)]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "StoredBand")]
pub struct SymBanded {
    n: usize,
    kd: usize,
    data: Vec<f64>,
}

/// What a cached [`SymBanded`] is read from, checked before it is trusted.
#[derive(Deserialize)]
struct StoredBand {
    n: usize,
    kd: usize,
    data: Vec<f64>,
}

impl TryFrom<StoredBand> for SymBanded {
    type Error = String;
    fn try_from(s: StoredBand) -> std::result::Result<Self, String> {
        let want = s.n.checked_mul(s.kd + 1);
        if want != Some(s.data.len()) {
            return Err(format!(
                "a band of order {} and half-bandwidth {} needs {:?} values, found {}",
                s.n,
                s.kd,
                want,
                s.data.len()
            ));
        }
        Ok(SymBanded {
            n: s.n,
            kd: s.kd,
            data: s.data,
        })
    }
}

impl SymBanded {
    /// The `n × n` zero matrix with room for half-bandwidth `kd`.
    pub fn zeros(n: usize, kd: usize) -> Self {
        SymBanded {
            n,
            kd,
            data: vec![0.0; n * (kd + 1)],
        }
    }

    /// Order of the matrix.
    pub fn n(&self) -> usize {
        self.n
    }

    /// Stored half-bandwidth.
    pub fn kd(&self) -> usize {
        self.kd
    }

    fn slot(&self, i: usize, j: usize) -> Option<usize> {
        let (i, j) = if i >= j { (i, j) } else { (j, i) };
        (i < self.n && i - j <= self.kd).then(|| i * (self.kd + 1) + (i - j))
    }

    /// Entry `(i, j)`; zero outside the band.
    pub fn get(&self, i: usize, j: usize) -> f64 {
        self.slot(i, j).map_or(0.0, |s| self.data[s])
    }

    /// Adds `v` to entries `(i, j)` and `(j, i)` (one stored value).
    ///
    /// # Panics
    /// If `(i, j)` lies outside the stored band: that is an assembly bug.
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        let s = self
            .slot(i, j)
            .unwrap_or_else(|| panic!("({i}, {j}) outside band {} of {}", self.kd, self.n));
        self.data[s] += v;
    }

    /// `y = A x`.
    pub fn mul_vec(&self, x: &[f64], y: &mut [f64]) {
        assert!(x.len() == self.n && y.len() == self.n);
        y.fill(0.0);
        let w = self.kd + 1;
        for i in 0..self.n {
            let row = &self.data[i * w..(i + 1) * w];
            y[i] += row[0] * x[i];
            for d in 1..=self.kd.min(i) {
                let a = row[d];
                y[i] += a * x[i - d];
                y[i - d] += a * x[i];
            }
        }
    }

    /// `A X` for a block of column vectors.
    pub fn mul_mat(&self, x: &Mat<f64>) -> Mat<f64> {
        let mut y = Mat::zeros(self.n, x.ncols());
        for j in 0..x.ncols() {
            self.mul_vec(x.col_as_slice(j), y.col_as_slice_mut(j));
        }
        y
    }

    /// `s·self`.
    pub fn scaled(&self, s: f64) -> SymBanded {
        SymBanded {
            n: self.n,
            kd: self.kd,
            data: self.data.iter().map(|v| s * v).collect(),
        }
    }

    /// `self - sigma·other`, on the wider of the two bands.
    pub fn minus_scaled(&self, sigma: f64, other: &SymBanded) -> SymBanded {
        assert_eq!(self.n, other.n);
        let kd = self.kd.max(other.kd);
        let mut out = SymBanded::zeros(self.n, kd);
        for i in 0..self.n {
            for j in i.saturating_sub(kd)..=i {
                let v = self.get(i, j) - sigma * other.get(i, j);
                if v != 0.0 {
                    out.add(i, j, v);
                }
            }
        }
        out
    }

    /// The largest `|i - j|` of a non-zero entry: the bandwidth actually used.
    pub fn used_half_bandwidth(&self) -> usize {
        let w = self.kd + 1;
        (0..self.n)
            .flat_map(|i| (0..=self.kd.min(i)).map(move |d| (i, d)))
            .filter(|&(i, d)| self.data[i * w + d] != 0.0)
            .map(|(_, d)| d)
            .max()
            .unwrap_or(0)
    }

    /// The full dense matrix.
    pub fn to_dense(&self) -> Mat<f64> {
        Mat::from_fn(self.n, self.n, |i, j| self.get(i, j))
    }

    /// Largest absolute row sum, `‖A‖∞ = ‖A‖₁` for a symmetric matrix.
    pub fn norm_inf(&self) -> f64 {
        let mut rows = vec![0.0; self.n];
        let w = self.kd + 1;
        for i in 0..self.n {
            rows[i] += self.data[i * w].abs();
            for d in 1..=self.kd.min(i) {
                let a = self.data[i * w + d].abs();
                rows[i] += a;
                rows[i - d] += a;
            }
        }
        rows.into_iter().fold(0.0, f64::max)
    }

    /// Banded Cholesky factor `A = L Lᵀ`, `L` with the same bandwidth.
    ///
    /// A pivot that is not positive is reported as an error: the matrix is
    /// not positive definite to working precision. (A tiny positive pivot is
    /// not: the stiffness of a fine cantilever has legitimately small ones,
    /// so singular matrices such as a free beam's stiffness must be shifted
    /// by the caller, who knows they are singular.)
    pub fn cholesky(&self) -> Result<BandedCholesky> {
        let (n, kd, w) = (self.n, self.kd, self.kd + 1);
        let mut l = self.data.clone();
        for j in 0..n {
            let start = j.saturating_sub(kd);
            let mut d = l[j * w];
            for k in start..j {
                let ljk = l[j * w + (j - k)];
                d -= ljk * ljk;
            }
            let diag = self.data[j * w];
            if d.is_nan() || d <= 0.0 {
                return Err(Error::numerical(
                    "banded Cholesky factorisation",
                    format!(
                        "pivot {j} is {d:.3e} against a diagonal entry {diag:.3e}: \
                         the matrix is not numerically positive definite"
                    ),
                ));
            }
            let ljj = d.sqrt();
            l[j * w] = ljj;
            for i in j + 1..(j + kd + 1).min(n) {
                let mut s = l[i * w + (i - j)];
                for k in i.saturating_sub(kd)..j {
                    s -= l[i * w + (i - k)] * l[j * w + (j - k)];
                }
                l[i * w + (i - j)] = s / ljj;
            }
        }
        Ok(BandedCholesky { n, kd, l })
    }
}

/// `a·b = p + e` exactly (Dekker's product with Veltkamp's split; plain
/// arithmetic, so it stays fast on targets compiled without FMA, where
/// `f64::mul_add` is a library call).
#[inline(always)]
fn two_product(a: f64, b: f64) -> (f64, f64) {
    #[inline(always)]
    fn split(x: f64) -> (f64, f64) {
        let c = 134_217_729.0 * x; // 2^27 + 1
        let hi = c - (c - x);
        (hi, x - hi)
    }
    let p = a * b;
    let ((ah, al), (bh, bl)) = (split(a), split(b));
    (p, ((ah * bh - p) + ah * bl + al * bh) + al * bl)
}

/// `a + b = s + e` exactly (Knuth's two-sum).
#[inline(always)]
fn two_sum(a: f64, b: f64) -> (f64, f64) {
    let s = a + b;
    let bb = s - a;
    (s, (a - (s - bb)) + (b - bb))
}

/// `r = b − Σₖ cₖ·Aₖ·y`, with every product and sum carried in double-double
/// (error-free transformations; Ogita, Rump & Oishi, *Accurate sum and dot
/// product*, 2005), so `r` is as accurate as if computed in twice the
/// working precision. `cₖ·Aₖ` is formed in working precision first, so the
/// result is exact for the matrices when every `cₖ` is ±1.
///
/// This is what makes iterative refinement of a banded solve work on a
/// stiffness matrix whose condition number is near 1/ε: the residual of a
/// nearly right solution is a difference of large numbers that plain
/// arithmetic would lose.
pub fn accurate_residual(terms: &[(f64, &SymBanded)], y: &[f64], b: &[f64], r: &mut [f64]) {
    let n = b.len();
    assert!(y.len() == n && r.len() == n && terms.iter().all(|(_, a)| a.n == n));
    for i in 0..n {
        let (mut hi, mut lo) = (b[i], 0.0f64);
        let mut add = |coef: f64, yj: f64| {
            let (p, e) = two_product(-coef, yj);
            let (s, err) = two_sum(hi, p);
            hi = s;
            lo += err + e;
        };
        for &(c, a) in terms {
            let (kd, w) = (a.kd, a.kd + 1);
            for j in i.saturating_sub(kd)..=i {
                add(c * a.data[i * w + (i - j)], y[j]);
            }
            for j in i + 1..(i + kd + 1).min(n) {
                add(c * a.data[j * w + (j - i)], y[j]);
            }
        }
        r[i] = hi + lo;
    }
}

/// `L` of a banded Cholesky factorisation, in [`SymBanded`]'s lower storage.
#[derive(Debug, Clone)]
pub struct BandedCholesky {
    n: usize,
    kd: usize,
    l: Vec<f64>,
}

impl BandedCholesky {
    /// Overwrites `b` with `A⁻¹ b`.
    pub fn solve_in_place(&self, b: &mut [f64]) {
        assert_eq!(b.len(), self.n);
        let (n, kd, w) = (self.n, self.kd, self.kd + 1);
        let l = &self.l[..n * w];
        for i in 0..n {
            let row = &l[i * w..i * w + w];
            let mut s = b[i];
            for d in 1..=kd.min(i) {
                s -= row[d] * b[i - d];
            }
            b[i] = s / row[0];
        }
        for i in (0..n).rev() {
            let mut s = b[i];
            for d in 1..=kd.min(n - 1 - i) {
                s -= l[(i + d) * w + d] * b[i + d];
            }
            b[i] = s / l[i * w];
        }
    }

    /// `A⁻¹ B` for a block of columns, in place.
    pub fn solve_mat_in_place(&self, b: &mut Mat<f64>) {
        for j in 0..b.ncols() {
            self.solve_in_place(b.col_as_slice_mut(j));
        }
    }

    /// The factor `L` as a dense lower-triangular matrix.
    pub fn l_dense(&self) -> Mat<f64> {
        let w = self.kd + 1;
        Mat::from_fn(self.n, self.n, |i, j| {
            if j <= i && i - j <= self.kd {
                self.l[i * w + (i - j)]
            } else {
                0.0
            }
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// A diagonally dominant, hence SPD, banded matrix from arbitrary entries.
    fn spd(n: usize, kd: usize, entries: &[f64]) -> SymBanded {
        let mut a = SymBanded::zeros(n, kd);
        let mut it = entries.iter().cycle();
        for i in 0..n {
            for j in i.saturating_sub(kd)..i {
                a.add(i, j, *it.next().unwrap());
            }
        }
        for i in 0..n {
            let off: f64 = (0..n).filter(|&j| j != i).map(|j| a.get(i, j).abs()).sum();
            a.add(i, i, off + 1.0);
        }
        a
    }

    fn max_abs_diff(a: &Mat<f64>, b: &Mat<f64>) -> f64 {
        (a - b).norm_max()
    }

    proptest! {
        #[test]
        fn cholesky_reconstructs(n in 1usize..40, kd in 0usize..6,
                                 entries in prop::collection::vec(-1.0f64..1.0, 1..64)) {
            let a = spd(n, kd, &entries);
            let l = a.cholesky().unwrap().l_dense();
            let back = &l * l.transpose();
            let scale = a.norm_inf();
            prop_assert!(max_abs_diff(&back, &a.to_dense()) <= 1e-14 * scale);
        }

        #[test]
        fn solve_has_small_residual(n in 1usize..40, kd in 0usize..6,
                                    entries in prop::collection::vec(-1.0f64..1.0, 1..64),
                                    rhs in prop::collection::vec(-1.0f64..1.0, 40)) {
            let a = spd(n, kd, &entries);
            let mut x = rhs[..n].to_vec();
            a.cholesky().unwrap().solve_in_place(&mut x);
            let mut ax = vec![0.0; n];
            a.mul_vec(&x, &mut ax);
            for i in 0..n {
                prop_assert!((ax[i] - rhs[i]).abs() <= 1e-13 * a.norm_inf());
            }
        }

        #[test]
        fn product_matches_dense(n in 1usize..30, kd in 0usize..5,
                                 entries in prop::collection::vec(-1.0f64..1.0, 1..64)) {
            let a = spd(n, kd, &entries);
            let x = Mat::from_fn(n, 3, |i, j| (i as f64 + 1.0) * (j as f64 - 1.0));
            let want = a.to_dense() * &x;
            prop_assert!(max_abs_diff(&a.mul_mat(&x), &want) <= 1e-13 * a.norm_inf() * n as f64);
        }
    }

    #[test]
    fn accurate_residual_survives_cancellation() {
        // A y = b exactly for the 1-D Laplacian and a quadratic y; perturb y by
        // one ulp-sized amount and the residual must show it, not rounding.
        let n = 50;
        let mut a = SymBanded::zeros(n, 1);
        for i in 0..n {
            a.add(i, i, 2.0);
            if i > 0 {
                a.add(i, i - 1, -1.0);
            }
        }
        let y: Vec<f64> = (0..n).map(|i| 1e8 + (i as f64) * (i as f64)).collect();
        let mut b = vec![0.0; n];
        a.mul_vec(&y, &mut b); // exact: all values are integers below 2^53
        let mut r = vec![0.0; n];
        accurate_residual(&[(1.0, &a)], &y, &b, &mut r);
        assert!(r.iter().all(|&v| v == 0.0));
        let mut y2 = y.clone();
        y2[7] += 1.0 / 1024.0;
        accurate_residual(&[(1.0, &a)], &y2, &b, &mut r);
        assert_eq!(
            (r[6], r[7], r[8]),
            (1.0 / 1024.0, -2.0 / 1024.0, 1.0 / 1024.0)
        );
        // Two terms: (A - 0.5 A) y = b/2.
        let half: Vec<f64> = b.iter().map(|v| v / 2.0).collect();
        accurate_residual(&[(1.0, &a), (-0.5, &a)], &y, &half, &mut r);
        for v in &r {
            crate::assert_close!(v, 0.0, abs = 1e-7, "{r:?}");
        }
    }

    #[test]
    fn singular_matrix_is_refused() {
        // The 1-D Laplacian with free ends: constant vectors are in its kernel.
        let n = 6;
        let mut a = SymBanded::zeros(n, 1);
        for i in 0..n {
            let deg = if i == 0 || i == n - 1 { 1.0 } else { 2.0 };
            a.add(i, i, deg);
            if i > 0 {
                a.add(i, i - 1, -1.0);
            }
        }
        let err = a.cholesky().unwrap_err();
        assert!(
            err.to_string()
                .contains("not numerically positive definite")
        );
        // Shifting by a negative multiple of the identity makes it definite.
        let mut id = SymBanded::zeros(n, 0);
        (0..n).for_each(|i| id.add(i, i, 1.0));
        assert!(a.minus_scaled(-1e-3, &id).cholesky().is_ok());
    }

    #[test]
    fn bandwidth_and_norm() {
        let mut a = SymBanded::zeros(5, 4);
        a.add(3, 1, -2.0);
        a.add(0, 0, 1.0);
        assert_eq!(a.used_half_bandwidth(), 2);
        assert_eq!(a.get(1, 3), -2.0);
        assert_eq!(a.norm_inf(), 2.0);
    }
}
