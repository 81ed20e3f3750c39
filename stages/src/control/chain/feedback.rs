//! The loops the analytical bound does not cover, certified on the full
//! model: the collocated modal plant `T(s)` behind a scalar lag `F(s)`
//! (the sensor chain's, §9; `F = 1` for the ideal differentiator), closed
//! by a static gain or by a dynamic controller.
//!
//! With `T̃ = F·T` and the feedback written `u = −K̃(s) y` (`K̃ = G` for a
//! gain, `−K` for a controller that adds `K y` to the actuators), the
//! closed loop from an actuator disturbance to the measured signal is
//! `H = T̃ (I + K̃ T̃)⁻¹`. Nothing here forms a state-space matrix of the
//! model: every quantity is a sum over the modes at one frequency, so a
//! mesh's thousands of modes cost `O(modes)` per frequency interval, not
//! the `O(modes³)` of dense eigenvalues; the modes far above the interval
//! are summed at once (`far_modes`), so below the over-damped modes'
//! slow poles an interval costs the resonant modes only. The same bounds
//! certify the feedback channel `NK̃` (`LoopThrough::feedback_channel`),
//! the small-gain test's factor.
//!
//! **Bounds on an interval.** On `j[c − h, c + h]` the modes give
//! `sup‖T⁽ᵏ⁾‖`, `k = 0, 1, 2`, from the distances to their poles
//! (`norm::mode_bounds`); the all-pole lag gives `sup|F⁽ᵏ⁾|` from
//! `F'/F = −Σ 1/(s − qⱼ)` and `F''/F = (Σ 1/(s − qⱼ))² + Σ 1/(s − qⱼ)²`;
//! a controller in modal form `Σⱼ Rⱼ/(s − λⱼ)` gives
//! `‖K⁽ᵏ⁾‖ ≤ k!Σⱼ‖Rⱼ‖/dⱼᵏ⁺¹` the same way. With `M = I + K̃T̃`, `N = M⁻¹`:
//! `‖M − M₀‖ ≤ h·sup‖M'‖`, so `‖N‖ ≤ ‖N₀‖/(1 − q)` with
//! `q = h‖N₀‖ sup‖M'‖`, and `H'' = T̃''N + 2T̃'N' + T̃N''` with
//! `N' = −NM'N`, `N'' = −NM''N + 2NM'NM'N` bounds the curvature.
//!
//! **The norm.** Taylor's theorem then bounds `σ(H)` on the interval by
//! its affine part at the ends (`σ` of an affine function is convex) plus
//! `½h² sup‖H''‖`, and `norm::certify`'s branch and bound does the rest,
//! as for the ideal loop.
//!
//! **Stability** by the argument principle (Nyquist): with `P` open-loop
//! poles in the right half plane (the controller's; the modes and the lag
//! are stable), the closed loop has `Z = P − Δarg/π` there, `Δarg` the
//! change of `arg det M(jω)` over `ω ∈ [0, ∞)` (`M(0) = I` because the
//! velocity output has `T(0) = 0`; the negative axis mirrors it). On an
//! interval `det M = det M₀ · det(I + N₀(M − M₀))` and each eigenvalue of
//! the second factor lies within `q` of 1, so the argument moves by at most
//! `p·asin q` from the centre's; with that below `π/2` on every interval,
//! consecutive centres' arguments differ by less than `π` and the
//! principal difference is the true one. Above a frequency where
//! `‖K̃T̃‖ ≤ sin(0.45π/p)` for good, the argument stays near zero. The
//! count is exact, not a tolerance; the dense eigenvalues of the tests
//! check it.

use crate::control::norm::small::{Block, Square};
use crate::control::norm::{self, IntervalBound, Norm, Reduced};
use crate::dynamics::Lag;
use crate::dynamics::ModalLoop;
use crate::error::{Error, Result};
use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef, c64};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;
use std::ops::{Add, Mul, Sub};
use std::sync::Arc;

