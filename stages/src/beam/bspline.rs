//! Uniform cubic B-splines scaled to a peak value of 4 (paper eq. 2.9).
//!
//! On a beam of `elements` equal elements of length `h` there are
//! `elements + 3` splines: one centred at each node plus one beyond each end.
//! Spline `k` is centred at `(k - 1)·h` and is non-zero on `((k - 3)·h, (k + 1)·h)`,
//! so on element `e` exactly splines `e..e + 4` are active. That locality is what
//! makes the mass and stiffness matrices banded with half-bandwidth 3.
//!
//! In the element's local coordinate `u = (x - e·h)/h ∈ [0, 1]` the four active
//! splines are the standard uniform cubic B-spline pieces times 6:
//! `(1-u)³`, `3u³ - 6u² + 4`, `-3u³ + 3u² + 3u + 1`, `u³`,
//! which take the values 1, 4, 1 at a spline's neighbouring node, centre and
//! other neighbour, as the paper's Figure 2-2 shows.

/// Value, first and second derivative with respect to `x` of one spline at one point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SplineValue {
    pub value: f64,
    pub slope: f64,
    pub curvature: f64,
}

/// The cubic B-spline basis on a uniform mesh of `[0, length]`.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CubicBasis {
    length: f64,
    elements: usize,
    h: f64,
}

/// The four active splines on an element at local coordinate `u`: for each,
/// the value and the first two `u`-derivatives (divide by `h`, `h²` for `x`).
pub fn local_pieces(u: f64) -> [[f64; 3]; 4] {
    let v = 1.0 - u;
    [
        [v * v * v, -3.0 * v * v, 6.0 * v],
        [
            3.0 * u * u * u - 6.0 * u * u + 4.0,
            9.0 * u * u - 12.0 * u,
            18.0 * u - 12.0,
        ],
        [
            -3.0 * u * u * u + 3.0 * u * u + 3.0 * u + 1.0,
            -9.0 * u * u + 6.0 * u + 3.0,
            -18.0 * u + 6.0,
        ],
        [u * u * u, 3.0 * u * u, 6.0 * u],
    ]
}

impl CubicBasis {
    /// A basis on `[0, length]` with `elements` equal elements.
    ///
    /// The caller validates the arguments (see [`crate::beam::fem::BeamConfig`]); here
    /// they are only asserted in debug builds.
    pub fn new(length: f64, elements: usize) -> Self {
        debug_assert!(length > 0.0 && elements > 0);
        CubicBasis {
            length,
            elements,
            h: length / elements as f64,
        }
    }

    /// Number of splines, `elements + 3`.
    pub fn len(&self) -> usize {
        self.elements + 3
    }

    /// Always false: a basis has at least four splines.
    pub fn is_empty(&self) -> bool {
        false
    }

    pub fn elements(&self) -> usize {
        self.elements
    }

    /// Element length `h`.
    pub fn element_length(&self) -> f64 {
        self.h
    }

    pub fn length(&self) -> f64 {
        self.length
    }

    /// The element holding `x` and the local coordinate there. Points outside
    /// the beam are clamped to its ends; `x = L` belongs to the last element.
    pub fn locate(&self, x: f64) -> (usize, f64) {
        let s = (x / self.h).clamp(0.0, self.elements as f64);
        let e = (s.floor() as usize).min(self.elements - 1);
        (e, s - e as f64)
    }

    /// The four splines active at `x`: the index of the first and their values
    /// and `x`-derivatives.
    pub fn active(&self, x: f64) -> (usize, [SplineValue; 4]) {
        let (e, u) = self.locate(x);
        (e, self.active_local(u))
    }

    /// The four active splines at local coordinate `u` of any element.
    pub fn active_local(&self, u: f64) -> [SplineValue; 4] {
        let p = local_pieces(u);
        let (d1, d2) = (1.0 / self.h, 1.0 / (self.h * self.h));
        p.map(|[v, du, duu]| SplineValue {
            value: v,
            slope: du * d1,
            curvature: duu * d2,
        })
    }

    /// Spline `k` at `x` (zero away from its support).
    pub fn eval(&self, k: usize, x: f64) -> SplineValue {
        let (first, vals) = self.active(x);
        if (first..first + 4).contains(&k) {
            vals[k - first]
        } else {
            SplineValue {
                value: 0.0,
                slope: 0.0,
                curvature: 0.0,
            }
        }
    }

