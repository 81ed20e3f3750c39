//! Stage `modal`: natural frequencies and mass-normalised mode shapes (paper §3).
//!
//! Solves the generalised symmetric-definite eigenproblem `K x = ω² M x` of the
//! [`crate::beam::fem`] model in one of two ways:
//!
//! * **dense**: Cholesky `M = L Lᵀ`, the symmetric eigenproblem of
//!   `L⁻¹ K L⁻ᵀ` with faer, back-substitution. All modes, O(n³); the reference.
//! * **banded**: shift-invert subspace iteration with Rayleigh–Ritz on the
//!   band only ([`crate::beam::subspace`]): the lowest modes in O(n·p·(kd + p))
//!   per step for a block of `p`.
//!
//! Mode shapes are mass-normalised (`Xᵀ M X = I`, `Xᵀ K X = diag ω²`) and are
//! kept as spline coefficients too, so they, their slopes and curvatures can
//! be evaluated anywhere along the beam (the piezo forcing of §4 needs slopes).

use crate::beam::analytic;
use crate::beam::banded::SymBanded;
use crate::beam::bspline::SplineValue;
use crate::beam::fem::FemModel;
use crate::beam::subspace;
pub use crate::beam::subspace::banded_lowest_eigenpairs;
use crate::error::{Error, Result};
use crate::output::figure::{Axis, LineChart, Series};
use crate::output::table::{Table, Values};
use faer::{Mat, Side};
use serde::{Deserialize, Serialize};

/// Which eigensolver to use.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "lowercase")]
pub enum Solver {
    /// Banded when the modes wanted are a small part of the model (a block
    /// of twice as many fits in it); dense otherwise, with the lowest modes,
    /// which dense rounding resolves worst, recomputed by the banded solver.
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

/// All eigenpairs of the dense pencil `(K, M)`, `M` symmetric positive
/// definite. Both are taken by value: `M` is dropped once factored and
/// `K` becomes the transformed matrix, so neither is alive beside the
/// eigendecomposition (at 3000 elements each is 72 MB of the stage's peak).
pub fn dense_eigenpairs(k: Mat<f64>, m: Mat<f64>) -> Result<Eigenpairs> {
    let llt = m
        .llt(Side::Lower)
        .map_err(|e| evd_error("Cholesky factorisation of the mass matrix", e))?;
    drop(m);
    let l = llt.L();
    // C = L⁻¹ K L⁻ᵀ, by two triangular solves with a transpose between
    // (K is symmetric), all in one n×n buffer: at 3000 elements each copy
    // would be 72 MB more at the stage's peak.
    let mut c = k;
    l.solve_lower_triangular_in_place(c.as_mut());
    transpose_in_place(&mut c);
    l.solve_lower_triangular_in_place(c.as_mut());
    for j in 0..c.ncols() {
        for i in j + 1..c.nrows() {
            let mean = 0.5 * (c[(i, j)] + c[(j, i)]);
            (c[(i, j)], c[(j, i)]) = (mean, mean);
        }
    }
    let evd = c
        .self_adjoint_eigen(Side::Lower)
        .map_err(|e| evd_error("symmetric eigendecomposition", e))?;
    drop(c);
    let mut vectors = evd.U().to_owned();
    let eigenvalues = evd.S().column_vector().iter().copied().collect();
    drop(evd);
    l.transpose()
        .solve_upper_triangular_in_place(vectors.as_mut());
    Ok(Eigenpairs {
        eigenvalues,
        vectors,
    })
}

/// `c ← cᵀ` for a square `c`.
fn transpose_in_place(c: &mut Mat<f64>) {
    for j in 0..c.ncols() {
        for i in j + 1..c.nrows() {
            let (a, b) = (c[(i, j)], c[(j, i)]);
            (c[(i, j)], c[(j, i)]) = (b, a);
        }
    }
}

/// Result of the `modal` stage.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ModalAnalysis {
    /// Natural frequencies `ωᵢ` in rad/s, ascending. Rigid-body modes are 0.
    pub omega: Vec<f64>,
    /// Eigenvalues `ωᵢ²` as computed (may be a rounding error below 0 for
    /// rigid-body modes).
    pub eigenvalues: Vec<f64>,
    /// Mass-normalised mode shapes over the model's degrees of freedom
    /// (columns). Their spline coefficients `T X` are not stored beside
    /// them: `T` is the identity but for a few rows at each support, so
    /// [`ModalAnalysis::spline_coefficients`] makes a mode's in `O(dofs)`,
    /// and a second `n × n` matrix in the value would double what every
    /// stage downstream reads and holds (72 MB at 3000 elements).
    #[serde(with = "crate::output::serde_mat")]
    pub shapes: Mat<f64>,
    /// The solver that produced them.
    pub solver: Solver,
    /// Of a dense solution (`auto` with most modes wanted), how many of the
    /// lowest modes came from the banded solver instead.
    #[serde(default)]
    pub polished: usize,
}

