//! Stage `modal`: natural frequencies and mass-normalised mode shapes (paper §3).
//!
//! Solves the generalised symmetric-definite eigenproblem `K x = ω² M x` of the
//! [`crate::fem`] model in one of two ways:
//!
//! * **dense**: Cholesky `M = L Lᵀ`, the symmetric eigenproblem of
//!   `L⁻¹ K L⁻ᵀ` with faer, back-substitution. All modes, O(n³); the reference.
//! * **banded**: shift-invert subspace iteration with Rayleigh–Ritz
//!   (Bathe & Wilson, *Numerical Methods in Finite Element Analysis*, §9.3),
//!   working on the band only: a banded Cholesky of `K − σM` and banded
//!   products. The lowest few modes in O(n·p·(kd + p)) for a block of `p`.
//!
//! Mode shapes are mass-normalised (`Xᵀ M X = I`, `Xᵀ K X = diag ω²`) and are
//! kept as spline coefficients too, so they, their slopes and curvatures can
//! be evaluated anywhere along the beam (the piezo forcing of §4 needs slopes).

use crate::analytic;
use crate::banded::{BandedCholesky, SymBanded, accurate_residual};
use crate::bspline::SplineValue;
use crate::error::{Error, Result};
use crate::fem::FemModel;
use crate::figure::{Axis, LineChart, Series};
use crate::table::{Table, Values};
use faer::{Mat, Side};
use serde::{Deserialize, Serialize};

/// Which eigensolver to use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Solver {
    /// Dense for small models or when most modes are wanted, banded otherwise.
    #[default]
    Auto,
    Dense,
    Banded,
}

/// The `[modal]` section of the config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModalConfig {
    /// How many of the lowest modes to keep; all of them when absent.
    #[serde(default)]
    pub modes: Option<usize>,
    #[serde(default)]
    pub solver: Solver,
    /// Modes drawn in the mode-shape figure (Figure 2-4 draws four).
    #[serde(default = "default_figure_modes")]
    pub figure_modes: usize,
}

fn default_figure_modes() -> usize {
    4
}

impl ModalConfig {
    /// Checks the counts on their own (against the model's size later).
    pub fn validate(&self) -> Result<()> {
        if self.modes == Some(0) {
            return Err(Error::invalid(
                "modal.modes",
                0,
                "at least one mode (or no key, for all of them)",
            ));
        }
        if let Some(m) = self.modes
            && self.figure_modes > m
        {
            return Err(Error::invalid(
                "modal.figure_modes",
                self.figure_modes,
                format!("at most the {m} modes computed (modal.modes)"),
            ));
        }
        Ok(())
    }
}

impl Default for ModalConfig {
    fn default() -> Self {
        ModalConfig {
            modes: None,
            solver: Solver::Auto,
            figure_modes: default_figure_modes(),
        }
    }
}

/// Above this many degrees of freedom the dense solver is refused: its
/// O(n³) time and O(n²) memory stop being reasonable.
pub const MAX_DENSE_DOFS: usize = 6000;

/// Eigenpairs of `K x = λ M x`: ascending `λ`, `M`-orthonormal vectors as columns.
#[derive(Debug, Clone)]
pub struct Eigenpairs {
    pub eigenvalues: Vec<f64>,
    pub vectors: Mat<f64>,
}

fn evd_error(what: &str, e: impl std::fmt::Debug) -> Error {
    Error::numerical(what, format!("{e:?}"))
}

/// All eigenpairs of the dense pencil `(K, M)`, `M` symmetric positive definite.
pub fn dense_eigenpairs(k: &Mat<f64>, m: &Mat<f64>) -> Result<Eigenpairs> {
    let llt = m
        .llt(Side::Lower)
        .map_err(|e| evd_error("Cholesky factorisation of the mass matrix", e))?;
    let l = llt.L();
    // C = L⁻¹ K L⁻ᵀ, by two triangular solves.
    let mut c = k.clone();
    l.solve_lower_triangular_in_place(c.as_mut());
    let mut c = c.transpose().to_owned();
    l.solve_lower_triangular_in_place(c.as_mut());
    let c = Mat::from_fn(c.nrows(), c.ncols(), |i, j| 0.5 * (c[(i, j)] + c[(j, i)]));
    let evd = c
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| evd_error("symmetric eigendecomposition", e))?;
    let mut vectors = evd.U().to_owned();
    l.transpose()
        .solve_upper_triangular_in_place(vectors.as_mut());
    let eigenvalues = evd.S().column_vector().iter().copied().collect();
    Ok(Eigenpairs {
        eigenvalues,
        vectors,
    })
}

/// Tolerance on the backward error `‖A⁻¹M x − θ x‖_M / ‖A⁻¹M‖` of a Ritz
/// pair in the shift-inverted operator, at which a mode counts as converged.
/// Eigenvalue errors go as its square.
const SUBSPACE_TOLERANCE: f64 = 1e-10;
/// The plain iteration hands over to refined solves at this backward error
/// (or when it stops improving): its own floor is about ε·cond(K − σM).
const PLAIN_TOLERANCE: f64 = 1e-8;
/// A residual that stops falling with refined solves is the rounding of the
/// Rayleigh–Ritz step itself (largest for rigid-body modes, whose shifted
/// eigenvalues are tiny against the rest of the block); below this level it
/// is accepted, since eigenvalue errors go as its square.
const STALL_TOLERANCE: f64 = 1e-9;
const SUBSPACE_MAX_ITERATIONS: usize = 200;