    /// `Σ_k c_k φ_k(x)` and its two derivatives, for spline coefficients `c`.
    pub fn combine(&self, coefficients: &[f64], x: f64) -> SplineValue {
        debug_assert_eq!(coefficients.len(), self.len());
        let (first, vals) = self.active(x);
        let mut out = SplineValue {
            value: 0.0,
            slope: 0.0,
            curvature: 0.0,
        };
        for (i, s) in vals.iter().enumerate() {
            let c = coefficients[first + i];
            out.value += c * s.value;
            out.slope += c * s.slope;
            out.curvature += c * s.curvature;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The closed form of eq. 2.9, written out piece by piece, as the reference.
    fn paper_spline(x: f64, xc: f64, h: f64) -> f64 {
        let h3 = h * h * h;
        if x <= xc - 2.0 * h || x >= xc + 2.0 * h {
            0.0
        } else if x <= xc - h {
            (x + 2.0 * h - xc).powi(3) / h3
        } else if x <= xc {
            let d = x + h - xc;
            (h3 + 3.0 * h * h * d + 3.0 * h * d * d - 3.0 * d * d * d) / h3
        } else if x <= xc + h {
            let d = xc + h - x;
            (h3 + 3.0 * h * h * d + 3.0 * h * d * d - 3.0 * d * d * d) / h3
        } else {
            (xc + 2.0 * h - x).powi(3) / h3
        }
    }

    #[test]
    fn matches_eq_2_9_everywhere() {
        let basis = CubicBasis::new(0.33, 7);
        let h = basis.element_length();
        for i in 0..=700 {
            let x = 0.33 * i as f64 / 700.0;
            for k in 0..basis.len() {
                let xc = (k as f64 - 1.0) * h;
                let got = basis.eval(k, x).value;
                let want = paper_spline(x, xc, h);
                crate::assert_close!(got, want, abs = 1e-12, "k={k} x={x}: {got} vs {want}");
            }
        }
    }

    #[test]
    fn peak_four_neighbours_one_and_partition_of_six() {
        let basis = CubicBasis::new(2.0, 4);
        let h = basis.element_length();
        for k in 1..basis.len() - 1 {
            let xc = (k as f64 - 1.0) * h;
            crate::assert_close!(basis.eval(k, xc).value, 4.0, abs = 1e-14);
            if xc + h <= 2.0 {
                crate::assert_close!(basis.eval(k, xc + h).value, 1.0, abs = 1e-14);
            }
        }
        // Scaled B-splines sum to 6 and their derivatives to 0 everywhere.
        for i in 0..=100 {
            let x = 2.0 * i as f64 / 100.0;
            let (_, vals) = basis.active(x);
            let sum: f64 = vals.iter().map(|s| s.value).sum();
            let dsum: f64 = vals.iter().map(|s| s.slope).sum();
            let ddsum: f64 = vals.iter().map(|s| s.curvature).sum();
            crate::assert_close!(sum, 6.0, abs = 1e-13);
            crate::assert_close!(dsum, 0.0, abs = 1e-12);
            crate::assert_close!(ddsum, 0.0, abs = 1e-10);
        }
    }

    #[test]
    fn derivatives_match_finite_differences() {
        let basis = CubicBasis::new(1.0, 5);
        let d = 1e-6;
        // Off the knots, where the third derivative jumps.
        for i in 0..200 {
            let x = (i as f64 + 0.37) / 200.0;
            for k in 0..basis.len() {
                let s = basis.eval(k, x);
                let fd1 = (basis.eval(k, x + d).value - basis.eval(k, x - d).value) / (2.0 * d);
                let fd2 = (basis.eval(k, x + d).slope - basis.eval(k, x - d).slope) / (2.0 * d);
                crate::assert_close!(s.slope, fd1, abs = 1e-6 * (1.0 + s.slope.abs()));
                crate::assert_close!(s.curvature, fd2, abs = 1e-5 * (1.0 + s.curvature.abs()));
            }
        }
    }

    #[test]
    fn values_at_the_root_as_the_paper_uses_them() {
        // φ1(0) = 1, φ2(0) = 4, φ3(0) = 1 (paper §2.4). The slopes are
        // φ1'(0) = -3/h and φ3'(0) = +3/h: the paper prints the opposite signs,
        // which leaves its constraint α1 = α3 unchanged.
        let basis = CubicBasis::new(1.0, 10);
        let h = basis.element_length();
        let v: Vec<_> = (0..3).map(|k| basis.eval(k, 0.0)).collect();
        assert_eq!([v[0].value, v[1].value, v[2].value], [1.0, 4.0, 1.0]);
        crate::assert_close!(v[0].slope, -3.0 / h, abs = 1e-12);
        crate::assert_close!(v[1].slope, 0.0, abs = 1e-12);
        crate::assert_close!(v[2].slope, 3.0 / h, abs = 1e-12);
    }
}
