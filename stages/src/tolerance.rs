//! Numerical comparison with a stated tolerance, for the tests of this
//! crate and of the pipeline: one helper, so that every check says which
//! kind of tolerance it uses and fails with the numbers that broke it.
//!
//! The three kinds, as in faer's and nalgebra's tests:
//! - `eps_n = n, scale = s`: `n · ε · s`, a rounding-error bound — `n`
//!   the operations (or the dimension) the computation's error grows
//!   with, `s` the size of the quantities it rounds (a matrix norm, a
//!   peak value), ε the unit roundoff of f64;
//! - `rel = t`: `t · |want|`, a relative tolerance for results whose
//!   error is set by something other than rounding (a truncation, a
//!   stopping tolerance, a mesh);
//! - `abs = t`: `t` itself, for quantities compared with zero or with
//!   known absolute accuracy (a sample interval, a unit).
//!
//! ```
//! stages::assert_close!(0.1 + 0.2, 0.3, eps_n = 2, scale = 0.3);
//! stages::assert_close!(72.553, 72.55, rel = 1e-4);
//! stages::assert_close!(1e-17, 0.0, abs = 1e-15, "a residual of {}", 1e-17);
//! ```

/// How far apart two numbers may be (see the module notes).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tolerance {
    Abs(f64),
    Rel(f64),
    EpsN { n: f64, scale: f64 },
}

impl Tolerance {
    /// The largest difference allowed when `want` is expected.
    pub fn allowed(self, want: f64) -> f64 {
        match self {
            Tolerance::Abs(t) => t,
            Tolerance::Rel(t) => t * want.abs(),
            Tolerance::EpsN { n, scale } => n * f64::EPSILON * scale.abs(),
        }
    }
}

/// What [`assert_close!`](crate::assert_close) compares: a float, or a
/// reference to one (as iterators hand them out).
pub trait Number {
    fn as_f64(&self) -> f64;
}

impl Number for f64 {
    fn as_f64(&self) -> f64 {
        *self
    }
}

impl Number for f32 {
    fn as_f64(&self) -> f64 {
        f64::from(*self)
    }
}

impl<T: Number + ?Sized> Number for &T {
    fn as_f64(&self) -> f64 {
        (**self).as_f64()
    }
}

/// `Ok` when `got` is within `tol` of `want` (a NaN never is), else what
/// failed: both numbers, their difference and the tolerance.
pub fn check(got: f64, want: f64, tol: Tolerance) -> Result<(), String> {
    let (difference, allowed) = ((got - want).abs(), tol.allowed(want));
    if difference <= allowed {
        return Ok(());
    }
    Err(format!(
        "got {got:e}, want {want:e}: |difference| {difference:e} > {allowed:e} ({tol:?})"
    ))
}

/// Asserts that two `f64` are close: `assert_close!(got, want, abs = t)`,
/// `rel = t` or `eps_n = n, scale = s` (see [`crate::tolerance`]), then
/// optionally a message in `format!` style.
#[macro_export]
macro_rules! assert_close {
    (@check $got:expr, $want:expr, $tol:expr) => {{
        let got = $crate::tolerance::Number::as_f64(&$got);
        let want = $crate::tolerance::Number::as_f64(&$want);
        if let Err(why) = $crate::tolerance::check(got, want, $tol) {
            panic!("assert_close!({}, {}): {why}", stringify!($got), stringify!($want));
        }
    }};
    (@check $got:expr, $want:expr, $tol:expr, $($msg:tt)+) => {{
        let got = $crate::tolerance::Number::as_f64(&$got);
        let want = $crate::tolerance::Number::as_f64(&$want);
        if let Err(why) = $crate::tolerance::check(got, want, $tol) {
            panic!(
                "assert_close!({}, {}): {why}: {}",
                stringify!($got),
                stringify!($want),
                format!($($msg)+)
            );
        }
    }};
    ($got:expr, $want:expr, abs = $t:expr $(, $($msg:tt)+)?) => {
        $crate::assert_close!(@check $got, $want, $crate::tolerance::Tolerance::Abs($t) $(, $($msg)+)?)
    };
    ($got:expr, $want:expr, rel = $t:expr $(, $($msg:tt)+)?) => {
        $crate::assert_close!(@check $got, $want, $crate::tolerance::Tolerance::Rel($t) $(, $($msg)+)?)
    };
    ($got:expr, $want:expr, eps_n = $n:expr, scale = $s:expr $(, $($msg:tt)+)?) => {
        $crate::assert_close!(
            @check $got, $want,
            $crate::tolerance::Tolerance::EpsN { n: ($n) as f64, scale: $s }
            $(, $($msg)+)?
        )
    };
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_kind_allows_what_it_says_and_no_more() {
        assert!(check(1.0 + 1e-9, 1.0, Tolerance::Abs(1e-9 * 1.000_001)).is_ok());
        assert!(check(1.0 + 2e-9, 1.0, Tolerance::Abs(1e-9)).is_err());
        assert!(check(1e6 + 1.0, 1e6, Tolerance::Rel(1.000_001e-6)).is_ok());
        assert!(check(1e6 + 2.0, 1e6, Tolerance::Rel(1e-6)).is_err());
        let one_ulp = Tolerance::EpsN { n: 1.0, scale: 1.0 };
        assert!(check(1.0 + f64::EPSILON, 1.0, one_ulp).is_ok());
        assert!(check(1.0 + 2.0 * f64::EPSILON, 1.0, one_ulp).is_err());
    }

    #[test]
    fn a_nan_is_never_close() {
        assert!(check(f64::NAN, 1.0, Tolerance::Abs(f64::INFINITY)).is_err());
        assert!(check(1.0, f64::NAN, Tolerance::Rel(1.0)).is_err());
    }

    #[test]
    #[should_panic(expected = "assert_close!(2.0, 1.0): got 2e0, want 1e0")]
    fn the_macro_names_the_expressions_and_numbers() {
        crate::assert_close!(2.0, 1.0, abs = 0.5, "at {}", 3);
    }

    #[test]
    fn the_macro_passes_close_numbers_with_a_message() {
        crate::assert_close!(0.1 + 0.2, 0.3, eps_n = 2, scale = 0.3, "k = {}", 1);
        crate::assert_close!(1.0, 1.0, rel = 0.0);
    }
}
