//! `p×p` complex matrices for the `p` actuator pairs of a collocated loop,
//! held inline for up to two pairs.
//!
//! Every frequency interval the certificates and the argument principle
//! visit costs a handful of these: the loop's `T̃`, its slope, the
//! feedback, `M = I + K̃T̃` and its inverse. As `faer::Mat`s each was a
//! heap allocation (a third of the Monte Carlo's time was the allocator's,
//! issue 40); here a loop of one or two pairs costs none, and a larger one
//! one per matrix as before (inline room for more made every temporary
//! of the common case four times as long to move). The largest singular value has closed forms
//! for one and two pairs and falls back on faer's SVD beyond.

use crate::error::{Error, Result};
use faer::{Mat, c64};
use std::ops::{Add, Index, IndexMut, Mul, Sub};

/// A square complex matrix, row-major.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Square {
    p: usize,
    e: Entries,
}

/// The entries: inline up to `2×2`, on the heap beyond.
#[derive(Debug, Clone, PartialEq)]
enum Entries {
    Inline([c64; 4]),
    Heap(Vec<c64>),
}

impl std::ops::Deref for Entries {
    type Target = [c64];
    fn deref(&self) -> &[c64] {
        match self {
            Entries::Inline(e) => e,
            Entries::Heap(e) => e,
        }
    }
}

impl std::ops::DerefMut for Entries {
    fn deref_mut(&mut self) -> &mut [c64] {
        match self {
            Entries::Inline(e) => e,
            Entries::Heap(e) => e,
        }
    }
}

const ZERO: c64 = c64 { re: 0.0, im: 0.0 };
const ONE: c64 = c64 { re: 1.0, im: 0.0 };

impl Square {
    pub(crate) fn zeros(p: usize) -> Self {
        // Unused inline entries stay zero, so that comparisons and sums
        // over the inline array see only the matrix.
        let e = if p <= 2 {
            Entries::Inline([ZERO; 4])
        } else {
            Entries::Heap(vec![ZERO; p * p])
        };
        Square { p, e }
    }

    pub(crate) fn identity(p: usize) -> Self {
        let mut m = Self::zeros(p);
        for i in 0..p {
            m[(i, i)] = ONE;
        }
        m
    }

    /// `∞·I`: what a transfer is at one of its poles (every σ infinite,
    /// none NaN, as `∞·I` formed by scaling would make of the zeros).
    pub(crate) fn infinite(p: usize) -> Self {
        let mut m = Self::zeros(p);
        for i in 0..p {
            m[(i, i)] = c64::new(f64::INFINITY, 0.0);
        }
        m
    }

    /// The real matrix `g` (row-major `p×p`) scaled by `scale`.
    pub(crate) fn real(g: &[f64], p: usize, scale: f64) -> Self {
        let mut out = Self::zeros(p);
        for (v, &g) in out.e.iter_mut().zip(g) {
            *v = c64::new(scale * g, 0.0);
        }
        out
    }

    pub(crate) fn size(&self) -> usize {
        self.p
    }

    #[cfg(test)]
    fn entries(&self) -> &[c64] {
        &self.e[..self.p * self.p]
    }

    pub(crate) fn entries_mut(&mut self) -> &mut [c64] {
        let n = self.p * self.p;
        &mut self.e[..n]
    }

    /// Every entry times `f`.
    pub(crate) fn scaled(&self, f: c64) -> Self {
        let mut out = self.clone();
        for v in out.entries_mut() {
            *v *= f;
        }
        out
    }

    /// `I + self`.
    pub(crate) fn plus_identity(mut self) -> Self {
        for i in 0..self.p {
            self[(i, i)] += ONE;
        }
        self
    }

    /// The Frobenius norm, an upper limit of `σmax`.
    pub(crate) fn frobenius(&self) -> f64 {
        self.e[..self.p * self.p]
            .iter()
            .map(|v| v.norm_sqr())
            .sum::<f64>()
            .sqrt()
    }