/// What closes the loop.
#[derive(Debug, Clone, Copy)]
pub enum Feedback<'a> {
    /// `u = −G y`.
    Gain(MatRef<'a, f64>),
    /// `u = K(s) y`, `K = C(sI − A)⁻¹B`.
    Controller(&'a Controller),
}

/// The feedback with what its bounds need, computed once. A controller
/// is kept in its [`ModalController`] form, so that each frequency costs
/// `O(states·p²)` and its bounds follow from the distances to its poles
/// like the modes'.
#[derive(Debug, Clone)]
enum Compensator {
    Gain {
        /// Row-major.
        gain: Vec<f64>,
        norm: f64,
    },
    Controller {
        form: ModalController,
        /// `‖Rⱼ‖_F`, pole by pole.
        sizes: Vec<f64>,
    },
}

/// How closely the modal form must reproduce the controller's resolvent
/// `C(sI − A)⁻¹B`, relative: a controller whose `A` is too close to
/// defective for its eigenvectors to carry it is refused, not trusted.
const MODAL_FORM: f64 = 1e-9;

/// A controller as `K(s) = Σⱼ Rⱼ/(s − λⱼ)`: the poles `λⱼ` of
/// `A_K = VΛV⁻¹` and their residues `Rⱼ = C vⱼ wⱼᵀ B`, each `p×p`
/// row-major. One eigen-decomposition when built, then `O(states·p²)`
/// per frequency, where the resolvent costs a dense factorisation each
/// time (`O(states³)`: at the 3000-element mesh's 500-state controllers,
/// minutes over the export's few thousand frequencies). Checked against
/// the resolvent when built.
#[derive(Debug, Clone)]
pub struct ModalController {
    pub(crate) poles: Vec<c64>,
    pub(crate) residues: Vec<Vec<c64>>,
    pub(crate) p: usize,
}

impl ModalController {
    /// `k`'s modal form, refused when it does not reproduce
    /// `C(sI − A)⁻¹B` to [`MODAL_FORM`] at a tenth of, at and ten times
    /// its largest pole's modulus.
    pub fn new(k: &Controller) -> Result<Self> {
        let failed = |e: String| Error::numerical("the controller's modal form", e);
        let eigen = k.a.eigen().map_err(|e| failed(format!("{e:?}")))?;
        let (v, lambda) = (eigen.U(), eigen.S().column_vector());
        let n = v.nrows();
        let w = v.partial_piv_lu().solve(Mat::<c64>::identity(n, n));
        let (cv, wb) = (complex(k.c.as_ref()) * v, &w * complex(k.b.as_ref()));
        let p = k.b.ncols();
        let residues: Vec<Vec<c64>> = (0..n)
            .map(|j| {
                (0..p * p)
                    .map(|e| cv[(e / p, j)] * wb[(j, e % p)])
                    .collect()
            })
            .collect();
        let form = ModalController {
            poles: (0..n).map(|j| lambda[j]).collect(),
            residues,
            p,
        };
        let reach = norm::largest_modulus(&form.poles).max(1.0);
        for omega in [0.1, 1.0, 10.0].map(|f| f * reach) {
            let direct = k.at(omega);
            let off = norm::sigma_frobenius((&form.on_axis(omega) - &direct).as_ref());
            let size = norm::sigma_frobenius(direct.as_ref());
            if off.is_nan() || off > MODAL_FORM * size {
                return Err(failed(format!(
                    "its eigenvectors reproduce K(s) only to {:.1e} (relative) at {omega:.4e} rad/s: \
                     A is numerically defective",
                    off / size,
                )));
            }
        }
        Ok(form)
    }

    /// `K(s)`.
    pub fn at(&self, s: c64) -> Mat<c64> {
        let p = self.p;
        let mut k = Mat::<c64>::zeros(p, p);
        for (&q, r) in self.poles.iter().zip(&self.residues) {
            let inv = (s - q).inv();
            for e in 0..p * p {
                k[(e / p, e % p)] += r[e] * inv;
            }
        }
        k
    }

    /// `K(jω)`.
    pub fn on_axis(&self, omega: f64) -> Mat<c64> {
        self.at(c64::new(0.0, omega))
    }
}

fn complex(m: MatRef<'_, f64>) -> Mat<c64> {
    Mat::from_fn(m.nrows(), m.ncols(), |i, j| c64::new(m[(i, j)], 0.0))
}

impl Compensator {
    fn new(feedback: Feedback<'_>) -> Result<Self> {
        Ok(match feedback {
            Feedback::Gain(g) => Compensator::Gain {
                gain: (0..g.nrows() * g.ncols())
                    .map(|e| g[(e / g.ncols(), e % g.ncols())])
                    .collect(),
                norm: norm::sigma_max(complex(g).as_ref())?,
            },
            Feedback::Controller(k) => {
                let form = ModalController::new(k)?;
                let sizes = form
                    .residues
                    .iter()
                    .map(|r| r.iter().map(|x| x.norm_sqr()).sum::<f64>().sqrt())
                    .collect();
                Compensator::Controller { form, sizes }
            }
        })
    }

    /// `K̃(s)`, `dK̃/ds` and `sup‖K̃⁽ᵏ⁾‖` on `[s − jh, s + jh]`, `k = 0..2`:
    /// `K̃ = −K` for a controller, with `‖K⁽ᵏ⁾‖ ≤ k!Σⱼ‖Rⱼ‖/dⱼᵏ⁺¹`.
    fn at(&self, s: c64, h: f64, scale: f64) -> (Square, Square, [f64; 3]) {
        match self {
            Compensator::Gain { gain, norm } => {
                let p = gain.len().isqrt();
                let k = Square::real(gain, p, scale);
                (k, Square::zeros(p), [scale * norm, 0.0, 0.0])
            }
            Compensator::Controller { form, sizes } => {
                let (poles, residues, p) = (&form.poles, &form.residues, form.p);
                let (mut k, mut dk) = (Square::zeros(p), Square::zeros(p));
                let mut bounds = [0.0; 3];
                let (lo, hi) = ((s.im - h).max(0.0), s.im + h);
                for ((&q, r), &size) in poles.iter().zip(residues).zip(sizes) {
                    let inv = (s - q).inv();
                    let (value, slope) = (inv * scale, inv * inv * scale);
                    let entries = k.entries_mut().iter_mut().zip(dk.entries_mut());
                    for ((k, dk), &r) in entries.zip(r) {
                        *k -= r * value;
                        *dk += r * slope;
                    }
                    // One division a pole: `size/dᵏ⁺¹` by powers of `1/d`.
                    let inv_d = 1.0 / norm::distance_to_axis_segment(q, lo, hi);
                    let first = scale * size * inv_d;
                    bounds[0] += first;
                    bounds[1] += first * inv_d;
                    bounds[2] += 2.0 * first * inv_d * inv_d;
                }
                (k, dk, bounds)
            }
        }
    }

    /// An upper limit of `‖K̃(jω)‖` for every `ω ≥ w` from
    /// [`norm::clear_of`] the poles `λⱼ` on.
    fn beyond(&self, w: f64, scale: f64) -> f64 {
        match self {
            Compensator::Gain { norm, .. } => scale * norm,
            Compensator::Controller { sizes, .. } => 2.0 * scale * sizes.iter().sum::<f64>() / w,
        }
    }

    fn poles(&self) -> &[c64] {
        match self {
            Compensator::Gain { .. } => &[],
            Compensator::Controller { form, .. } => &form.poles,
        }
    }
}

/// A modal plant behind a lag, closed by a feedback whose output is
/// scaled by `scale` (1 as designed; the gain margin varies it).
#[derive(Debug, Clone)]
pub struct LoopThrough {
    /// Shared by the scaled copies of the gain-margin search and by the
    /// designs closed around one Monte Carlo sample.
    open: OpenPlant,
    lag: Lag,
    feedback: Compensator,
    scale: f64,
    channel: Channel,
    /// The feedback's values on a like loop's intervals, when remembered
    /// ([`LoopThrough::remembering`]): the Monte Carlo's samples close the
    /// same controller at the same scale and start their certificates from
    /// those intervals, so each is computed once instead of once a sample
    /// (a dynamic controller's 40 poles per interval were a sixth of the
    /// stage).
    remembered: Option<Arc<Tabulated<Values>>>,
}

/// A transfer's value, its `d/ds` at an interval's centre, and
/// `sup‖X⁽ᵏ⁾‖`, `k = 0..2`, on the interval.
type Values = (Square, Square, [f64; 3]);

/// Values computed once on given intervals and found again by the
/// interval, `(c, h)` exactly as the branch and bound forms them
/// ([`intervals_between`]): what every certificate started from the same
/// leaves would otherwise compute again.
#[derive(Debug)]
struct Tabulated<V> {
    /// Ascending, distinct.
    at: Vec<(f64, f64)>,
    /// The centres alone, for the search.
    centres: Vec<f64>,
    values: Vec<V>,
}

impl<V> Tabulated<V> {
    /// `value` on each of `at` (ascending and distinct).
    fn over(at: Vec<(f64, f64)>, value: impl Fn(f64, f64) -> V) -> Self {
        let values = at.iter().map(|&(c, h)| value(c, h)).collect();
        let centres = at.iter().map(|x| x.0).collect();
        Tabulated {
            at,
            centres,
            values,
        }
    }

    fn get(&self, c: f64, h: f64) -> Option<&V> {
        let first = self.centres.partition_point(|&x| x < c);
        let mut same = self.at[first..].iter().take_while(|x| x.0 == c);
        let k = same.position(|x| x.1 == h)?;
        Some(&self.values[first + k])
    }
}

/// The intervals between `edges` (a certificate's leaves, in any order)
/// as `(c, h)`, the centre and half-width the branch and bound forms,
/// ascending.
pub(crate) fn intervals_between(edges: &[f64]) -> Vec<(f64, f64)> {
    let mut edges = edges.to_vec();
    edges.sort_by(f64::total_cmp);
    edges.dedup();
    edges
        .windows(2)
        .map(|e| (0.5 * (e[0] + e[1]), 0.5 * (e[1] - e[0])))
        .collect()
}

/// Which transfer of the closed loop the norm and the response are of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Channel {
    /// `H = T̃N`, `N = (I + K̃T̃)⁻¹`: from an actuator disturbance to the
    /// measured signal.
    Plant,
    /// `NK̃`: from a disturbance at the measured signal to the feedback's
    /// output, `−K(I − T̃K)⁻¹` for a controller; the channel a dynamic
    /// design's dropped modes close ([`LoopThrough::feedback_channel`]).
    Feedback,
}