/// Runs the `modal` stage on an assembled model.
/// How many modes `modal.modes` keeps of `model`: all of them when absent.
/// The one rule for the modal stage and the bonded beam's modes, which
/// are computed beside it (not after it) from the same count.
pub fn kept(modes: Option<usize>, model: &FemModel) -> usize {
    modes.unwrap_or(model.dofs())
}

pub fn run(model: &FemModel, config: &ModalConfig) -> Result<ModalAnalysis> {
    let n = model.dofs();
    let count = kept(config.modes, model);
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
    let (k, m) = (&model.unit_stiffness, &model.unit_mass);
    let singular = model.rigid_body_modes() > 0;
    let (pairs, solver, polished) = lowest_modes(k, m, count, singular, config.solver)?;
    let mut modes = ModalAnalysis::new(model, pairs, solver);
    modes.polished = polished;
    Ok(modes)
}

/// The `count` lowest eigenpairs of the pencil `(K, M)` by `solver`, with
/// the solver `auto` resolved to and how many of a dense solution's lowest
/// modes the banded solver recomputed. One choice for every pencil of the
/// beam: the modal stage's and the beam's with its bonded pairs.
pub fn lowest_modes(
    k: &SymBanded,
    m: &SymBanded,
    count: usize,
    singular: bool,
    solver: Solver,
) -> Result<(Eigenpairs, Solver, usize)> {
    let n = k.n();
    let resolved = match solver {
        // Banded whenever its block is a small part of the space: it is as
        // accurate on the lowest modes at any mesh, and the dense solver's
        // rounding bound on mode i, ε·λmax/λᵢ, grows as n⁴ (2.8e-6 on mode
        // 1 at 400 elements).
        Solver::Auto if subspace::block_size(count) < n => Solver::Banded,
        Solver::Auto => Solver::Dense,
        s => s,
    };
    if resolved == Solver::Banded {
        return Ok((
            banded_lowest_eigenpairs(k, m, count, singular)?,
            resolved,
            0,
        ));
    }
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
    if solver == Solver::Auto {
        // Most of the modes wanted: the lowest, which dense rounding
        // resolves worst, from the banded solver.
        let (pairs, polished) = subspace::dense_polished(k, m, count, singular)?;
        return Ok((pairs, resolved, polished));
    }
    let all = dense_eigenpairs(k.to_dense(), m.to_dense())?;
    let pairs = Eigenpairs {
        eigenvalues: all.eigenvalues[..count].to_vec(),
        vectors: all.vectors.subcols(0, count).to_owned(),
    };
    Ok((pairs, resolved, 0))
}

/// What the `modal` stage reports: the frequencies and how they were solved.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ModalSummary {
    pub modes: usize,
    pub solver: Solver,
    pub polished_by_banded: usize,
    pub omega_rad_s: Vec<f64>,
    pub freq_hz: Vec<f64>,
}

