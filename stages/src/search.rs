//! The one-dimensional searches the solvers share: golden section for a
//! peak, bisection for where a predicate turns, and the Illinois variant
//! of regula falsi for where a smooth function changes sign.
//!
//! Each owns the rule of one step and leaves the caller what it alone
//! knows (argmin's split of a solver and its executor): when to stop, and,
//! for regula falsi, which end a probe replaces. The loops that drive them
//! are short and bounded by a step count, so no input can make one run
//! forever, not even a function that returns NaN.

/// `(√5 − 1)/2`: golden section's shrink per step (`sqrt` is correctly
/// rounded, so this is the same double everywhere).
fn golden() -> f64 {
    0.5 * (5f64.sqrt() - 1.0)
}

/// The best point golden section found and the bracket it ended with.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// The better of the last two probes, and its value.
    pub x: f64,
    pub value: f64,
    /// The final bracket `[a, b]`, which holds the peak of a unimodal `f`.
    pub bracket: (f64, f64),
}

impl Peak {
    pub fn midpoint(&self) -> f64 {
        0.5 * (self.bracket.0 + self.bracket.1)
    }
}

/// The largest value of `f` on `[a, b]` by golden section (Kiefer 1953):
/// two probes at the golden ratios, the bracket cut at the worse one, and
/// the better kept as a probe of the next step, so a step costs one
/// evaluation and shrinks the bracket by 0.618. It stops before a step
/// when `done(a, b)`, or after `max_steps`. Ties keep the left probe's
/// side. `f` is taken unimodal on `[a, b]`; where it is not, the result is
/// a local peak, never a point outside the bracket.
pub fn golden_max<E>(
    mut f: impl FnMut(f64) -> Result<f64, E>,
    (mut a, mut b): (f64, f64),
    done: impl Fn(f64, f64) -> bool,
    max_steps: usize,
) -> Result<Peak, E> {
    let ratio = golden();
    let (mut c, mut d) = (b - ratio * (b - a), a + ratio * (b - a));
    let (mut fc, mut fd) = (f(c)?, f(d)?);
    for _ in 0..max_steps {
        if done(a, b) {
            break;
        }
        if fc >= fd {
            (b, d, fd) = (d, c, fc);
            c = b - ratio * (b - a);
            fc = f(c)?;
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + ratio * (b - a);
            fd = f(d)?;
        }
    }
    let (x, value) = if fc >= fd { (c, fc) } else { (d, fd) };
    Ok(Peak {
        x,
        value,
        bracket: (a, b),
    })
}