/// What one interval `[c − h, c + h]` gives.
struct Piece {
    /// `σ(H(jc))` and an upper limit of `σ(H)` on the interval.
    sigma: f64,
    upper: f64,
    /// `det M(jc)`, and `q`: `det M` keeps within `p·asin q` of its
    /// argument on the interval (none when `q ≥ 1`).
    det: c64,
    q: f64,
}

/// A modal plant with what every loop closed around it needs, prepared
/// once: a Monte Carlo sample's designs share one ([`LoopThrough::around`]).
#[derive(Debug, Clone)]
pub struct OpenPlant {
    plant: Arc<Reduced>,
    poles: Arc<Vec<c64>>,
    /// `T`, `dT/ds` and [`norm::mode_bounds`] on the intervals its loops'
    /// certificates start from, when tabulated ([`Self::tabulating`]).
    tabulated: Option<Arc<Tabulated<Values>>>,
}

impl OpenPlant {
    /// `l`'s modes the pairs move; an error when they move none, or one
    /// of them is undamped (a pole on the imaginary axis).
    pub fn new(l: &ModalLoop) -> Result<Self> {
        let plant = Reduced::exact(l)?;
        if plant.omega.is_empty() {
            return Err(Error::numerical(
                "the closed loop",
                "the pairs move no mode: the loop's transfer function is zero",
            ));
        }
        if plant
            .omega
            .iter()
            .zip(&plant.zeta)
            .any(|(w, z)| w * z == 0.0)
        {
            return Err(Error::numerical(
                "the closed loop",
                "an undamped mode the pairs move: a pole on the imaginary axis",
            ));
        }
        Ok(OpenPlant {
            poles: Arc::new(norm::open_loop_poles(&plant)),
            plant: Arc::new(plant),
            tabulated: None,
        })
    }

    /// The same plant with its values on `intervals` (ascending and
    /// distinct `(c, h)`, [`intervals_between`]) computed once: a Monte
    /// Carlo sample's designs start their certificates from their nominal
    /// leaves, and the static gains' leaves coincide on half their
    /// intervals, where each design computed the plant's modal sums again.
    pub fn tabulating(self, intervals: Vec<(f64, f64)>) -> Self {
        let tabulated = Tabulated::over(intervals, |c, h| self.values(c, h));
        OpenPlant {
            tabulated: Some(Arc::new(tabulated)),
            ..self
        }
    }

    /// `T(jc)`, `dT/ds` there and `sup‖T⁽ᵏ⁾‖` on `j[c − h, c + h]`.
    fn values(&self, c: f64, h: f64) -> Values {
        let (t, dt) = self.plant.t_and_derivative(c64::new(0.0, c));
        let (lo, hi) = ((c - h).max(0.0), c + h);
        (t, dt, norm::mode_bounds(&self.plant, &self.poles, lo, hi))
    }

    /// [`Self::values`], tabulated or computed.
    fn on(&self, c: f64, h: f64) -> Values {
        match self.tabulated.as_ref().and_then(|t| t.get(c, h)) {
            Some(v) => v.clone(),
            None => self.values(c, h),
        }
    }
}

impl LoopThrough {
    /// `l` behind `lag`, closed by `feedback`.
    pub fn new(l: &ModalLoop, lag: &Lag, feedback: Feedback<'_>) -> Result<Self> {
        Self::closing(l, lag.clone(), Compensator::new(feedback)?)
    }

    /// The same lag and feedback around another plant (a Monte Carlo's
    /// sampled loops): the controller's modal form, an eigendecomposition
    /// checked against its resolvent, is not computed again, nor the
    /// plant's modal sums for each design closed around it.
    pub fn around(&self, plant: &OpenPlant) -> Self {
        LoopThrough {
            open: plant.clone(),
            ..self.clone()
        }
    }

    fn closing(l: &ModalLoop, lag: Lag, feedback: Compensator) -> Result<Self> {
        Ok(LoopThrough {
            open: OpenPlant::new(l)?,
            lag,
            feedback,
            scale: 1.0,
            channel: Channel::Plant,
            remembered: None,
        })
    }

    /// The same loop, remembering its controller's values on the
    /// intervals between `edges` (a certificate's [`norm::certify_counting`]
    /// leaves, which samples start from): a gain is remembered by nothing,
    /// its values cost nothing.
    pub(crate) fn remembering(&self, edges: &[f64]) -> Self {
        let mut out = self.clone();
        if let Compensator::Gain { .. } = self.feedback {
            return out;
        }
        let remembered = Tabulated::over(intervals_between(edges), |c, h| {
            self.feedback.at(c64::new(0.0, c), h, self.scale)
        });
        out.remembered = Some(Arc::new(remembered));
        out
    }

    /// [`Compensator::at`] on the axis, remembered or computed.
    fn feedback_on(&self, c: f64, h: f64) -> Values {
        match self.remembered.as_ref().and_then(|r| r.get(c, h)) {
            Some(v) => v.clone(),
            None => self.feedback.at(c64::new(0.0, c), h, self.scale),
        }
    }

    /// The same loop seen from a disturbance at the measured signal to the
    /// feedback's output, `N K̃`: its [`Self::norm`] is the small-gain
    /// test's `‖K(I − T̃K)⁻¹‖∞`, certified like the plant channel's.
    pub fn feedback_channel(&self) -> Self {
        LoopThrough {
            channel: Channel::Feedback,
            ..self.clone()
        }
    }