/// Deterministic start vectors: a fixed pseudo-random sequence (SplitMix64),
/// so results do not depend on anything but the model.
fn start_block(n: usize, p: usize) -> Mat<f64> {
    let mut state: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut next = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    Mat::from_fn(n, p, |_, _| next())
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Rescales the columns of `y` to unit `M`-norm and makes them
/// `M`-orthonormal by Cholesky QR, twice (CholeskyQR2: Yamamoto et al., 2015,
/// orthogonal to working precision for cond(Y) below about 1e7). `my = M y`
/// on entry; the same column operations are applied to it and to `b`, so
/// that `my = M y` and `A y = b` still hold after.
fn m_orthonormalise(y: &mut Mat<f64>, b: &mut Mat<f64>, my: &mut Mat<f64>) -> Result<()> {
    let p = y.ncols();
    // Unit columns first: Y = A⁻¹MX scales mode i by 1/(λᵢ − σ), a spread
    // that would otherwise count against the Cholesky QR's conditioning.
    for j in 0..p {
        let norm = dot(y.col_as_slice(j), my.col_as_slice(j)).sqrt();
        if !(norm.is_finite() && norm > 0.0) {
            return Err(Error::numerical(
                "subspace iteration",
                format!("column {j} of the iteration block has M-norm {norm:e}"),
            ));
        }
        for z in [&mut *y, &mut *b, &mut *my] {
            z.col_as_slice_mut(j).iter_mut().for_each(|v| *v /= norm);
        }
    }
    for _ in 0..2 {
        let gram = y.transpose() * &*my;
        let gram = Mat::from_fn(p, p, |i, j| 0.5 * (gram[(i, j)] + gram[(j, i)]));
        let llt = gram
            .llt(Side::Lower)
            .map_err(|_| Error::numerical("subspace iteration", "the iteration block lost rank"))?;
        // Z ← Z L⁻ᵀ, i.e. Zᵀ ← L⁻¹ Zᵀ.
        for z in [&mut *y, &mut *b, &mut *my] {
            let mut zt = z.transpose().to_owned();
            llt.L().solve_lower_triangular_in_place(zt.as_mut());
            *z = zt.transpose().to_owned();
        }
    }
    Ok(())
}

/// A banded solve of `(K − σM) y = b` polished by iterative refinement with
/// double-double residuals on the original matrices, so `y` is accurate to
/// working precision although `K − σM` is condition ~1/ε (Wilkinson; Demmel,
/// *Applied Numerical Linear Algebra*, §2.5).
struct ShiftedSolver<'a> {
    k: &'a SymBanded,
    m: &'a SymBanded,
    sigma: f64,
    factor: BandedCholesky,
}

impl ShiftedSolver<'_> {
    /// `(K − σM)⁻¹ b`; with `refine`, the first `refined` columns are
    /// polished to working precision.
    fn solve(&self, b: &Mat<f64>, refined: usize) -> Mat<f64> {
        let mut y = b.clone();
        self.factor.solve_mat_in_place(&mut y);
        let n = b.nrows();
        let mut r = vec![0.0; n];
        let shift = [(-self.sigma, self.m)];
        let terms: Vec<(f64, &SymBanded)> = std::iter::once((1.0, self.k))
            .chain(shift.into_iter().filter(|_| self.sigma != 0.0))
            .collect();
        for j in 0..refined {
            let mut previous = f64::INFINITY;
            for _ in 0..REFINEMENT_STEPS {
                accurate_residual(&terms, y.col_as_slice(j), b.col_as_slice(j), &mut r);
                self.factor.solve_in_place(&mut r);
                let yj = y.col_as_slice_mut(j);
                let (mut dmax, mut ymax) = (0.0f64, 0.0f64);
                for (yi, ri) in yj.iter_mut().zip(&r) {
                    *yi += ri;
                    dmax = dmax.max(ri.abs());
                    ymax = ymax.max(yi.abs());
                }
                // Done at the rounding of y, or once corrections stop shrinking.
                if dmax <= 2.0 * f64::EPSILON * ymax || dmax > 0.5 * previous {
                    break;
                }
                previous = dmax;
            }
        }
        y
    }
}

/// At most this many refinement steps per solve; each gains about
/// −log₁₀(ε·cond) digits, three or more on any mesh this crate accepts.
const REFINEMENT_STEPS: usize = 8;