    /// `(M⁻¹, det M)` by Gauss–Jordan elimination with partial pivoting;
    /// the inverse is `None` when a pivot is exactly zero (the determinant
    /// is then zero too).
    pub(crate) fn inverse_and_determinant(&self) -> (Option<Square>, c64) {
        let p = self.p;
        if p == 1 {
            let d = self.e[0];
            let inv = (d != ZERO).then(|| {
                let mut inv = Square::zeros(1);
                inv.e[0] = d.inv();
                inv
            });
            return (inv, d);
        }
        let (mut a, mut inv, mut det) = (self.clone(), Square::identity(p), ONE);
        for col in 0..p {
            let pivot = (col..p)
                .max_by(|&x, &y| a[(x, col)].norm().total_cmp(&a[(y, col)].norm()))
                .unwrap_or(col);
            if a[(pivot, col)] == ZERO {
                return (None, ZERO);
            }
            if pivot != col {
                det = -det;
                for k in 0..p {
                    a.e.swap(col * p + k, pivot * p + k);
                    inv.e.swap(col * p + k, pivot * p + k);
                }
            }
            let d = a[(col, col)];
            det *= d;
            let r = d.inv();
            for k in 0..p {
                a[(col, k)] *= r;
                inv[(col, k)] *= r;
            }
            for row in (0..p).filter(|&row| row != col) {
                let f = a[(row, col)];
                for k in 0..p {
                    let (ak, ik) = (a[(col, k)], inv[(col, k)]);
                    a[(row, k)] -= f * ak;
                    inv[(row, k)] -= f * ik;
                }
            }
        }
        (Some(inv), det)
    }

    /// `σmax`: `|m|` for one pair; for two, the larger root of
    /// `σ⁴ − ‖M‖²_F σ² + |det M|² = 0` (both terms positive, so no
    /// cancellation); faer's SVD beyond.
    pub(crate) fn sigma_max(&self) -> Result<f64> {
        match self.p {
            0 => Ok(0.0),
            1 => Ok(super::modulus(self.e[0].re, self.e[0].im)),
            2 => {
                let f2: f64 = self.e.iter().map(|v| v.norm_sqr()).sum();
                let det = (self.e[0] * self.e[3] - self.e[1] * self.e[2]).norm();
                let root: f64 = ((f2 - 2.0 * det) * (f2 + 2.0 * det)).max(0.0).sqrt();
                Ok((0.5 * (f2 + root)).sqrt())
            }
            _ => {
                let s = self
                    .to_mat()
                    .singular_values()
                    .map_err(|e| Error::numerical("singular values", format!("{e:?}")))?;
                Ok(s.first().copied().unwrap_or(0.0))
            }
        }
    }

    pub(crate) fn to_mat(&self) -> Mat<c64> {
        Mat::from_fn(self.p, self.p, |i, j| self[(i, j)])
    }
}

impl Index<(usize, usize)> for Square {
    type Output = c64;
    fn index(&self, (i, j): (usize, usize)) -> &c64 {
        &self.e[i * self.p + j]
    }
}

impl IndexMut<(usize, usize)> for Square {
    fn index_mut(&mut self, (i, j): (usize, usize)) -> &mut c64 {
        &mut self.e[i * self.p + j]
    }
}

impl Mul for &Square {
    type Output = Square;
    fn mul(self, other: &Square) -> Square {
        let p = self.p;
        debug_assert_eq!(p, other.p);
        if p == 1 {
            return self.scaled(other.e[0]);
        }
        let mut out = Square::zeros(p);
        for i in 0..p {
            for k in 0..p {
                let a = self[(i, k)];
                for j in 0..p {
                    out.e[i * p + j] += a * other[(k, j)];
                }
            }
        }
        out
    }
}

impl Square {
    /// `f` applied entry by entry to `self` and `other`.
    fn entrywise(&self, other: &Square, f: impl Fn(c64, c64) -> c64) -> Square {
        let mut out = self.clone();
        for (v, &b) in out.entries_mut().iter_mut().zip(other.e.iter()) {
            *v = f(*v, b);
        }
        out
    }
}

impl Add for &Square {
    type Output = Square;
    fn add(self, other: &Square) -> Square {
        self.entrywise(other, |a, b| a + b)
    }
}

impl Sub for &Square {
    type Output = Square;
    fn sub(self, other: &Square) -> Square {
        self.entrywise(other, |a, b| a - b)
    }
}

/// The algebra of a loop's transfers at one frequency, for the matrices of
/// any number of pairs ([`Square`]) and for one pair's complex numbers:
/// the interval bounds are written once over it, and the loops of one
/// pair (the common bench, one collocated patch pair) skip the matrices'
/// loops and moves (a sixth of the Monte Carlo's time, issue 40).
pub(crate) trait Block: Sized
where
    for<'a> &'a Self:
        Mul<&'a Self, Output = Self> + Add<&'a Self, Output = Self> + Sub<&'a Self, Output = Self>,
{
    fn scaled(&self, f: c64) -> Self;
    fn plus_identity(self) -> Self;
    fn inverse_and_determinant(&self) -> (Option<Self>, c64);
    fn frobenius(&self) -> f64;
    fn sigma_max(&self) -> Result<f64>;
    /// `max σ(self ± step)`: the largest `σ` of the affine `self + t·step`
    /// on `t ∈ [−1, 1]` (`σ` of an affine function is convex).
    fn sigma_at_the_ends(&self, step: &Self) -> Result<f64> {
        Ok((self + step).sigma_max()?.max((self - step).sigma_max()?))
    }
}