    /// The same loop with the feedback's output scaled by `scale`.
    pub fn scaled(&self, scale: f64) -> Self {
        LoopThrough {
            scale,
            remembered: None,
            ..self.clone()
        }
    }

    pub(crate) fn pairs(&self) -> usize {
        self.open.plant.p
    }

    /// `K̃(jω)T̃(jω)`, the loop gain at the feedback's scale: the loop goes
    /// unstable at a scale `k` only where `det(I + k·K̃T̃(jω))` vanishes.
    pub fn loop_gain(&self, omega: f64) -> Mat<c64> {
        let s = c64::new(0.0, omega);
        let (t, _) = self.plant_at(s);
        let (k, _, _) = self.feedback.at(s, 0.0, self.scale);
        (&k * &t).to_mat()
    }

    /// Frequencies that resolve the loop gain's phase: a logarithmic grid up
    /// to where `‖K̃T̃‖` stays below `small` for good (a first-order lag's
    /// phase moves by under 1° per step), and around every resonance of the
    /// plant, the lag and the controller a grid in steps of half its
    /// half-power half-bandwidth over the ±6 half-bandwidths its phase
    /// swings over.
    pub(crate) fn phase_grid(&self, small: f64) -> Result<Vec<f64>> {
        let top = norm::doubling(self.settled(), |w| {
            let (t, k) = self.beyond(w);
            k * t <= small
        })?;
        let seeds = self.seeds();
        let lowest = seeds
            .iter()
            .map(|r| r.0)
            .filter(|&w| w > 0.0)
            .fold(top, f64::min);
        let bottom = 1e-4 * lowest;
        const LOG_POINTS: usize = 1000;
        let ratio = (top / bottom).ln() / (LOG_POINTS - 1) as f64;
        let mut grid: Vec<f64> = (0..LOG_POINTS)
            .map(|i| bottom * (ratio * i as f64).exp())
            .collect();
        for (w, d) in seeds {
            grid.extend(
                (-12..=12)
                    .map(|t| w + 0.5 * f64::from(t) * d)
                    .filter(|&v| v > 0.0),
            );
        }
        grid.sort_by(f64::total_cmp);
        grid.dedup();
        Ok(grid)
    }

    /// `T̃(s)` and `dT̃/ds`.
    fn plant_at(&self, s: c64) -> (Square, Square) {
        let (t, dt) = self.open.plant.t_and_derivative(s);
        self.behind_the_lag(s, t, dt)
    }

    /// `T̃ = F·T` and `dT̃/ds = F·T' + F'·T` from `T` and `T'` at `s`.
    fn behind_the_lag(&self, s: c64, t: Square, dt: Square) -> (Square, Square) {
        let (f, df) = self.lag.value_and_derivative(s);
        let slope = &dt.scaled(f) + &t.scaled(df);
        (t.scaled(f), slope)
    }

    /// `H(jω)`, exactly (infinite where `I + K̃T̃` is singular: a
    /// closed-loop pole at `jω`).
    pub(crate) fn response(&self, omega: f64) -> Square {
        let s = c64::new(0.0, omega);
        let (t, _) = self.plant_at(s);
        let (k, _, _) = self.feedback.at(s, 0.0, self.scale);
        let p = t.size();
        let Some(n) = (&k * &t).plus_identity().inverse_and_determinant().0 else {
            return Square::infinite(p);
        };
        match self.channel {
            Channel::Plant => &t * &n,
            Channel::Feedback => &n * &k,
        }
    }

    fn piece(&self, c: f64, h: f64) -> Result<Piece> {
        let s = c64::new(0.0, c);
        let (t, dt, plant) = self.open.on(c, h);
        let (t, dt) = self.behind_the_lag(s, t, dt);
        let (k, dk, feedback) = self.feedback_on(c, h);
        let bounds = (plant, feedback);
        if t.size() == 1 {
            let one = [t.scalar(), dt.scalar(), k.scalar(), dk.scalar()];
            return self.piece_of(c, h, one, bounds);
        }
        self.piece_of(c, h, [t, dt, k, dk], bounds)
    }

    /// [`Self::piece`] from `T̃`, `dT̃/ds`, `K̃`, `dK̃/ds` at `jc` and the
    /// plant's and the feedback's `sup‖·⁽ᵏ⁾‖` on the interval.
    fn piece_of<B: Block>(
        &self,
        c: f64,
        h: f64,
        [t, dt, k, dk]: [B; 4],
        ([p0, p1, p2], [k0, k1, k2]): ([f64; 3], [f64; 3]),
    ) -> Result<Piece>
    where
        for<'a> &'a B: Mul<&'a B, Output = B> + Add<&'a B, Output = B> + Sub<&'a B, Output = B>,
    {
        let (inverse, det) = (&k * &t).plus_identity().inverse_and_determinant();
        let Some(n) = inverse else {
            return Ok(Piece {
                sigma: f64::INFINITY,
                upper: f64::INFINITY,
                det,
                q: f64::INFINITY,
            });
        };
        let n0 = n.frobenius();
        let dm = &(&dk * &t) + &(&k * &dt);
        // N' = −N M' N.
        let (closed, slope) = match self.channel {
            Channel::Plant => {
                let closed = &t * &n;
                let slope = &(&dt * &n) - &(&(&closed * &dm) * &n);
                (closed, slope)
            }
            Channel::Feedback => {
                let closed = &n * &k;
                let slope = &(&n * &dk) - &(&(&n * &dm) * &closed);
                (closed, slope)
            }
        };
        let sigma = closed.sigma_max()?;
        let (lo, hi) = ((c - h).max(0.0), c + h);
        let [f0, f1, f2] = self.lag.bounds(lo, hi);
        let (t0, t1, t2) = (
            f0 * p0,
            f1 * p0 + f0 * p1,
            f2 * p0 + 2.0 * f1 * p1 + f0 * p2,
        );
        let (m1, m2) = (k1 * t0 + k0 * t1, k2 * t0 + 2.0 * k1 * t1 + k0 * t2);
        let q = h * n0 * m1;
        if q.is_nan() || q >= 1.0 || !n0.is_finite() || det == c64::new(0.0, 0.0) {
            return Ok(Piece {
                sigma,
                upper: f64::INFINITY,
                det,
                q: f64::INFINITY,
            });
        }
        let nb = n0 / (1.0 - q);
        // ‖N‖ ≤ nb, ‖N'‖ ≤ nb²m1, ‖N''‖ ≤ nb²(m2 + 2nb·m1²), with
        // (T̃N)'' = T̃''N + 2T̃'N' + T̃N'' and (NK̃)'' = N''K̃ + 2N'K̃' + NK̃''.
        let (n1, n2) = (nb * nb * m1, nb * nb * (m2 + 2.0 * nb * m1 * m1));
        let curvature = match self.channel {
            Channel::Plant => t2 * nb + 2.0 * t1 * n1 + t0 * n2,
            Channel::Feedback => n2 * k0 + 2.0 * n1 * k1 + nb * k2,
        };
        // d/dω = j d/ds.
        let step = slope.scaled(c64::new(0.0, h));
        let upper = closed.sigma_at_the_ends(&step)? + 0.5 * h * h * curvature;
        Ok(Piece {
            sigma,
            upper,
            det,
            q,
        })
    }