/// The `count` lowest eigenpairs of the banded pencil `(K, M)` by
/// shift-invert subspace iteration.
///
/// Each step solves `(K − σM) Y = M X` and projects onto `Y`. The projected
/// stiffness is formed as `Yᵀ (M X)`, never as `Yᵀ K Y` (Bathe's form): for
/// smooth low modes `K Y` is a difference of large numbers. Once the plain
/// iteration has converged as far as its solves allow, it goes on with
/// refined solves ([`ShiftedSolver`]) until the residual meets the tolerance,
/// so the low modes of a fine mesh keep all their digits: the Cholesky factor
/// alone is exact only for a perturbed `K`, which moves `λ₁` by up to ε·n⁴.
///
/// `K` may be singular (free supports) if the caller says so with
/// `singular`: the shift is then moved just below zero, where no eigenvalue
/// of a positive semi-definite pencil can sit.
pub fn banded_lowest_eigenpairs(
    k: &SymBanded,
    m: &SymBanded,
    count: usize,
    singular: bool,
) -> Result<Eigenpairs> {
    let n = k.n();
    if count == 0 || count > n {
        return Err(Error::numerical(
            "subspace iteration",
            format!("asked for {count} modes of a model with {n} degrees of freedom"),
        ));
    }
    // The usual block size (Bathe): convergence of mode i goes as λᵢ/λ_{p+1}.
    let p = (2 * count).max(count + 8);
    if p >= n {
        let all = dense_eigenpairs(&k.to_dense(), &m.to_dense())?;
        return Ok(Eigenpairs {
            eigenvalues: all.eigenvalues[..count].to_vec(),
            vectors: all.vectors.subcols(0, count).to_owned(),
        });
    }
    let sigma = if singular {
        // Below the lowest flexible mode: for a beam λ₁ is of the order of
        // (diagonal ratio)·n⁻⁴, so this shift is small against it yet far
        // enough from the rigid-body modes at 0 to factor stably.
        let ratio = (0..n)
            .map(|i| k.get(i, i) / m.get(i, i))
            .fold(0.0, f64::max);
        -ratio / (n as f64).powi(4)
    } else {
        0.0
    };
    let shifted = if sigma == 0.0 {
        k.cholesky()
    } else {
        k.minus_scaled(sigma, m).cholesky()
    };
    let factor = shifted.map_err(|e| match e {
        Error::Numerical { detail, .. } => Error::numerical(
            "factorising K − σM for the subspace iteration",
            format!("{detail} (is the model restrained as its supports say?)"),
        ),
        other => other,
    })?;
    let solver = ShiftedSolver {
        k,
        m,
        sigma,
        factor,
    };
    let mut x = start_block(n, p);
    let mut mx = m.mul_mat(&x);
    let mut lambdas = vec![0.0; p];
    let mut refine = false;
    let (mut best, mut since_best) = (f64::INFINITY, 0);
    for iteration in 0..SUBSPACE_MAX_ITERATIONS {
        let mut b = mx;
        // Only the wanted modes need exact solves; the rest of the block
        // only has to keep spanning the right subspace.
        let mut y = solver.solve(&b, if refine { count } else { 0 });
        let mut my = m.mul_mat(&y);
        if iteration > 0 {
            // Backward error of the previous Ritz pairs in the inverted
            // operator: ‖y_i − θ_i x_i‖_M / ‖(K − σM)⁻¹M‖ with θ_i = 1/(λ_i − σ).
            // (Relative to θ_i instead, mode i could not get below
            // ε·λᵢ/λ₁: rounding of x_i along the lowest mode is amplified.)
            let theta_max = 1.0 / (lambdas[0] - sigma);
            let mut worst: f64 = 0.0;
            for i in 0..count {
                let theta = 1.0 / (lambdas[i] - sigma);
                let (yi, xi) = (y.col_as_slice(i), x.col_as_slice(i));
                let (myi, mxi) = (my.col_as_slice(i), b.col_as_slice(i));
                let norm2: f64 = (0..n)
                    .map(|r| (yi[r] - theta * xi[r]) * (myi[r] - theta * mxi[r]))
                    .sum();
                worst = worst.max(norm2.max(0.0).sqrt() / theta_max);
            }
            if worst < 0.5 * best {
                (best, since_best) = (worst, 0);
            } else {
                since_best += 1;
            }
            let stalled = since_best >= 2;
            let done =
                refine && (worst <= SUBSPACE_TOLERANCE || (stalled && best <= STALL_TOLERANCE));
            if done {
                return Ok(Eigenpairs {
                    eigenvalues: lambdas[..count].to_vec(),
                    vectors: x.subcols(0, count).to_owned(),
                });
            }
            if !refine && (worst <= PLAIN_TOLERANCE || stalled) {
                (refine, best, since_best) = (true, f64::INFINITY, 0);
            } else if refine && stalled {
                return Err(Error::numerical(
                    "subspace iteration",
                    format!(
                        "the residual stalled at {best:.2e}, above {STALL_TOLERANCE:e}, \
                         after {iteration} iterations"
                    ),
                ));
            }
        }
        m_orthonormalise(&mut y, &mut b, &mut my)?;
        // Yᵀ A Y, formed as Yᵀ B since A Y = B.
        let ar = y.transpose() * &b;
        let ar = Mat::from_fn(p, p, |i, j| 0.5 * (ar[(i, j)] + ar[(j, i)]));
        let evd = ar
            .self_adjoint_eigen(Side::Lower)
            .map_err(|e| evd_error("Rayleigh–Ritz eigendecomposition", e))?;
        x = &y * evd.U();
        mx = &my * evd.U();
        lambdas = evd
            .S()
            .column_vector()
            .iter()
            .map(|mu| mu + sigma)
            .collect();
    }
    Err(Error::numerical(
        "subspace iteration",
        format!(
            "no convergence to {SUBSPACE_TOLERANCE:e} in {SUBSPACE_MAX_ITERATIONS} iterations \
             for {count} modes of {n}"
        ),
    ))
}