impl ModalAnalysis {
    /// The frequencies and the solver's choice.
    pub fn summary(&self) -> ModalSummary {
        ModalSummary {
            modes: self.len(),
            solver: self.solver,
            polished_by_banded: self.polished,
            omega_rad_s: self.omega.clone(),
            freq_hz: self.frequencies_hz(),
        }
    }

    /// Scales eigenpairs of the unit pencil `(K̂, M̂)` to physical units:
    /// `ω² = (EI/(ρA h⁴))·μ`, and `M`-normalised `x = x̂/√(ρA h)`.
    fn new(model: &FemModel, pairs: Eigenpairs, solver: Solver) -> Self {
        let scale = model.eigenvalue_scale();
        let eigenvalues: Vec<f64> = pairs.eigenvalues.iter().map(|mu| mu * scale).collect();
        let norm = model.mass_scale.sqrt().recip();
        // In place: at every mode of a fine mesh the vectors are the
        // stage's largest allocation.
        let mut vectors = pairs.vectors;
        vectors *= faer::Scale(norm);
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
        for j in 0..vectors.ncols() {
            let c = model.transform.to_splines(vectors.col_as_slice(j));
            let scale = c.iter().fold(0.0f64, |a, v| a.max(v.abs()));
            let tip = model.basis.combine(&c, l);
            let sign = [tip.value, tip.slope * l, tip.curvature * l * l]
                .into_iter()
                .find(|v| v.abs() > 1e-6 * scale)
                .map_or(1.0, f64::signum);
            if sign < 0.0 {
                vectors
                    .col_as_slice_mut(j)
                    .iter_mut()
                    .for_each(|v| *v = -*v);
            }
        }
        ModalAnalysis {
            omega,
            eigenvalues,
            shapes: vectors,
            solver,
            polished: 0,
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

    /// Mass-normalised mode `mode` (0-based) as spline coefficients, `T x`:
    /// what [`crate::beam::bspline`]'s `combine` evaluates anywhere along
    /// the beam. `O(dofs)`; take it once for a mode sampled at many points.
    pub fn spline_coefficients(&self, model: &FemModel, mode: usize) -> Vec<f64> {
        model.transform.to_splines(self.shapes.col_as_slice(mode))
    }

    /// Mass-normalised mode `mode` (0-based) at one point `x`: deflection,
    /// slope, curvature.
    pub fn shape_at(&self, model: &FemModel, mode: usize, x: f64) -> SplineValue {
        model
            .basis
            .combine(&self.spline_coefficients(model, mode), x)
    }

    /// Generalised mass and stiffness of mode `mode` scaled to unit peak
    /// deflection, sampled at `samples_per_element` points per element: the
    /// paper's `mᵢ` and `kᵢ = ωᵢ² mᵢ` (eq. 3.5–3.7) in physical units.
    pub fn unit_peak_modal_mass(&self, model: &FemModel, mode: usize) -> (f64, f64) {
        let l = model.beam.config.length_m;
        let samples = 16 * model.basis.elements();
        let c = self.spline_coefficients(model, mode);
        let peak = (0..=samples)
            .map(|i| {
                let x = l * i as f64 / samples as f64;
                model.basis.combine(&c, x).value.abs()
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
        let c = modes.spline_coefficients(model, mode);
        let w: Vec<f64> = xs
            .iter()
            .map(|&x| model.basis.combine(&c, x).value)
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
    use crate::beam::fem::tests::paper_beam;
    use crate::beam::fem::{self, Support};
    use crate::beam::subspace::{STALL_TOLERANCE, SUBSPACE_TOLERANCE};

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
        crate::assert_close!(modes.omega[0], 72.55, abs = 0.01, "{}", modes.omega[0]);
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
        for i in 0..5 {
            crate::assert_close!(modes.omega[i], exact[i], rel = 1e-4);
        }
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
                    crate::assert_close!(
                        order,
                        4.0,
                        abs = 0.1,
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
            let all = dense_eigenpairs(model.unit_stiffness.to_dense(), model.unit_mass.to_dense())
                .unwrap();
            let lambda_max = all.eigenvalues.last().unwrap() * model.eigenvalue_scale();
            for i in 0..count {
                let (a, b) = (banded.eigenvalues[i], dense.eigenvalues[i]);
                crate::assert_close!(
                    a,
                    b,
                    abs = f64::EPSILON * lambda_max,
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
            crate::assert_close!(m, quarter, rel = bound, "mode {}", i + 1);
            crate::assert_close!(k / m, modes.eigenvalues[i], rel = 1e-14);
            // The tip is the peak, and it is positive by the sign convention.
            assert!(modes.shape_at(&model, i, 0.330).value > 0.0);
        }
    }

    /// Every downstream stage reads and decodes the modal value: at every
    /// mode it is the shapes' `n × n` matrix, once (a second copy as spline
    /// coefficients doubled it), and the spline coefficients made from it
    /// evaluate each mode where the basis does.
    #[test]
    fn the_modal_value_holds_each_shape_once() {
        let (model, modes) = modal(40, Support::Clamped, Support::Free, Solver::Dense);
        let bytes = serde_json::to_vec(&modes).unwrap();
        let n = modes.shapes.nrows() * modes.shapes.ncols();
        // One matrix as base64 of its f64: 8·4/3 bytes a value.
        let one_matrix = n * 8 * 4 / 3;
        assert!(
            bytes.len() < one_matrix + one_matrix / 4,
            "{} bytes for {n} values",
            bytes.len()
        );
        let back: ModalAnalysis = serde_json::from_slice(&bytes).unwrap();
        for (mode, x) in [(0, 0.330), (3, 0.1), (17, 0.2718)] {
            let c = back.spline_coefficients(&model, mode);
            let expected = model.transform.to_dense() * modes.shapes.col(mode);
            // A support's rows sum a few terms, in another order here.
            let rounding = 4.0 * f64::EPSILON * modes.shapes.col(mode).norm_max();
            for (i, v) in c.iter().enumerate() {
                crate::assert_close!(*v, expected[i], abs = rounding, "coefficient {i}");
            }
            let at = back.shape_at(&model, mode, x).value;
            crate::assert_close!(at, model.basis.combine(&c, x).value, abs = 0.0);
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
            crate::assert_close!(w.last().unwrap(), 1.0, abs = 1e-12, "{}", c.name);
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

    /// Every support combination, root × tip.
    fn all_supports() -> Vec<(Support, Support)> {
        use Support::*;
        let each = [Clamped, Pinned, Free];
        each.iter()
            .flat_map(|&r| each.iter().map(move |&t| (r, t)))
            .collect()
    }

    /// The smallest eigenvalue of a banded SPD matrix, from above: the
    /// Rayleigh quotient after inverse iteration (its banded Cholesky), so a
    /// bound built on it is never looser than the truth.
    fn smallest_eigenvalue(m: &crate::beam::banded::SymBanded) -> f64 {
        let factor = m.cholesky().unwrap();
        let mut x: Vec<f64> = (0..m.n()).map(|i| 1.0 + (i % 7) as f64 * 0.1).collect();
        for _ in 0..200 {
            factor.solve_in_place(&mut x);
            let norm = x.iter().map(|v| v * v).sum::<f64>().sqrt();
            x.iter_mut().for_each(|v| *v /= norm);
        }
        let mut mx = vec![0.0; m.n()];
        m.mul_vec(&x, &mut mx);
        x.iter().zip(&mx).map(|(a, b)| a * b).sum()
    }

    /// The banded solver's `count` lowest modes of one model, checked as a
    /// solver: ascending; `M`-orthonormal to ε·√n·κ(M); each pair's residual
    /// ‖Kx − λMx‖ within the solver's acceptance level relative to ‖K‖‖x‖;
    /// against Euler–Bernoulli theory for the modes the mesh resolves
    /// (βh ≤ 1: within the h⁴ bound and never below, a Galerkin model being
    /// stiffer than the beam); and against the dense reference, when given,
    /// within its own rounding bound ε·‖K‖·‖M⁻¹‖ (Golub & Van Loan, *Matrix
    /// Computations*, 4th ed., §8.7.2).
    fn check_banded(model: &FemModel, count: usize, dense: Option<&Eigenpairs>) {
        let c = &model.beam.config;
        let case = format!(
            "{:?}-{:?}, {} elements, {count} modes",
            c.root, c.tip, c.elements
        );
        let (k, m) = (&model.unit_stiffness, &model.unit_mass);
        let pairs = banded_lowest_eigenpairs(k, m, count, model.rigid_body_modes() > 0)
            .unwrap_or_else(|e| panic!("{case}: {e}"));
        let l = &pairs.eigenvalues;
        assert_eq!(l.len(), count, "{case}");
        assert!(l.windows(2).all(|w| w[0] <= w[1]), "{case}: not ascending");
        let x = &pairs.vectors;
        let (kx, mx) = (k.mul_mat(x), m.mul_mat(x));
        let gram = x.transpose() * &mx;
        let off = (&gram - Mat::<f64>::identity(count, count)).norm_max();
        let m_min = smallest_eigenvalue(m);
        let m_cond = m.norm_inf() / m_min;
        let n = k.n() as f64;
        let orthonormal = 8.0 * f64::EPSILON * n.sqrt() * m_cond;
        assert!(
            off <= orthonormal,
            "{case}: XᵀMX − I = {off:e} > {orthonormal:e}"
        );
        let scale = k.norm_inf() * x.norm_max();
        for j in 0..count {
            let r = (0..x.nrows())
                .map(|i| (kx[(i, j)] - l[j] * mx[(i, j)]).abs())
                .fold(0.0, f64::max);
            assert!(
                r <= STALL_TOLERANCE * scale,
                "{case}: mode {} residual {:e}",
                j + 1,
                r / scale
            );
        }
        let modes = ModalAnalysis::new(model, pairs.clone(), Solver::Banded);
        let exact = analytic::natural_frequencies(&model.beam, count);
        let beta_l = analytic::beta_l(c.root, c.tip, count);
        let h_over_l = 1.0 / c.elements as f64;
        for i in (0..count).filter(|&i| beta_l[i] * h_over_l <= 1.0) {
            if exact[i] == 0.0 {
                assert_eq!(modes.omega[i], 0.0, "{case}");
                continue;
            }
            let err = modes.omega[i] / exact[i] - 1.0;
            // Plus the rounding of ω and of the closed form (a few ε), which
            // is what is left at 3000 elements, where the mesh's own error
            // on mode 1 is 6e-15.
            let bound = (beta_l[i] * h_over_l).powi(4) / 1000.0 + 32.0 * f64::EPSILON;
            assert!(
                (-1e-12..=bound).contains(&err),
                "{case}: mode {} off theory by {err:e}",
                i + 1
            );
        }
        if let Some(dense) = dense {
            let reference = f64::EPSILON * k.norm_inf() / m_min;
            for i in 0..count {
                let gap = (l[i] - dense.eigenvalues[i]).abs();
                assert!(
                    gap <= reference,
                    "{case}: mode {} {gap:e} from dense (bound {reference:e})",
                    i + 1
                );
            }
        }
    }

    /// [`check_banded`] over a grid of meshes × mode counts (up to 200 and
    /// the model's size) × every support combination, with the dense
    /// reference up to `dense_up_to` degrees of freedom.
    fn check_grid(elements: &[usize], counts: &[usize], dense_up_to: usize) {
        for &e in elements {
            for (root, tip) in all_supports() {
                let model = fem::run(&paper_beam(e, root, tip)).unwrap();
                let n = model.dofs();
                let dense = (n <= dense_up_to).then(|| {
                    dense_eigenpairs(model.unit_stiffness.to_dense(), model.unit_mass.to_dense())
                        .unwrap()
                });
                let mut wanted: Vec<usize> = counts.iter().copied().filter(|&c| c <= n).collect();
                if n <= 200 {
                    wanted.push(n);
                }
                for count in wanted {
                    check_banded(&model, count, dense.as_ref());
                }
            }
        }
    }

    const GRID_COUNTS: [usize; 10] = [1, 2, 3, 5, 8, 13, 30, 60, 100, 200];

    #[test]
    fn banded_solver_grid_coarse_meshes() {
        check_grid(&[3, 4, 5, 6, 8, 13, 20, 40], &GRID_COUNTS, usize::MAX);
    }

    #[test]
    fn banded_solver_grid_medium_meshes() {
        check_grid(&[60, 120, 400], &GRID_COUNTS, usize::MAX);
    }

    #[test]
    fn banded_solver_grid_1000_elements() {
        check_grid(&[1000], &[1, 5, 30, 100, 200], usize::MAX);
    }

    #[test]
    fn banded_solver_grid_3000_elements() {
        // The documented maximum; theory only (the dense reference of 6000
        // degrees of freedom is what the banded solver exists to avoid).
        check_grid(&[3000], &[1, 30, 200], 0);
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(24))]
        #[test]
        fn banded_solver_agrees_with_dense_on_random_meshes(
            elements in 3usize..250,
            fraction in 0.0f64..1.0,
            root in 0usize..3,
            tip in 0usize..3,
        ) {
            let (root, tip) = all_supports()[3 * root + tip];
            let model = fem::run(&paper_beam(elements, root, tip)).unwrap();
            let n = model.dofs();
            let count = 1 + (fraction * (n.min(200) - 1) as f64) as usize;
            let dense = dense_eigenpairs(model.unit_stiffness.to_dense(), model.unit_mass.to_dense()).unwrap();
            check_banded(&model, count, Some(&dense));
        }
    }

    #[test]
    fn banded_solver_keeps_the_cases_that_lost_rank_or_stalled() {
        // Issue cases: "the iteration block lost rank" from 25-30 modes on,
        // and the residual stalled at 1.2e-9 at 500 elements, 20 modes.
        let cases = [
            (60, 25),
            (60, 30),
            (120, 30),
            (200, 30),
            (300, 30),
            (400, 30),
            (1000, 30),
            (2000, 30),
            (500, 20),
        ];
        for (elements, count) in cases {
            let model = fem::run(&paper_beam(elements, Support::Clamped, Support::Free)).unwrap();
            let cfg = ModalConfig {
                modes: Some(count),
                solver: Solver::Banded,
                figure_modes: 4,
            };
            let modes = run(&model, &cfg).unwrap_or_else(|e| panic!("{elements}/{count}: {e}"));
            check_against_theory(&model, &modes, count.min(10));
        }
    }

    #[test]
    fn auto_is_accurate_on_the_lowest_modes_at_every_mesh() {
        // At 399 elements `auto` used to pick the dense solver, 2.8e-6 off
        // theory on mode 1, where the mesh's own error is 4e-13.
        let model = fem::run(&paper_beam(399, Support::Clamped, Support::Free)).unwrap();
        let exact = analytic::natural_frequencies(&model.beam, 5);
        let beta_l = analytic::beta_l(Support::Clamped, Support::Free, 5);
        for modes in [Some(20), None] {
            let cfg = ModalConfig {
                modes,
                ..ModalConfig::default()
            };
            let got = run(&model, &cfg).unwrap();
            assert_eq!(
                got.solver,
                if modes.is_some() {
                    Solver::Banded
                } else {
                    Solver::Dense
                }
            );
            assert!(modes.is_some() || got.polished > 0);
            for i in 0..5 {
                let err = got.omega[i] / exact[i] - 1.0;
                let bound = (beta_l[i] / 399.0).powi(4) / 1000.0;
                assert!(
                    (0.0..=bound).contains(&err),
                    "{modes:?}: mode {} off theory by {err:e}",
                    i + 1
                );
            }
        }
    }
}