    /// A frequency from which on every term's bound decays: every pole of
    /// the plant and the controller at least `ω/2` from `jω`
    /// ([`norm::clear_of`]), and above twice the lag's largest pole.
    fn settled(&self) -> f64 {
        norm::clear_of(&self.open.poles)
            .max(2.0 * self.lag.largest_pole())
            .max(norm::clear_of(self.feedback.poles()))
    }

    /// Upper limits of `‖T̃(jω)‖` and `‖K̃(jω)‖` for every `ω ≥ w ≥ settled`:
    /// there `|tᵢ| ≤ 4/ω` and `|F| ≤ 1`.
    fn beyond(&self, w: f64) -> (f64, f64) {
        (
            4.0 * self.open.plant.input_energy() / w,
            self.feedback.beyond(w, self.scale),
        )
    }

    /// The resonances of the plant, the lag and the controller.
    fn seeds(&self) -> Vec<(f64, f64)> {
        let mut all = norm::resonances_of(&self.open.poles);
        all.extend(norm::resonances_of(self.lag.poles()));
        all.extend(norm::resonances_of(self.feedback.poles()));
        all
    }

    /// The closed loop's poles in the right half plane, by the argument
    /// principle (see the module notes); an error when a pole sits on the
    /// imaginary axis or the controller has one there.
    pub fn unstable_poles(&self) -> Result<usize> {
        let open_unstable = self.open_unstable()?;
        let change = self.argument_change(self.quiet_from()?)?;
        Self::counted(open_unstable, change)
    }