/// Result of the `modal` stage.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModalAnalysis {
    /// Natural frequencies `ωᵢ` in rad/s, ascending. Rigid-body modes are 0.
    pub omega: Vec<f64>,
    /// Eigenvalues `ωᵢ²` as computed (may be a rounding error below 0 for
    /// rigid-body modes).
    pub eigenvalues: Vec<f64>,
    /// Mass-normalised mode shapes over the model's degrees of freedom (columns).
    #[serde(with = "crate::serde_mat")]
    pub shapes: Mat<f64>,
    /// The same shapes as spline coefficients, `T X` (columns).
    #[serde(with = "crate::serde_mat")]
    pub spline_coefficients: Mat<f64>,
    /// The solver that produced them.
    pub solver: Solver,
}

/// Runs the `modal` stage on an assembled model.
pub fn run(model: &FemModel, config: &ModalConfig) -> Result<ModalAnalysis> {
    let n = model.dofs();
    let count = config.modes.unwrap_or(n);
    if count == 0 || count > n {
        return Err(Error::invalid(
            "modal.modes",
            count,
            format!("from 1 to the model's {n} degrees of freedom"),
        ));
    }
    if config.figure_modes > count {
        return Err(Error::invalid(
            "modal.figure_modes",
            config.figure_modes,
            format!("at most the {count} modes computed (modal.modes)"),
        ));
    }
    let solver = match config.solver {
        Solver::Auto if n <= 400 || 4 * count > n => Solver::Dense,
        Solver::Auto => Solver::Banded,
        s => s,
    };
    let pairs = match solver {
        Solver::Dense => {
            if n > MAX_DENSE_DOFS {
                return Err(Error::invalid(
                    "modal.solver",
                    "\"dense\"",
                    format!(
                        "\"banded\" or \"auto\" for a model of {n} degrees of freedom \
                         (dense is limited to {MAX_DENSE_DOFS})"
                    ),
                ));
            }
            let all = dense_eigenpairs(
                &model.unit_stiffness.to_dense(),
                &model.unit_mass.to_dense(),
            )?;
            Eigenpairs {
                eigenvalues: all.eigenvalues[..count].to_vec(),
                vectors: all.vectors.subcols(0, count).to_owned(),
            }
        }
        _ => banded_lowest_eigenpairs(
            &model.unit_stiffness,
            &model.unit_mass,
            count,
            model.rigid_body_modes() > 0,
        )?,
    };
    Ok(ModalAnalysis::new(model, pairs, solver))
}

impl ModalAnalysis {
    /// Scales eigenpairs of the unit pencil `(K̂, M̂)` to physical units:
    /// `ω² = (EI/(ρA h⁴))·μ`, and `M`-normalised `x = x̂/√(ρA h)`.
    fn new(model: &FemModel, pairs: Eigenpairs, solver: Solver) -> Self {
        let scale = model.eigenvalue_scale();
        let eigenvalues: Vec<f64> = pairs.eigenvalues.iter().map(|mu| mu * scale).collect();
        let norm = model.mass_scale.sqrt().recip();
        let mut vectors = Mat::from_fn(pairs.vectors.nrows(), pairs.vectors.ncols(), |i, j| {
            pairs.vectors[(i, j)] * norm
        });
        // The supports say how many rigid-body modes there are; their
        // computed eigenvalues are rounding around 0.
        let rigid = model.rigid_body_modes();
        let omega = eigenvalues
            .iter()
            .enumerate()
            .map(|(i, &l)| if i < rigid { 0.0 } else { l.sqrt() })
            .collect();
        // A sign convention, so shapes are reproducible: positive deflection
        // at the tip, or where the tip is held, positive slope, or (clamped)
        // positive curvature there. The largest entry would not do: symmetric
        // modes of a symmetric beam have two, equal to rounding.
        let l = model.beam.config.length_m;
        let mut spline_coefficients = Mat::zeros(model.transform.splines(), vectors.ncols());
        for j in 0..vectors.ncols() {
            let mut c = model.transform.to_splines(vectors.col_as_slice(j));
            let scale = c.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let tip = model.basis.combine(&c, l);
            let sign = [tip.value, tip.slope * l, tip.curvature * l * l]
                .into_iter()
                .find(|v| v.abs() > 1e-6 * scale)
                .map_or(1.0, f64::signum);
            if sign < 0.0 {
                c.iter_mut().for_each(|v| *v = -*v);
                vectors
                    .col_as_slice_mut(j)
                    .iter_mut()
                    .for_each(|v| *v = -*v);
            }
            spline_coefficients.col_as_slice_mut(j).copy_from_slice(&c);
        }
        ModalAnalysis {
            omega,
            eigenvalues,
            shapes: vectors,
            spline_coefficients,
            solver,
        }
    }