/// Where `turned` first holds on `[lo, hi]`, given that it does not at
/// `lo` and does at `hi`: the bracket halved until `done(lo, hi)` or after
/// `max_steps`, returned with `turned(hi)` and `!turned(lo)` still true.
pub fn bisect<E>(
    mut turned: impl FnMut(f64) -> Result<bool, E>,
    (mut lo, mut hi): (f64, f64),
    done: impl Fn(f64, f64) -> bool,
    max_steps: usize,
) -> Result<(f64, f64), E> {
    for _ in 0..max_steps {
        let mid = 0.5 * (lo + hi);
        // Adjacent numbers: nothing fits between.
        if done(lo, hi) || mid <= lo || mid >= hi {
            break;
        }
        if turned(mid)? {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    Ok((lo, hi))
}

/// Which end of a [`RegulaFalsi`] bracket a probe replaces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    Lo,
    Hi,
}

/// A bracket `[lo, hi]` on whose ends a function has opposite signs (or,
/// at an end, no value yet), closed by the Illinois variant of regula
/// falsi (Dowell and Jarratt, BIT 11, 1971): the next probe is the chord's
/// zero, and an end that stays twice in a row has its value halved, which
/// keeps the chord from crawling to one side. Where the chord does not
/// help (no finite value at an end, a chord outside the bracket, or
/// `stall_limit` probes in a row that did not halve the bracket, after
/// which one midpoint is taken) the probe is the midpoint, so the worst
/// case is a few times bisection's steps, and a smooth simple crossing
/// takes about a dozen where bisection takes fifty.
#[derive(Debug, Clone, PartialEq)]
pub struct RegulaFalsi {
    pub lo: f64,
    pub lo_value: Option<f64>,
    pub hi: f64,
    pub hi_value: Option<f64>,
    /// The end the last probe moved.
    moved: Option<End>,
    /// Probes in a row that did not halve the bracket.
    stalls: usize,
    stall_limit: usize,
}

impl RegulaFalsi {
    pub fn new(lo: (f64, Option<f64>), hi: (f64, Option<f64>), stall_limit: usize) -> Self {
        RegulaFalsi {
            lo: lo.0,
            lo_value: lo.1,
            hi: hi.0,
            hi_value: hi.1,
            moved: None,
            stalls: 0,
            stall_limit,
        }
    }

    pub fn width(&self) -> f64 {
        self.hi - self.lo
    }

    /// Down to adjacent numbers: no probe fits between the ends.
    pub fn exhausted(&self) -> bool {
        let mid = 0.5 * (self.lo + self.hi);
        mid <= self.lo || mid >= self.hi
    }

    /// The next probe, at least `margin` inside either end (a chord that
    /// would land closer is pulled in; a bracket narrower than two margins
    /// is probed at its midpoint).
    pub fn next(&self, margin: f64) -> f64 {
        let mid = 0.5 * (self.lo + self.hi);
        let chord = match (self.lo_value, self.hi_value) {
            (Some(gl), Some(gh))
                if gl.is_finite()
                    && gh.is_finite()
                    && self.stalls < self.stall_limit
                    && 2.0 * margin < self.width() =>
            {
                let t = gl / (gl - gh);
                (self.lo + t * self.width()).clamp(self.lo + margin, self.hi - margin)
            }
            _ => return mid,
        };
        // A NaN chord (infinite or equal values) fails both comparisons.
        if chord > self.lo && chord < self.hi {
            chord
        } else {
            mid
        }
    }

    /// Puts the probe `x`, of value `value`, at `end`.
    pub fn record(&mut self, x: f64, value: Option<f64>, end: End) {
        let before = self.width();
        if self.moved == Some(end) {
            let other = match end {
                End::Lo => &mut self.hi_value,
                End::Hi => &mut self.lo_value,
            };
            *other = other.map(|v| 0.5 * v);
        }
        match end {
            End::Lo => (self.lo, self.lo_value) = (x, value),
            End::Hi => (self.hi, self.hi_value) = (x, value),
        }
        self.moved = Some(end);
        let halved = self.width() <= 0.5 * before;
        self.stalls = if halved || self.stalls >= self.stall_limit {
            0
        } else {
            self.stalls + 1
        };
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::convert::Infallible;

    fn total(f: impl Fn(f64) -> f64) -> impl FnMut(f64) -> Result<f64, Infallible> {
        move |x| Ok(f(x))
    }

    #[test]
    fn golden_section_finds_a_parabola_s_peak_to_the_bracket_it_stops_at() {
        let peak_at = 0.3;
        // No offset: beside 2 − (x − 0.3)² every value within 1e-8 of the
        // peak would round to 2, and a peak is only found to √ε there.
        let f = total(|x: f64| -(x - peak_at).powi(2));
        let done = |a: f64, b: f64| b - a <= 1e-9;
        let Ok(p) = golden_max(f, (0.0, 1.0), done, 200);
        let (a, b) = p.bracket;
        assert!(b - a <= 1e-9 && a <= peak_at && peak_at <= b, "{p:?}");
        assert!(a <= p.x && p.x <= b, "{p:?}");
        // Each step keeps a probe: 0.618ⁿ ≤ 1e-9 takes 44 steps.
        let mut calls = 0;
        let counted = |x: f64| {
            calls += 1;
            Ok::<_, Infallible>(-(x - peak_at).powi(2))
        };
        let Ok(_) = golden_max(counted, (0.0, 1.0), done, 200);
        assert_eq!(calls, 2 + 44);
    }

    #[test]
    fn golden_section_on_a_nan_function_still_ends() {
        let Ok(p) = golden_max(total(|_| f64::NAN), (0.0, 1.0), |_, _| false, 100);
        assert!((0.0..=1.0).contains(&p.x), "{p:?}");
    }

    #[test]
    fn bisection_keeps_its_invariant_and_meets_the_edge() {
        let edge = 2f64.sqrt();
        let turned = |x: f64| Ok::<_, Infallible>(x * x >= 2.0);
        let done = |lo: f64, hi: f64| hi - lo <= 4.0 * f64::EPSILON * hi;
        let Ok((lo, hi)) = bisect(turned, (0.0, 2.0), done, 200);
        assert!(lo * lo < 2.0 && hi * hi >= 2.0);
        crate::assert_close!(hi, edge, rel = 4.0 * f64::EPSILON);
        // A tolerance finer than f64 ends at adjacent numbers, not in a hang.
        let Ok((lo, hi)) = bisect(turned, (0.0, 2.0), |_, _| false, 10_000);
        assert_eq!(lo.next_up(), hi);
    }

    /// Regula falsi against bisection on the same crossing: the same
    /// root, in a fraction of the steps on a smooth simple one, and still
    /// a bounded number on a triple root, where the chord crawls.
    #[test]
    fn regula_falsi_meets_bisection_s_root_in_fewer_steps() {
        let solve = |g: &dyn Fn(f64) -> f64| {
            let mut r = RegulaFalsi::new((0.0, Some(g(0.0))), (3.0, Some(g(3.0))), 3);
            let mut steps = 0;
            while r.width() > 4.0 * f64::EPSILON * r.hi && !r.exhausted() {
                let x = r.next(0.0);
                let gx = g(x);
                r.record(x, Some(gx), if gx > 0.0 { End::Lo } else { End::Hi });
                steps += 1;
                assert!(steps < 1000, "{r:?}");
            }
            (0.5 * (r.lo + r.hi), steps)
        };
        let smooth = |x: f64| 2.0 - x * x;
        let (root, steps) = solve(&smooth);
        crate::assert_close!(root, 2f64.sqrt(), rel = 4.0 * f64::EPSILON);
        assert!(steps <= 12, "{steps} steps");
        let triple = |x: f64| -(x - 1.25).powi(3);
        let (root, steps) = solve(&triple);
        // A triple root is flat: |g| stays below ε within (ε)^(1/3) of it.
        crate::assert_close!(root, 1.25, abs = 1e-5);
        assert!(steps <= 4 * 54, "{steps} steps");
    }

    #[test]
    fn regula_falsi_without_a_value_at_an_end_probes_the_midpoint() {
        let r = RegulaFalsi::new((0.0, None), (4.0, Some(-1.0)), 2);
        assert_eq!(r.next(0.0), 2.0);
        let r = RegulaFalsi::new((0.0, Some(1.0)), (4.0, Some(f64::NEG_INFINITY)), 2);
        assert_eq!(r.next(0.0), 2.0);
        let r = RegulaFalsi::new((0.0, Some(1.0)), (4.0, Some(-3.0)), 2);
        assert_eq!(r.next(0.0), 1.0);
        // Kept a margin inside the ends.
        let r = RegulaFalsi::new((0.0, Some(1e-9)), (4.0, Some(-3.0)), 2);
        assert_eq!(r.next(0.5), 0.5);
    }
}