    /// The closed loop's stability and, when it is stable, its certified
    /// norm to `resolution`, in one pass of intervals
    /// ([`norm::certify_counting`]): what [`Self::unstable_poles`] and
    /// [`Self::norm`] give one after the other, for a third fewer
    /// intervals. A loop whose norm's bounds do not close is counted on
    /// its own, so that an unstable loop is told unstable, not refused.
    pub(crate) fn stable_norm(
        &self,
        resolution: norm::Resolution<'_>,
        leaves: Option<&mut Vec<f64>>,
    ) -> Result<Option<Norm>> {
        let open_unstable = self.open_unstable()?;
        let mut winding = norm::Winding::new(self.quiet_from()?, self.pairs());
        match norm::certify_counting(self, resolution, Some(&mut winding), leaves) {
            Ok(n) => Ok((Self::counted(open_unstable, winding.change())? == 0).then_some(n)),
            Err(e) if self.unstable_poles()? > 0 => {
                drop(e);
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }

    /// The controller's poles in the right half plane; an error when one
    /// sits on the imaginary axis.
    fn open_unstable(&self) -> Result<usize> {
        let poles = self.feedback.poles();
        if let Some(q) = poles.iter().find(|q| q.re.abs() <= 1e-12 * q.norm()) {
            return Err(Error::numerical(
                "the loop's stability",
                format!("the controller has a pole on the imaginary axis ({q:.4e})"),
            ));
        }
        Ok(poles.iter().filter(|q| q.re > 0.0).count())
    }

    /// A frequency from which on `‖K̃T̃‖ ≤ sin(0.45π/p)`: `det M` keeps
    /// within `0.45π` of argument zero there.
    fn quiet_from(&self) -> Result<f64> {
        let quiet = (0.45 * PI / self.pairs() as f64).sin();
        norm::doubling(self.settled(), |w| {
            let (t, k) = self.beyond(w);
            k * t <= quiet
        })
    }

    /// `Z = P − Δarg/π` from the open loop's `P` and the change over
    /// `[0, ∞)`; an error when the change is not a whole number of turns.
    fn counted(open_unstable: usize, change: f64) -> Result<usize> {
        let turns = change / (2.0 * PI);
        let whole = turns.round();
        if (turns - whole).abs() > 0.25 {
            return Err(Error::numerical(
                "the loop's stability",
                format!(
                    "the argument of det(I + K̃T̃) changed by {turns:.3} turns, not a whole number"
                ),
            ));
        }
        let z = open_unstable as f64 - 2.0 * whole;
        if z < 0.0 {
            return Err(Error::numerical(
                "the loop's stability",
                format!("the argument principle counts {z} unstable poles"),
            ));
        }
        Ok(z as usize)
    }

    /// `Δarg det M(jω)` over `[0, ∞)`, interval by interval from the left.
    fn argument_change(&self, top: f64) -> Result<f64> {
        let p = self.pairs() as f64;
        let mut edges: Vec<f64> = self
            .seeds()
            .into_iter()
            .map(|r| r.0)
            .filter(|&w| w > 0.0 && w < top)
            .collect();
        let highest = edges
            .iter()
            .copied()
            .fold(None, |m: Option<f64>, w| Some(m.map_or(w, |m| m.max(w))));
        edges.extend(norm::octaves(highest, top));
        edges.push(0.0);
        edges.push(top);
        edges.sort_by(f64::total_cmp);
        edges.dedup();
        // Popped leftmost first.
        let mut stack: Vec<(f64, f64)> = edges.windows(2).rev().map(|e| (e[0], e[1])).collect();
        let (mut previous, mut change) = (c64::new(1.0, 0.0), 0.0);
        let mut pieces = 0usize;
        while let Some((a, b)) = stack.pop() {
            let (c, h) = (0.5 * (a + b), 0.5 * (b - a));
            let piece = self.piece(c, h)?;
            pieces += 1;
            if piece.q < 1.0 && p * piece.q.asin() < 0.45 * PI {
                change += (piece.det / previous).arg();
                previous = piece.det;
            } else if h <= 1e-13 * c || pieces > 5_000_000 {
                return Err(Error::numerical(
                    "the loop's stability",
                    format!(
                        "det(I + K̃T̃) vanishes near {:.6} Hz: a closed-loop pole on the \
                         imaginary axis (the loop is on the edge of stability)",
                        c / (2.0 * PI)
                    ),
                ));
            } else {
                stack.push((c, b));
                stack.push((a, c));
            }
        }
        Ok(change + (c64::new(1.0, 0.0) / previous).arg())
    }

    /// The certified H∞ norm of a stable loop.
    pub fn norm(&self) -> Result<Norm> {
        norm::certify(self)
    }
}

impl IntervalBound for LoopThrough {
    fn sigma(&self, omega: f64) -> Result<f64> {
        self.response(omega).sigma_max()
    }

    fn bound(&self, c: f64, h: f64) -> Result<(f64, f64)> {
        let piece = self.piece(c, h)?;
        Ok((piece.sigma, piece.upper))
    }

    fn bound_and_det(&self, c: f64, h: f64) -> Result<(f64, f64, Option<norm::Det>)> {
        let piece = self.piece(c, h)?;
        let det = norm::Det {
            value: piece.det,
            q: piece.q,
        };
        Ok((piece.sigma, piece.upper, Some(det)))
    }

    fn resonances(&self) -> Vec<(f64, f64)> {
        self.seeds()
    }

    /// `‖H‖ ≤ ‖T̃‖/(1 − ‖K̃‖‖T̃‖)`, `‖NK̃‖ ≤ ‖K̃‖/(1 − ‖K̃‖‖T̃‖)`.
    fn tail(&self, level: f64) -> Result<f64> {
        norm::doubling(self.settled(), |w| {
            let (t, k) = self.beyond(w);
            let size = match self.channel {
                Channel::Plant => t,
                Channel::Feedback => k,
            };
            k * t < 1.0 && size / (1.0 - k * t) <= level
        })
    }
}

/// A controller `ẋ_K = A_K x_K + B_K y`, `u = C_K x_K`, in the plant's
/// units: `u` adds to the actuator's input, `y` is the sensor signal.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Controller {
    /// The γ it was synthesized for.
    pub gamma: f64,
    #[serde(with = "crate::output::serde_mat")]
    pub a: Mat<f64>,
    #[serde(with = "crate::output::serde_mat")]
    pub b: Mat<f64>,
    #[serde(with = "crate::output::serde_mat")]
    pub c: Mat<f64>,
    /// The 2-norm condition number of `I − YX/γ²`, which the central
    /// formula inverts: it grows without bound as `γ` comes down to `γ*`,
    /// where `ρ(XY) → γ²`, and says how many digits the controller lost.
    pub conditioning: f64,
}

impl Controller {
    /// `K(jω) = C_K (jωI − A_K)⁻¹ B_K`.
    pub fn at(&self, omega: f64) -> Mat<c64> {
        norm::transfer(self.a.as_ref(), self.b.as_ref(), self.c.as_ref(), omega)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::norm::dense;
    use crate::dynamics::SensorChain;
    use crate::testing::{beam_like, rayleigh_beam, six_mode_loop};

    fn paper_lag() -> (Lag, dense::Siso) {
        let chain = SensorChain::paper();
        (
            Lag::of(&chain).unwrap(),
            dense::realization(&chain).unwrap(),
        )
    }

    /// The loop's dense realization: plant, lag states, feedback.
    fn dense_loop(
        l: &ModalLoop,
        lag: Option<&dense::Siso>,
        feedback: Feedback<'_>,
    ) -> (Mat<f64>, Mat<f64>, Mat<f64>) {
        let p = l.pairs();
        let zero = Mat::<f64>::zeros(p, p);
        let gain = match feedback {
            Feedback::Gain(g) => g,
            Feedback::Controller(_) => zero.as_ref(),
        };
        let (a, b, c) = match lag {
            Some(f) => dense::through_lag(l, gain, f),
            None => norm::first_order(l, gain),
        };
        match feedback {
            Feedback::Gain(_) => (a, b, c),
            Feedback::Controller(k) => dense::close(&a, &b, &c, k, 1.0),
        }
    }

    /// The certified loop against the dense one: the same number of
    /// unstable poles and, when stable, the reference's norm inside the
    /// certified interval, which is [`norm::TOLERANCE`] wide.
    fn agrees(
        l: &ModalLoop,
        lag: Option<(&Lag, &dense::Siso)>,
        feedback: Feedback<'_>,
        what: &str,
    ) -> usize {
        let none = Lag::none();
        let certified = LoopThrough::new(l, lag.map_or(&none, |x| x.0), feedback).unwrap();
        let (a, b, c) = dense_loop(l, lag.map(|x| x.1), feedback);
        let (unstable, rightmost) = dense::unstable(a.as_ref());
        assert!(
            rightmost.abs() > 1e-9,
            "{what}: a pole on the axis, no verdict to compare"
        );
        let counted = certified.unstable_poles().unwrap();
        assert_eq!(counted, unstable, "{what}: rightmost pole {rightmost}");
        // The count taken on the norm's intervals says the same.
        let together = certified.stable_norm(norm::Resolution::FULL, None).unwrap();
        assert_eq!(together.is_none(), unstable > 0, "{what}: {together:?}");
        if unstable == 0 {
            let (fast, reference) = (certified.norm().unwrap(), dense::reference(&a, &b, &c));
            assert!(
                fast.value <= reference.upper * (1.0 + 1e-12)
                    && reference.value <= fast.upper * (1.0 + 1e-12)
                    && fast.upper <= fast.value * (1.0 + 2.0 * norm::TOLERANCE),
                "{what}: {fast:?} vs {reference:?}"
            );
            // The Monte Carlo's coarser certificate, started from the
            // peak: the reference still inside, the interval as wide as
            // asked.
            let resolution = norm::Resolution {
                tolerance: crate::control::uncertainty::SAMPLE_RESOLUTION,
                near: Some(fast.peak_rad_s),
                start: &[],
            };
            let coarse = certified
                .stable_norm(resolution, None)
                .unwrap()
                .expect("stable");
            assert!(
                coarse.value <= reference.upper * (1.0 + 1e-12)
                    && reference.value <= coarse.upper * (1.0 + 1e-12)
                    && coarse.upper <= coarse.value * (1.0 + 2.0 * resolution.tolerance),
                "{what}: {coarse:?} vs {reference:?}"
            );
        }
        unstable
    }

    #[test]
    fn gains_through_the_lag_agree_with_the_dense_loop() {
        let (lag, siso) = paper_lag();
        let l = six_mode_loop(30.0);
        let mut unstable = 0;
        for k in [0.0, 1e-3, 0.01, 0.05, 0.2, 1.0, 5.0] {
            let g = Mat::from_fn(1, 1, |_, _| k);
            unstable += agrees(
                &l,
                Some((&lag, &siso)),
                Feedback::Gain(g.as_ref()),
                &format!("k = {k}"),
            );
        }
        assert!(unstable > 0, "the sweep reaches unstable gains");
    }

    #[test]
    fn two_pair_gains_through_the_lag_agree_with_the_dense_loop() {
        let (lag, siso) = paper_lag();
        let mut next = crate::testing::uniform(11);
        let mut unstable = 0;
        for seed in 0..6 {
            let l = beam_like(8, 2, 0.02, seed);
            let scale = 10f64.powf(-2.0 + 4.0 * (next() + 0.5));
            // Not symmetric, not definite: nothing structural to lean on.
            let g = Mat::from_fn(2, 2, |_, _| scale * next());
            unstable += agrees(
                &l,
                Some((&lag, &siso)),
                Feedback::Gain(g.as_ref()),
                &format!("seed {seed}"),
            );
        }
        let _ = unstable;
    }

    #[test]
    fn an_over_damped_cluster_through_the_lag_agrees_with_the_dense_loop() {
        let (lag, siso) = paper_lag();
        let l = rayleigh_beam(120, 1);
        for k in [0.01, 0.1, 1.0] {
            let g = Mat::from_fn(1, 1, |_, _| k);
            agrees(
                &l,
                Some((&lag, &siso)),
                Feedback::Gain(g.as_ref()),
                &format!("k = {k}"),
            );
        }
    }

    /// A two-state controller `K(s) = κ·(s + z)/((s − a)(s + b))`: with
    /// `a > 0` it is itself unstable, which the count must include.
    fn controller(kappa: f64, a: f64, b: f64, z: f64) -> Controller {
        Controller {
            gamma: 0.0,
            a: Mat::from_fn(2, 2, |i, j| match (i, j) {
                (0, 1) => 1.0,
                (1, 0) => a * b,
                (1, 1) => a - b,
                _ => 0.0,
            }),
            b: Mat::from_fn(2, 1, |i, _| if i == 1 { 1.0 } else { 0.0 }),
            c: Mat::from_fn(1, 2, |_, j| if j == 0 { kappa * z } else { kappa }),
            conditioning: 1.0,
        }
    }

    #[test]
    fn the_modal_controller_is_the_closed_form_transfer_at_every_frequency() {
        for (kappa, a, b, z) in [(-50.0, -200.0, 2000.0, 300.0), (200.0, 40.0, 3000.0, 100.0)] {
            let form = ModalController::new(&controller(kappa, a, b, z)).unwrap();
            for w in (0..=60).map(|i| 10f64.powf(i as f64 / 10.0)) {
                let s = c64::new(0.0, w);
                let want = kappa * (s + z) / ((s - a) * (s + b));
                // Rounding grows with the terms summed, not their sum.
                let terms: f64 = (form.poles.iter().zip(&form.residues))
                    .map(|(&q, r)| r[0].norm() / (s - q).norm())
                    .sum();
                let got = form.on_axis(w)[(0, 0)];
                crate::assert_close!((got - want).norm(), 0.0, eps_n = 64, scale = terms);
            }
        }
    }

    #[test]
    fn a_defective_controller_is_refused_by_its_modal_form() {
        // A Jordan block: one eigenvector for a double pole.
        let k = Controller {
            gamma: 0.0,
            a: Mat::from_fn(2, 2, |i, j| match (i, j) {
                (0, 0) | (1, 1) => -100.0,
                (0, 1) => 1.0,
                _ => 0.0,
            }),
            b: Mat::from_fn(2, 1, |i, _| if i == 1 { 1.0 } else { 0.0 }),
            c: Mat::from_fn(1, 2, |_, j| if j == 0 { 1.0 } else { 0.0 }),
            conditioning: 1.0,
        };
        let e = ModalController::new(&k).unwrap_err().to_string();
        assert!(e.contains("numerically defective"), "{e}");
    }

    #[test]
    fn dynamic_controllers_agree_with_the_dense_loop_ideal_and_through_the_lag() {
        let (lag, siso) = paper_lag();
        let l = six_mode_loop(3.0);
        let mut unstable = 0;
        for (kappa, a, b, z) in [
            (-50.0, -200.0, 2000.0, 300.0),
            (-500.0, -200.0, 2000.0, 300.0),
            (200.0, -100.0, 5000.0, 50.0),
            (-50.0, 40.0, 3000.0, 100.0),
            (-5e4, 40.0, 3000.0, 100.0),
        ] {
            let k = controller(kappa, a, b, z);
            let what = format!("K = {kappa}(s + {z})/((s − {a})(s + {b}))");
            unstable += agrees(
                &l,
                None,
                Feedback::Controller(&k),
                &format!("{what}, ideal"),
            );
            unstable += agrees(
                &l,
                Some((&lag, &siso)),
                Feedback::Controller(&k),
                &format!("{what}, lag"),
            );
        }
        assert!(unstable > 0, "the cases include unstable loops");
    }

    /// The Monte Carlo's sampled certificates (issue 40): a loop moved off
    /// the nominal one, certified from the nominal certificate's leaves
    /// with the controller's values remembered there, keeps the dense
    /// reference inside its interval as wide as asked; remembering changes
    /// not a bit of it, and the start saves evaluations.
    #[test]
    fn a_sample_started_from_the_nominal_leaves_keeps_the_reference_inside() {
        let (lag, siso) = paper_lag();
        let tolerance = crate::control::uncertainty::SAMPLE_RESOLUTION;
        let resolution = |start| norm::Resolution {
            tolerance,
            near: None,
            start,
        };
        let k = controller(-50.0, -200.0, 2000.0, 300.0);
        let nominal =
            LoopThrough::new(&six_mode_loop(3.0), &lag, Feedback::Controller(&k)).unwrap();
        let mut leaves = Vec::new();
        let first = nominal
            .stable_norm(resolution(&[]), Some(&mut leaves))
            .unwrap()
            .unwrap();
        assert!(leaves.len() > 20, "{} leaves", leaves.len());
        let remembered = nominal.remembering(&leaves);
        let memo = remembered
            .remembered
            .as_deref()
            .expect("a controller is remembered");
        let (c, h) = memo.at[memo.at.len() / 2];
        assert_eq!(memo.get(c, h), Some(&nominal.feedback_on(c, h)));
        assert!(memo.get(c, 0.5 * h).is_none() && memo.get(c + h, h).is_none());
        for moved in [0.99, 1.003, 1.02] {
            let mut l = six_mode_loop(3.0 * moved);
            for m in &mut l.modes {
                m.omega *= moved.sqrt();
                m.zeta *= moved;
            }
            let plant = OpenPlant::new(&l).unwrap();
            let cold = nominal
                .around(&plant)
                .stable_norm(resolution(&[]), None)
                .unwrap()
                .unwrap();
            let started = nominal
                .around(&plant)
                .stable_norm(resolution(&leaves), None)
                .unwrap()
                .unwrap();
            let warm = remembered
                .around(&plant)
                .stable_norm(resolution(&leaves), None)
                .unwrap()
                .unwrap();
            assert_eq!(warm, started, "moved by {moved}");
            assert!(
                started.evaluations < cold.evaluations,
                "{started:?} vs {cold:?}"
            );
            let (a, b, c) = dense_loop(&l, Some(&siso), Feedback::Controller(&k));
            let reference = dense::reference(&a, &b, &c);
            assert!(
                started.value <= reference.upper * (1.0 + 1e-12)
                    && reference.value <= started.upper * (1.0 + 1e-12)
                    && started.upper <= started.value * (1.0 + 2.0 * tolerance),
                "moved by {moved}: {started:?} vs {reference:?} (nominal {first:?})"
            );
        }
    }

    /// The one-pair loop's pieces in complex numbers (issue 40) against
    /// the same algebra on `1×1` matrices, on intervals from a resonance's
    /// flank to far above it, for a gain and an unstable controller, both
    /// channels: every value to a few roundings.
    #[test]
    fn one_pair_pieces_in_complex_numbers_are_the_matrix_pieces() {
        let (lag, _) = paper_lag();
        let l = six_mode_loop(3.0);
        let g = Mat::from_fn(1, 1, |_, _| 0.05);
        let k = controller(-50.0, 20.0, 2000.0, 300.0);
        for feedback in [Feedback::Gain(g.as_ref()), Feedback::Controller(&k)] {
            let plant = LoopThrough::new(&l, &lag, feedback).unwrap();
            for channel in [plant.clone(), plant.feedback_channel()] {
                for (c, h) in [(1.0, 0.5), (95.0, 0.01), (100.0, 3.0), (4e4, 1e3)] {
                    let s = c64::new(0.0, c);
                    let (t, dt, bp) = channel.open.on(c, h);
                    let (t, dt) = channel.behind_the_lag(s, t, dt);
                    let (k, dk, bk) = channel.feedback_on(c, h);
                    let one = [t.scalar(), dt.scalar(), k.scalar(), dk.scalar()];
                    let scalar = channel.piece_of(c, h, one, (bp, bk)).unwrap();
                    let matrix = channel.piece_of(c, h, [t, dt, k, dk], (bp, bk)).unwrap();
                    let what = format!("{c} ± {h}");
                    for (got, want) in [
                        (scalar.sigma, matrix.sigma),
                        (scalar.upper, matrix.upper),
                        (scalar.q, matrix.q),
                        (scalar.det.re, matrix.det.re),
                        (scalar.det.im, matrix.det.im),
                    ] {
                        let scale = want.abs().max(matrix.det.norm());
                        crate::assert_close!(got, want, eps_n = 8, scale = scale, "{what}");
                    }
                }
            }
        }
    }

    /// A sample's plant tabulated on its designs' shared intervals gives
    /// each design the certificate it computes alone, to the bit, and the
    /// intervals no design starts from are computed as before.
    #[test]
    fn a_tabulated_plant_gives_each_design_its_own_certificate() {
        let (lag, _) = paper_lag();
        let tolerance = crate::control::uncertainty::SAMPLE_RESOLUTION;
        let nominal = six_mode_loop(3.0);
        let gains = [0.01, 0.05].map(|k| Mat::from_fn(1, 1, |_, _| k));
        let designs: Vec<LoopThrough> = gains
            .iter()
            .map(|g| LoopThrough::new(&nominal, &lag, Feedback::Gain(g.as_ref())).unwrap())
            .collect();
        let starts: Vec<Vec<f64>> = designs
            .iter()
            .map(|d| {
                let mut leaves = Vec::new();
                let resolution = norm::Resolution {
                    tolerance,
                    near: None,
                    start: &[],
                };
                d.stable_norm(resolution, Some(&mut leaves)).unwrap();
                leaves
            })
            .collect();
        let mut shared: Vec<(f64, f64)> =
            starts.iter().flat_map(|e| intervals_between(e)).collect();
        shared.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
        shared.dedup();
        let mut moved = six_mode_loop(3.1);
        for m in &mut moved.modes {
            m.omega *= 1.002;
        }
        let alone = OpenPlant::new(&moved).unwrap();
        let tabulated = alone.clone().tabulating(shared);
        for (d, start) in designs.iter().zip(&starts) {
            let resolution = norm::Resolution {
                tolerance,
                near: None,
                start,
            };
            let by_itself = d.around(&alone).stable_norm(resolution, None).unwrap();
            let from_the_table = d.around(&tabulated).stable_norm(resolution, None).unwrap();
            assert!(by_itself.is_some());
            assert_eq!(from_the_table, by_itself);
        }
    }

    /// The reference once stopped at the pole's frequency, 4e-6 below this
    /// loop's peak 0.007 rad/s away: the peak's two crossings were a
    /// numerically double eigenvalue rounding had pushed off the axis.
    #[test]
    fn the_reference_does_not_stop_below_a_peak_beside_the_pole() {
        let l = six_mode_loop(3.0);
        let k = controller(-500.0, -200.0, 2000.0, 300.0);
        let (a, b, c) = dense::closed_loop(&l, &k);
        let reference = dense::reference(&a, &b, &c);
        let above_the_pole = dense::transfer(&a, &b, &c, 75.63356525867972)[(0, 0)].norm();
        assert!(
            reference.upper >= above_the_pole,
            "{reference:?} < {above_the_pole}"
        );
    }

    #[test]
    fn the_gain_margin_is_where_the_dense_loop_turns_unstable() {
        let (lag, siso) = paper_lag();
        let l = six_mode_loop(30.0);
        let g = Mat::from_fn(1, 1, |_, _| 0.01);
        let check = crate::control::chain::check(&l, Feedback::Gain(g.as_ref()), &lag).unwrap();
        let dense_margin = crate::control::chain::margin(true, |k| {
            let gk = Mat::from_fn(1, 1, |_, _| 0.01 * k);
            let (a, _, _) = dense::through_lag(&l, gk.as_ref(), &siso);
            Ok(dense::unstable(a.as_ref()).0 > 0)
        })
        .unwrap();
        let (got, want) = (check.gain_margin.unwrap(), dense_margin.unwrap());
        // Both bisect to 1e-4 relative.
        crate::assert_close!(got, want, rel = 2e-4, "{got} vs {want}");
    }
}
