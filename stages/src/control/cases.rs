//! The paper's Tables II and III (§8.3) as cases: the loops and the
//! computations the tables time, defined once so that `pipeline bench`
//! (medians, printed as the tables) and the criterion benchmarks
//! (`cargo bench -p stages --bench hinf`, with statistics) measure the same
//! thing. Neither the stages nor the report time anything.
//!
//! Each case is the paper's beam with the first pair of the given patches,
//! every mode of the mesh, and the Rayleigh damping [`DAMPING`] (the
//! project's stated values where no fit is at hand), in model units. Table
//! II compares the analytical bound (8.7) with the true norm at
//! [`TABLE_II_ELEMENTS`]; Table III designs for `γ` at half the open loop's
//! norm at each of [`TABLE_III_ELEMENTS`], statically (the gain and its
//! certified norm) and dynamically with the given `[dynamic]` settings.

use crate::beam::fem::BeamConfig;
use crate::beam::piezo::PiezoConfig;
use crate::control::chain::feedback::Controller;
use crate::control::dynamic::{self, DynamicConfig, DynamicDesign, Optimum, Truncation};
use crate::control::hinf::{design, hinf_bound, static_gain};
use crate::control::norm::{self, Norm};
use crate::dynamics::ModalLoop;
use crate::dynamics::RayleighDamping;
use crate::error::Result;
use faer::Mat;

/// α1 = 1.5 1/s, α2 = 2e-6 s.
pub const DAMPING: RayleighDamping = RayleighDamping {
    alpha1_per_s: 1.5,
    alpha2_s: 2.0e-6,
};

/// The mesh of Table II (the paper: 7.188 s against 0.016 s in MATLAB).
pub const TABLE_II_ELEMENTS: usize = 120;

/// The meshes of Table III.
pub const TABLE_III_ELEMENTS: [usize; 3] = [20, 60, 120];

/// Table III's design model: a fixed 20 lowest modes at every mesh, so
/// the design's cost compares across meshes (`"auto"`, the stage's
/// default, would keep a different number at each).
pub const TABLE_III_ORDER: dynamic::DesignOrder = dynamic::DesignOrder::Modes(20);

/// The `[dynamic]` settings of Table III: the defaults, at [`TABLE_III_ORDER`].
pub fn table_iii_config() -> DynamicConfig {
    DynamicConfig {
        modes: TABLE_III_ORDER,
        ..DynamicConfig::default()
    }
}

/// The paper's beam at `elements`, driven and sensed by `piezo`'s first pair.
pub fn paper_loop(elements: usize, piezo: &PiezoConfig) -> Result<ModalLoop> {
    let mut first = piezo.clone();
    first.pairs.truncate(1);
    design::nominal_loop(&BeamConfig::paper(elements), &first, &DAMPING)
}

/// Table II: the open loop's norm three ways.
pub struct NormCase {
    pub loop_: ModalLoop,
    zero: Mat<f64>,
    realization: (Mat<f64>, Mat<f64>, Mat<f64>),
}

impl NormCase {
    pub fn new(piezo: &PiezoConfig) -> Result<Self> {
        let loop_ = paper_loop(TABLE_II_ELEMENTS, piezo)?;
        let zero = loop_.no_gain();
        let realization = norm::first_order(&loop_, zero.as_ref());
        Ok(NormCase {
            loop_,
            zero,
            realization,
        })
    }

    /// The analytical bound (8.7).
    pub fn bound(&self) -> Result<f64> {
        hinf_bound(self.loop_.bound_matrix()?.as_ref())
    }

    /// The certified true norm, the fast way.
    pub fn fast_norm(&self) -> Result<Norm> {
        norm::fast_norm(&self.loop_, self.zero.as_ref())
    }

    /// The true norm by the reference (level-set) method.
    pub fn reference_norm(&self) -> Result<Norm> {
        let (a, b, c) = &self.realization;
        norm::reference_norm(a.as_ref(), b.as_ref(), c.as_ref())
    }
}

/// Table III at one mesh.
pub struct DesignCase {
    pub elements: usize,
    pub loop_: ModalLoop,
    /// The open loop's certified norm and the design's `γ`, half of it.
    pub open: f64,
    pub gamma: f64,
    /// `ρ` and `ε` in loop units.
    rho: f64,
    epsilon: f64,
    cfg: DynamicConfig,
    /// The design model and what it leaves out, for the full-model check.
    design: ModalLoop,
    pub truncation: Truncation,
}

impl DesignCase {
    pub fn new(elements: usize, piezo: &PiezoConfig, cfg: &DynamicConfig) -> Result<Self> {
        let loop_ = paper_loop(elements, piezo)?;
        let open = norm::fast_norm(&loop_, loop_.no_gain().as_ref())?.value;
        let gamma = (1.0 - dynamic::DEFAULT_REDUCTION) * open;
        let (rho, epsilon) = (cfg.rho * open, cfg.epsilon * open);
        // `"auto"` is resolved once here, untimed: the cases time one design.
        let (design, truncation) = dynamic::design_model(&loop_, cfg, [gamma, rho, epsilon, open])?;
        Ok(DesignCase {
            design,
            truncation,
            elements,
            open,
            gamma,
            rho,
            epsilon,
            cfg: cfg.clone(),
            loop_,
        })
    }

    /// The static gain (8.11)/(8.12) and its certified norm.
    pub fn static_design(&self) -> Result<(Mat<f64>, Norm)> {
        let l = &self.loop_;
        let gain = static_gain(l.damping().as_ref(), l.input.as_ref(), self.gamma)?;
        let n = norm::fast_norm(l, gain.as_ref())?;
        Ok((gain, n))
    }

    /// The central DGKF controller for `γ`, the truncation (with its
    /// certified error) included.
    pub fn dynamic_design(&self) -> Result<Controller> {
        let (design, _) = dynamic::truncate(&self.loop_, self.truncation.kept)?;
        dynamic::synthesize(&design, self.rho, self.epsilon, self.gamma)
    }

    /// The γ-iteration to `γ*` and the controller above it, the
    /// truncation included.
    pub fn gamma_iteration(&self) -> Result<Optimum> {
        let (design, _) = dynamic::truncate(&self.loop_, self.truncation.kept)?;
        let cfg = &self.cfg;
        dynamic::optimal(
            &design,
            self.rho,
            self.epsilon,
            cfg.tolerance,
            cfg.optimal_margin,
        )
    }

    /// `k` closed around the full model and certified there, its
    /// small-gain product included.
    pub fn full_model_check(&self, k: &Controller) -> Result<DynamicDesign> {
        let spillover = dynamic::spillover_product(&self.design, &self.truncation, k)?;
        dynamic::certify(&self.loop_, &self.truncation, k.clone(), spillover, None)
    }
}