    /// Number of modes kept.
    pub fn len(&self) -> usize {
        self.omega.len()
    }

    pub fn is_empty(&self) -> bool {
        self.omega.is_empty()
    }

    /// Natural frequencies in Hz.
    pub fn frequencies_hz(&self) -> Vec<f64> {
        self.omega
            .iter()
            .map(|w| w / (2.0 * std::f64::consts::PI))
            .collect()
    }

    /// Mass-normalised mode `mode` (0-based) at `x`: deflection, slope, curvature.
    pub fn shape_at(&self, model: &FemModel, mode: usize, x: f64) -> SplineValue {
        model
            .basis
            .combine(self.spline_coefficients.col_as_slice(mode), x)
    }

    /// Generalised mass and stiffness of mode `mode` scaled to unit peak
    /// deflection, sampled at `samples_per_element` points per element: the
    /// paper's `mᵢ` and `kᵢ = ωᵢ² mᵢ` (eq. 3.5–3.7) in physical units.
    pub fn unit_peak_modal_mass(&self, model: &FemModel, mode: usize) -> (f64, f64) {
        let l = model.beam.config.length_m;
        let samples = 16 * model.basis.elements();
        let peak = (0..=samples)
            .map(|i| {
                self.shape_at(model, mode, l * i as f64 / samples as f64)
                    .value
                    .abs()
            })
            .fold(0.0, f64::max);
        let m = 1.0 / (peak * peak);
        (m, self.omega[mode].powi(2) * m)
    }
}

/// Table I: `mode, omega_rad_s, freq_hz, analytic_rad_s` (the last empty
/// where the supports have no closed form).
pub fn frequency_table(model: &FemModel, modes: &ModalAnalysis) -> Table {
    let n = modes.len();
    let exact = analytic::natural_frequencies(&model.beam, n);
    Table::new("frequencies")
        .with("mode", None, Values::I64((1..=n as i64).collect()))
        .with(
            "omega_rad_s",
            Some("rad/s"),
            Values::F64(modes.omega.clone()),
        )
        .with("freq_hz", Some("Hz"), Values::F64(modes.frequencies_hz()))
        .with(
            "analytic_rad_s",
            Some("rad/s"),
            Values::OptF64(exact.into_iter().map(Some).collect()),
        )
}

/// Table I of the paper: the 20-element model's natural frequencies, rad/s.
pub const PAPER_TABLE_I: [f64; 21] = [
    72.736, 454.66, 1272.9, 2494.5, 4123.8, 6161.6, 8609.4, 11471.0, 14754.0, 18469.0, 22637.0,
    27289.0, 32473.0, 38249.0, 44684.0, 51806.0, 59513.0, 67410.0, 74640.0, 79898.0, 2.27e5,
];

/// Samples per element for drawing and tabulating mode shapes.
const SHAPE_SAMPLES_PER_ELEMENT: usize = 8;

/// The first `count` mode shapes sampled along the beam, each scaled to unit
/// peak deflection (the data behind Figure 2-4).
pub fn mode_shape_table(model: &FemModel, modes: &ModalAnalysis, count: usize) -> Table {
    let l = model.beam.config.length_m;
    let samples = (SHAPE_SAMPLES_PER_ELEMENT * model.basis.elements()).max(64);
    let xs: Vec<f64> = (0..=samples)
        .map(|i| l * i as f64 / samples as f64)
        .collect();
    let mut table = Table::new("mode_shapes").with("x_m", Some("m"), Values::F64(xs.clone()));
    for mode in 0..count.min(modes.len()) {
        let w: Vec<f64> = xs
            .iter()
            .map(|&x| modes.shape_at(model, mode, x).value)
            .collect();
        let peak = w.iter().fold(0.0f64, |a, v| a.max(v.abs()));
        let scale = if peak > 0.0 { 1.0 / peak } else { 1.0 };
        table = table.with(
            &format!("mode_{}", mode + 1),
            None,
            Values::F64(w.iter().map(|v| v * scale).collect()),
        );
    }
    table
}