impl Block for Square {
    fn scaled(&self, f: c64) -> Self {
        Square::scaled(self, f)
    }
    fn plus_identity(self) -> Self {
        Square::plus_identity(self)
    }
    fn inverse_and_determinant(&self) -> (Option<Self>, c64) {
        Square::inverse_and_determinant(self)
    }
    fn frobenius(&self) -> f64 {
        Square::frobenius(self)
    }
    fn sigma_max(&self) -> Result<f64> {
        Square::sigma_max(self)
    }
}

impl Block for c64 {
    fn scaled(&self, f: c64) -> Self {
        self * f
    }
    fn plus_identity(self) -> Self {
        self + ONE
    }
    fn inverse_and_determinant(&self) -> (Option<Self>, c64) {
        ((*self != ZERO).then(|| self.inv()), *self)
    }
    fn frobenius(&self) -> f64 {
        super::modulus(self.re, self.im)
    }
    fn sigma_max(&self) -> Result<f64> {
        Ok(super::modulus(self.re, self.im))
    }
}

impl Square {
    /// The one entry of a `1×1` matrix.
    pub(crate) fn scalar(&self) -> c64 {
        debug_assert_eq!(self.p, 1);
        self.e[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::random::SplitMix64;

    fn random(p: usize, rng: &mut SplitMix64) -> Square {
        let mut m = Square::zeros(p);
        for v in m.entries_mut() {
            *v = c64::new(rng.normal(), rng.normal());
        }
        m
    }

    /// `M·M⁻¹ = I` and the determinant against faer's LU, to `ε·p` of the
    /// sizes involved, for one to six pairs (inline and on the heap).
    #[test]
    fn the_inverse_reconstructs_the_identity_and_the_determinant_matches_faer() {
        let mut rng = SplitMix64(11);
        for p in 1..=6 {
            for _ in 0..20 {
                let m = random(p, &mut rng);
                let (inv, det) = m.inverse_and_determinant();
                let inv = inv.expect("a random matrix is regular");
                let residual = (&(&m * &inv) - &Square::identity(p)).frobenius();
                let scale = m.frobenius() * inv.frobenius();
                crate::assert_close!(residual, 0.0, eps_n = 4 * p * p, scale = scale);
                let want = m.to_mat().as_ref().determinant();
                let size = m.frobenius().powi(p as i32);
                crate::assert_close!(
                    (det - want).norm(),
                    0.0,
                    eps_n = 4 * p * p,
                    scale = scale * size
                );
            }
        }
    }

    #[test]
    fn a_singular_matrix_has_no_inverse_and_a_zero_determinant() {
        let mut m = Square::zeros(2);
        m[(0, 0)] = ONE;
        m[(1, 0)] = ONE;
        assert_eq!(m.inverse_and_determinant(), (None, ZERO));
        assert_eq!(Square::zeros(1).inverse_and_determinant(), (None, ZERO));
    }

    /// The closed forms and the fallback against faer's SVD.
    #[test]
    fn sigma_max_matches_the_svd() {
        let mut rng = SplitMix64(5);
        for p in 1..=5 {
            for _ in 0..50 {
                let m = random(p, &mut rng);
                let want = m.to_mat().singular_values().unwrap()[0];
                let got = m.sigma_max().unwrap();
                crate::assert_close!(got, want, eps_n = 4 * p, scale = want);
            }
        }
        // Equal singular values: the discriminant is zero, not negative.
        let u = Square::identity(2).scaled(c64::new(0.0, 3.0));
        assert_eq!(u.sigma_max().unwrap(), 3.0);
    }

    /// A transfer at its pole is infinite, not NaN, for any number of
    /// pairs (scaling the identity by ∞ made NaN of its zeros).
    #[test]
    fn a_transfer_at_its_pole_is_infinite_not_nan() {
        for p in 1..=4 {
            let m = Square::infinite(p);
            assert!(m.entries().iter().all(|v| !v.re.is_nan() && !v.im.is_nan()));
            assert_eq!(m.frobenius(), f64::INFINITY);
            if p <= 2 {
                assert_eq!(m.sigma_max().unwrap(), f64::INFINITY, "p = {p}");
            }
        }
    }

    #[test]
    fn products_match_faer() {
        let mut rng = SplitMix64(9);
        for p in 1..=5 {
            let (a, b) = (random(p, &mut rng), random(p, &mut rng));
            let want = a.to_mat() * b.to_mat();
            let got = (&a * &b).to_mat();
            let off = (&got - &want).norm_l2();
            let scale = a.frobenius() * b.frobenius();
            crate::assert_close!(off, 0.0, eps_n = 2 * p, scale = scale);
        }
    }
}