/// Figure 2-4: the first mode shapes on one axis, from [`mode_shape_table`].
pub fn mode_shape_chart(modes: &ModalAnalysis, shapes: &Table) -> LineChart {
    let Values::F64(xs) = &shapes.columns[0].values else {
        unreachable!("mode_shape_table starts with x_m")
    };
    let hz = modes.frequencies_hz();
    let series = shapes.columns[1..]
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let Values::F64(w) = &c.values else {
                unreachable!("mode shapes are floats")
            };
            Series::line(
                &format!("mode {} ({:.1} Hz)", i + 1, hz[i]),
                xs.iter().copied().zip(w.iter().copied()).collect(),
            )
        })
        .collect();
    LineChart {
        title: format!("First {} mode shapes", shapes.columns.len() - 1),
        x_label: "x along the beam (m)".into(),
        y_label: "deflection (unit peak)".into(),
        x_axis: Axis::Linear,
        series,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fem::tests::paper_beam;
    use crate::fem::{self, Support};

    /// All modes with the dense solver, the lowest eight with the banded one.
    fn modal(
        elements: usize,
        root: Support,
        tip: Support,
        solver: Solver,
    ) -> (FemModel, ModalAnalysis) {
        let model = fem::run(&paper_beam(elements, root, tip)).unwrap();
        let cfg = ModalConfig {
            solver,
            modes: (solver == Solver::Banded).then_some(8),
            ..ModalConfig::default()
        };
        let modes = run(&model, &cfg).unwrap();
        (model, modes)
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs()
    }

    use super::PAPER_TABLE_I as TABLE_I;

    #[test]
    fn table_i_reproduced() {
        let (_, modes) = modal(20, Support::Clamped, Support::Free, Solver::Dense);
        assert_eq!(modes.len(), 21);
        for (i, (&got, &paper)) in modes.omega.iter().zip(&TABLE_I).enumerate() {
            let tol = if i < 20 { 3e-3 } else { 1.5e-2 };
            assert!(
                rel(got, paper) < tol,
                "mode {}: {got} vs paper {paper}",
                i + 1
            );
        }
        // The paper's mode 1 is 0.25 % above Euler–Bernoulli theory; ours is not.
        assert!((modes.omega[0] - 72.55).abs() < 0.01, "{}", modes.omega[0]);
    }

    /// Discretisation error of mode `i` measured against theory, and the
    /// bound `(βᵢh)⁴/1000` it must respect: cubic splines converge as h⁴
    /// with a constant near 1/1300 for every support (measured on the
    /// cantilever and the pinned beam), and a Galerkin model is never softer
    /// than the continuum, so the error is also never negative.
    fn check_against_theory(model: &FemModel, modes: &ModalAnalysis, count: usize) {
        let c = &model.beam.config;
        let exact = analytic::natural_frequencies(&model.beam, count);
        let beta_l = analytic::beta_l(c.root, c.tip, count);
        let h_over_l = 1.0 / c.elements as f64;
        for i in 0..count {
            if exact[i] == 0.0 {
                assert_eq!(modes.omega[i], 0.0);
                continue;
            }
            let err = modes.omega[i] / exact[i] - 1.0;
            let bound = (beta_l[i] * h_over_l).powi(4) / 1000.0;
            assert!(
                (-1e-12..=bound).contains(&err),
                "{:?}-{:?} mode {}: relative error {err:e}, bound {bound:e}",
                c.root,
                c.tip,
                i + 1
            );
        }
    }

    #[test]
    fn first_five_modes_match_euler_bernoulli_at_20_elements() {
        let (model, modes) = modal(20, Support::Clamped, Support::Free, Solver::Dense);
        let exact = analytic::natural_frequencies(&model.beam, 5);
        // Modes 1–4 are within 0.01 % of theory at 20 elements. Mode 5 is at
        // 0.0195 %: the h⁴ error of this basis at β₅h = 0.71, not a defect
        // (the error-rate test below pins the constant); it is within
        // 0.01 % from 24 elements on.
        let tolerance = [1e-4, 1e-4, 1e-4, 1e-4, 2e-4];
        for i in 0..5 {
            let err = rel(modes.omega[i], exact[i]);
            assert!(
                err < tolerance[i],
                "mode {}: {} vs {}",
                i + 1,
                modes.omega[i],
                exact[i]
            );
        }
        let (model, modes) = modal(24, Support::Clamped, Support::Free, Solver::Dense);
        let exact = analytic::natural_frequencies(&model.beam, 5);
        assert!((0..5).all(|i| rel(modes.omega[i], exact[i]) < 1e-4));
        check_against_theory(&model, &modes, 5);
    }

    /// Observed order of convergence of the frequency error as the mesh is
    /// halved; cubic splines (degree p = 3) converge as h^(2(p−1)) = h⁴.
    #[test]
    fn error_falls_as_h_to_the_fourth() {
        let meshes = [10, 20, 40, 80];
        let mut errors = Vec::new();
        for &ne in &meshes {
            let (model, modes) = modal(ne, Support::Clamped, Support::Free, Solver::Banded);
            let exact = analytic::natural_frequencies(&model.beam, 5);
            errors.push(
                (0..5)
                    .map(|i| rel(modes.omega[i], exact[i]))
                    .collect::<Vec<_>>(),
            );
        }
        let beta_l = analytic::beta_l(Support::Clamped, Support::Free, 5);
        let mut checked = 0;
        for (k, w) in errors.windows(2).enumerate() {
            for mode in 0..5 {
                // The rate is asymptotic: compare meshes fine enough for the
                // mode (βh ≤ 0.6), and errors above the solver's rounding.
                let beta_h = beta_l[mode] / meshes[k] as f64;
                if beta_h <= 0.6 && w[1][mode] > 1e-8 {
                    let order = (w[0][mode] / w[1][mode]).log2();
                    assert!(
                        (order - 4.0).abs() < 0.1,
                        "mode {}: order {order} ({errors:?})",
                        mode + 1
                    );
                    checked += 1;
                }
            }
        }
        assert!(
            checked >= 8,
            "only {checked} pairs above the rounding level"
        );
    }

    #[test]
    fn every_support_against_theory() {
        use Support::*;
        for root in [Clamped, Pinned, Free] {
            for tip in [Clamped, Pinned, Free] {
                // Banded: the dense solver's rounding (ε·λmax/λ₁ ≈ 1e-9 here)
                // would be comparable to the error being measured.
                let (model, modes) = modal(40, root, tip, Solver::Banded);
                check_against_theory(&model, &modes, 8);
                // Rigid-body eigenvalues are rounding: tiny against the first
                // flexible one.
                let rigid = model.rigid_body_modes();
                for i in 0..rigid {
                    assert!(
                        modes.eigenvalues[i].abs() < 1e-9 * modes.eigenvalues[rigid],
                        "{root:?}-{tip:?}"
                    );
                }
            }
        }
    }

    /// Residual and orthogonality checks, as numerical libraries test decompositions.
    ///
    /// `tolerance` bounds `‖KX − MXΩ²‖` relative to `‖K‖·‖X‖`.
    fn check_decomposition(model: &FemModel, modes: &ModalAnalysis, tolerance: f64) {
        let k = model.stiffness.to_dense();
        let m = model.mass.to_dense();
        let x = &modes.shapes;
        let omega2 = Mat::from_fn(x.ncols(), x.ncols(), |i, j| {
            if i == j { modes.eigenvalues[i] } else { 0.0 }
        });
        let residual = (&k * x - &m * x * &omega2).norm_max();
        let scale = k.norm_max() * x.norm_max();
        assert!(
            residual <= tolerance * scale,
            "residual {:e} relative",
            residual / scale
        );
        let xtmx = x.transpose() * &m * x;
        let id = Mat::<f64>::identity(x.ncols(), x.ncols());
        assert!(
            (&xtmx - &id).norm_max() < 1e-10,
            "XᵀMX - I = {:e}",
            (&xtmx - &id).norm_max()
        );
        let xtkx = x.transpose() * &k * x;
        let lmax = modes.eigenvalues.last().unwrap().abs();
        assert!((&xtkx - &omega2).norm_max() < 1e-10 * lmax);
    }

    #[test]
    fn dense_decomposition_residuals() {
        for (root, tip) in [
            (Support::Clamped, Support::Free),
            (Support::Free, Support::Free),
        ] {
            let (model, modes) = modal(30, root, tip, Solver::Dense);
            check_decomposition(&model, &modes, 1e-12);
        }
    }

    #[test]
    fn banded_agrees_with_dense() {
        use Support::*;
        for (root, tip) in [
            (Clamped, Free),
            (Free, Free),
            (Pinned, Pinned),
            (Pinned, Free),
        ] {
            let model = fem::run(&paper_beam(100, root, tip)).unwrap();
            let count = 12;
            let cfg = |solver| ModalConfig {
                modes: Some(count),
                solver,
                figure_modes: 4,
            };
            let dense = run(&model, &cfg(Solver::Dense)).unwrap();
            let banded = run(&model, &cfg(Solver::Banded)).unwrap();
            assert_eq!(banded.solver, Solver::Banded);
            // The banded solver stops at a backward error of 1e-10 relative
            // to the largest eigenvalue of (K − σM)⁻¹M, i.e. to 1/λ₁, so mode
            // i may keep a residual up to 1e-10·λᵢ/λ₁ relative to ‖K‖.
            let flexible = model.rigid_body_modes();
            let spread = banded.eigenvalues[count - 1] / banded.eigenvalues[flexible];
            check_decomposition(&model, &banded, SUBSPACE_TOLERANCE * spread);
            // The dense reference is backward stable: its eigenvalues are
            // exact for a pencil within ε·‖·‖, which moves any of them by up
            // to ε·λ_max. That, not the banded solver, bounds the agreement.
            let all = dense_eigenpairs(
                &model.unit_stiffness.to_dense(),
                &model.unit_mass.to_dense(),
            )
            .unwrap();
            let lambda_max = all.eigenvalues.last().unwrap() * model.eigenvalue_scale();
            for i in 0..count {
                let (a, b) = (banded.eigenvalues[i], dense.eigenvalues[i]);
                assert!(
                    (a - b).abs() <= f64::EPSILON * lambda_max,
                    "{root:?}-{tip:?} {i}: {a} vs {b}"
                );
                // Rigid-body modes share an eigenvalue: their vectors are
                // defined only as a subspace, so compare flexible ones.
                // Its vectors are accurate to the residual over the relative
                // gap to the neighbours (≥ 0.1 here), the residual growing
                // as λᵢ/λ₁ as above.
                if dense.omega[i] > 0.0 {
                    let diff = (banded.shapes.col(i) - dense.shapes.col(i)).norm_max();
                    let bound = 10.0 * SUBSPACE_TOLERANCE * dense.eigenvalues[i]
                        / dense.eigenvalues[flexible];
                    assert!(
                        diff < bound * dense.shapes.col(i).norm_max(),
                        "{root:?}-{tip:?} shape {i}: {diff:e}"
                    );
                }
            }
        }
    }

    #[test]
    fn banded_keeps_full_accuracy_on_a_fine_mesh() {
        // At 2000 elements the discretisation error of the low modes is far
        // below 1e-12, so what is left is the solver's own error. Without the
        // refined solves it would be ~1e-5 on mode 1 (rounding of K's Cholesky
        // factor, ε·n⁴); with them it is at the tolerance's square.
        for (root, tip) in [
            (Support::Clamped, Support::Free),
            (Support::Free, Support::Free),
        ] {
            let model = fem::run(&paper_beam(2000, root, tip)).unwrap();
            let modes = run(
                &model,
                &ModalConfig {
                    modes: Some(20),
                    solver: Solver::Auto,
                    figure_modes: 4,
                },
            )
            .unwrap();
            assert_eq!(modes.solver, Solver::Banded);
            let exact = analytic::natural_frequencies(&model.beam, 10);
            for i in model.rigid_body_modes()..10 {
                assert!(
                    rel(modes.omega[i], exact[i]) < 1e-9,
                    "{root:?}-{tip:?} mode {}: {:e}",
                    i + 1,
                    rel(modes.omega[i], exact[i])
                );
            }
            let xtmx = modes.shapes.transpose() * (model.mass.to_dense() * &modes.shapes);
            assert!((&xtmx - Mat::<f64>::identity(20, 20)).norm_max() < 1e-10);
        }
    }

    #[test]
    fn cantilever_modal_mass_is_a_quarter_of_the_beam() {
        // With shapes scaled to unit tip deflection, every cantilever mode has
        // generalised mass ρAL/4 (a classical Euler–Bernoulli result).
        // The shape error behind it falls as h⁴ too: within (βh)⁴/250
        // (measured constant about 1/360).
        let (model, modes) = modal(40, Support::Clamped, Support::Free, Solver::Dense);
        let quarter = model.beam.mass_per_length * 0.330 / 4.0;
        let beta_l = analytic::beta_l(Support::Clamped, Support::Free, 5);
        for i in 0..5 {
            let (m, k) = modes.unit_peak_modal_mass(&model, i);
            let bound = (beta_l[i] / 40.0).powi(4) / 250.0;
            assert!(rel(m, quarter) < bound, "mode {}: {m} vs {quarter}", i + 1);
            assert!(rel(k / m, modes.eigenvalues[i]) < 1e-14);
            // The tip is the peak, and it is positive by the sign convention.
            assert!(modes.shape_at(&model, i, 0.330).value > 0.0);
        }
    }

    #[test]
    fn tables_and_chart() {
        let (model, modes) = modal(20, Support::Clamped, Support::Free, Solver::Dense);
        let freq = frequency_table(&model, &modes);
        assert_eq!(freq.height(), 21);
        let names: Vec<_> = freq.columns.iter().map(|c| c.name.as_str()).collect();
        assert_eq!(names, ["mode", "omega_rad_s", "freq_hz", "analytic_rad_s"]);
        let shapes = mode_shape_table(&model, &modes, 4);
        assert_eq!(shapes.columns.len(), 5);
        // Unit peak, at the tip for a cantilever.
        for c in &shapes.columns[1..] {
            let Values::F64(w) = &c.values else { panic!() };
            assert!((w.last().unwrap() - 1.0).abs() < 1e-12, "{}", c.name);
            assert_eq!(w[0], 0.0);
        }
        let chart = mode_shape_chart(&modes, &shapes);
        assert_eq!(chart.series.len(), 4);
        assert!(
            chart.series[0].label.starts_with("mode 1 (11.5 Hz)"),
            "{}",
            chart.series[0].label
        );
    }

    #[test]
    fn results_survive_serialisation() {
        // The engine caches stage results as JSON; they must come back exact.
        let (model, modes) = modal(6, Support::Pinned, Support::Free, Solver::Dense);
        let m2: FemModel = serde_json_roundtrip(&model);
        assert_eq!(m2.unit_stiffness, model.unit_stiffness);
        assert_eq!(m2.transform, model.transform);
        let d2: ModalAnalysis = serde_json_roundtrip(&modes);
        assert_eq!(d2.omega, modes.omega);
        assert_eq!(d2.shapes, modes.shapes);
    }

    fn serde_json_roundtrip<T: Serialize + serde::de::DeserializeOwned>(v: &T) -> T {
        serde_json::from_str(&serde_json::to_string(v).unwrap()).unwrap()
    }

    #[test]
    fn bad_mode_counts_are_refused() {
        let model = fem::run(&paper_beam(20, Support::Clamped, Support::Free)).unwrap();
        for (cfg, key) in [
            (
                ModalConfig {
                    modes: Some(0),
                    ..ModalConfig::default()
                },
                "modal.modes",
            ),
            (
                ModalConfig {
                    modes: Some(22),
                    ..ModalConfig::default()
                },
                "modal.modes",
            ),
            (
                ModalConfig {
                    modes: Some(3),
                    figure_modes: 4,
                    ..ModalConfig::default()
                },
                "modal.figure_modes",
            ),
        ] {
            let err = run(&model, &cfg).unwrap_err();
            assert!(err.to_string().contains(key), "{err}");
        }
    }
}
