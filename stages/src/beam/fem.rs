//! Stage `fem`: the cubic B-spline Galerkin model of an Euler–Bernoulli beam
//! (paper §2, eq. 2.6–2.11).
//!
//! The mass matrix is `ρA ∫ ψᵢ ψⱼ dx` and the stiffness matrix `EI ∫ ψᵢ'' ψⱼ'' dx`
//! (eq. 2.8, after integrating by parts twice). `ψ` is the spline basis of
//! [`crate::beam::bspline`] after a boundary transformation `T` (eq. 2.10–2.11) that
//! makes every function satisfy the essential boundary conditions; natural
//! conditions (zero moment and shear at a free end, zero moment at a pin) are
//! left to the weak form, as the paper explains in §2.3.
//!
//! `T` is built the same way at both ends and for every support: the three
//! splines that do not vanish at an end are replaced by an orthonormal basis of
//! the combinations that satisfy that end's constraints (displacement for a
//! pin, displacement and slope for a clamp, nothing for a free end). At a
//! clamped root that leaves one function, proportional to the paper's
//! `ψ₁ = −2φ₁ + φ₂ − 2φ₃`.

use crate::beam::banded::SymBanded;
use crate::beam::bspline::{CubicBasis, SplineValue, local_pieces};
use crate::error::{Error, Result, plausible};
use serde::{Deserialize, Serialize};

/// How one end of the beam is supported.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Support {
    /// Displacement and slope zero.
    Clamped,
    /// Displacement zero, moment zero.
    Pinned,
    /// Moment and shear zero.
    Free,
}

impl Support {
    /// The essential (geometric) constraints this support imposes.
    fn constraints(self) -> &'static [Constraint] {
        match self {
            Support::Clamped => &[Constraint::Displacement, Constraint::Slope],
            Support::Pinned => &[Constraint::Displacement],
            Support::Free => &[],
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Support::Clamped => "clamped",
            Support::Pinned => "pinned",
            Support::Free => "free",
        }
    }
}

#[derive(Debug, Clone, Copy)]
enum Constraint {
    Displacement,
    Slope,
}

/// The `[beam]` section of the config: geometry, material, mesh and supports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeamConfig {
    /// Length `L` in metres.
    pub length_m: f64,
    /// Width `w` in metres.
    pub width_m: f64,
    /// Thickness `t` in metres.
    pub thickness_m: f64,
    /// Young's modulus `E` in pascals.
    pub youngs_modulus_pa: f64,
    /// Density `ρ` in kg/m³.
    pub density_kg_m3: f64,
    /// Number of equal elements.
    pub elements: usize,
    /// Support at `x = 0`.
    pub root: Support,
    /// Support at `x = L`.
    pub tip: Support,
}

/// The `[beam]` section as a config may hold it: the length, which every
/// stage that places a point on the beam needs, and the model's other keys,
/// which a lab's first hammer test may not know yet. The FRFs and their
/// identification run on the length alone; the model ([`BeamSection::model`])
/// names the first key it lacks.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BeamSection {
    pub length_m: f64,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub width_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thickness_m: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub youngs_modulus_pa: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density_kg_m3: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub elements: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub root: Option<Support>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tip: Option<Support>,
}

impl BeamSection {
    /// The model's config, or the first key it lacks, by name.
    pub fn model(&self) -> Result<BeamConfig> {
        fn set<T: Copy>(key: &str, what: &str, v: Option<T>) -> Result<T> {
            v.ok_or_else(|| {
                Error::invalid(
                    key,
                    "not set",
                    format!(
                        "{what}: the beam model (stage fem and every stage that needs it) \
                         cannot run without it; the hammer FRFs and their identification \
                         need only beam.length_m"
                    ),
                )
            })
        }
        Ok(BeamConfig {
            length_m: self.length_m,
            width_m: set("beam.width_m", "the beam's width, m", self.width_m)?,
            thickness_m: set("beam.thickness_m", "its thickness, m", self.thickness_m)?,
            youngs_modulus_pa: set(
                "beam.youngs_modulus_pa",
                "its Young's modulus, Pa",
                self.youngs_modulus_pa,
            )?,
            density_kg_m3: set(
                "beam.density_kg_m3",
                "its density, kg/m³",
                self.density_kg_m3,
            )?,
            elements: set("beam.elements", "the number of elements", self.elements)?,
            root: set("beam.root", "the support at x = 0", self.root)?,
            tip: set("beam.tip", "the support at x = L", self.tip)?,
        })
    }

    /// Checks every key that is set against its range, as the model would
    /// (the keys not set are checked by name when the model is built), and
    /// returns the length.
    pub fn validate(&self) -> Result<f64> {
        // The paper's beam only stands in for the keys not set, so that
        // one check covers every combination; nothing is built from it.
        let paper = BeamConfig::paper(20);
        let given = BeamConfig {
            length_m: self.length_m,
            width_m: self.width_m.unwrap_or(paper.width_m),
            thickness_m: self.thickness_m.unwrap_or(paper.thickness_m),
            youngs_modulus_pa: self.youngs_modulus_pa.unwrap_or(paper.youngs_modulus_pa),
            density_kg_m3: self.density_kg_m3.unwrap_or(paper.density_kg_m3),
            elements: self.elements.unwrap_or(paper.elements),
            root: self.root.unwrap_or(paper.root),
            tip: self.tip.unwrap_or(paper.tip),
        };
        Ok(given.validate()?.config.length_m)
    }
}

/// Largest mesh accepted. The stiffness matrix's condition number grows as
/// n⁴: near 4000 elements ε·cond(K) approaches 1e-3 and the lowest modes can
/// no longer be resolved in double precision, even with refined solves (the
/// banded solver then refuses rather than answer). Nothing the lab measures
/// needs more than a few hundred elements.
pub const MAX_ELEMENTS: usize = 3000;

/// A validated beam: the config plus the section properties derived from it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Beam {
    pub config: BeamConfig,
    /// Bending stiffness `EI = E·w·t³/12`, N·m².
    pub bending_stiffness: f64,
    /// Mass per unit length `ρA = ρ·w·t`, kg/m.
    pub mass_per_length: f64,
}

impl BeamConfig {
    /// The paper's aluminium cantilever (§2.5) with `elements` elements:
    /// L = 0.330 m, w = 0.0508 m, t = 1.5494 mm, E = 68.9 GPa, ρ = 2730 kg/m³.
    pub fn paper(elements: usize) -> Self {
        BeamConfig {
            length_m: 0.330,
            width_m: 0.0508,
            thickness_m: 0.0015494,
            youngs_modulus_pa: 6.89e10,
            density_kg_m3: 2730.0,
            elements,
            root: Support::Clamped,
            tip: Support::Free,
        }
    }

    /// Checks every parameter and derives `EI` and `ρA`.
    pub fn validate(&self) -> Result<Beam> {
        // Ranges wide enough for any lab beam (a 1 mm MEMS cantilever to a
        // 100 m mast; elastomers to diamond; aerogel to osmium), narrow
        // enough to catch a slipped exponent.
        plausible("beam.length_m", self.length_m, 1e-3, 100.0, "m")?;
        let w = plausible("beam.width_m", self.width_m, 1e-5, 10.0, "m")?;
        let t = plausible("beam.thickness_m", self.thickness_m, 1e-6, 1.0, "m")?;
        let e = plausible(
            "beam.youngs_modulus_pa",
            self.youngs_modulus_pa,
            1e5,
            2e12,
            "Pa",
        )?;
        let rho = plausible("beam.density_kg_m3", self.density_kg_m3, 1.0, 25e3, "kg/m³")?;
        if !(3..=MAX_ELEMENTS).contains(&self.elements) {
            return Err(Error::invalid(
                "beam.elements",
                self.elements,
                format!(
                    "an integer from 3 (each end's boundary transformation needs \
                     three splines of its own) to {MAX_ELEMENTS} (beyond, double \
                     precision cannot resolve the lowest modes)"
                ),
            ));
        }
        Ok(Beam {
            config: self.clone(),
            bending_stiffness: e * w * t.powi(3) / 12.0,
            mass_per_length: rho * w * t,
        })
    }
}

/// The boundary transformation `T` of eq. 2.10: spline coefficients `c = T q`
/// from the model's degrees of freedom `q`.
///
/// Degrees of freedom are ordered along the beam: the root's admissible
/// combinations of splines 0–2, then splines 3 to N−4 unchanged, then the tip's
/// combinations of splines N−3 to N−1.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoundaryTransform {
    splines: usize,
    root: Vec<[i64; 3]>,
    tip: Vec<[i64; 3]>,
}

fn gcd(a: i64, b: i64) -> i64 {
    if b == 0 { a.abs() } else { gcd(b, a % b) }
}

fn lcm(a: i64, b: i64) -> i64 {
    a / gcd(a, b) * b
}

/// Integer basis of the combinations `c` of three end splines with
/// `rows · c = 0`, by fraction-free Gauss–Jordan elimination.
///
/// The constraint rows are small integers (spline values 1, 4, 1 and slopes
/// times `h` of −3, 0, 3), so the basis is exact and `T` has integer entries:
/// `Tᵀ K T` then adds no rounding to the stiffness (see [`spline_integrals`]).
/// A free column `f` gives the vector with `c_f > 0` as small as possible.
fn admissible_combinations(rows: &[[i64; 3]]) -> Vec<[i64; 3]> {
    let mut a: Vec<[i64; 3]> = rows.to_vec();
    let mut pivots: Vec<(usize, usize)> = Vec::new(); // (row, column)
    let mut r = 0;
    for c in 0..3 {
        let Some(p) = (r..a.len()).find(|&i| a[i][c] != 0) else {
            continue;
        };
        a.swap(r, p);
        for i in 0..a.len() {
            if i != r && a[i][c] != 0 {
                let (f, g) = (a[r][c], a[i][c]);
                let row: [i64; 3] = std::array::from_fn(|k| f * a[i][k] - g * a[r][k]);
                let d = row.iter().fold(0, |d, &v| gcd(d, v)).max(1);
                a[i] = row.map(|v| v / d);
            }
        }
        pivots.push((r, c));
        r += 1;
    }
    (0..3)
        .filter(|c| pivots.iter().all(|&(_, pc)| pc != *c))
        .map(|f| {
            let scale = pivots
                .iter()
                .fold(1, |l, &(pr, pc)| lcm(l, a[pr][pc].abs()));
            let mut v = [0i64; 3];
            v[f] = scale;
            for &(pr, pc) in &pivots {
                v[pc] = -a[pr][f] * scale / a[pr][pc];
            }
            let d = v.iter().fold(0, |d, &x| gcd(d, x));
            v.map(|x| x / d)
        })
        .collect()
}

/// Constraint rows at one end, in integers: each constraint evaluated on the
/// three splines that are non-zero there (slopes times `h`).
fn end_rows(support: Support, values: [[f64; 3]; 3]) -> Vec<[i64; 3]> {
    let exact = |v: f64| {
        debug_assert_eq!(v, v.round());
        v.round() as i64
    };
    support
        .constraints()
        .iter()
        .map(|c| match c {
            Constraint::Displacement => values.map(|s| exact(s[0])),
            Constraint::Slope => values.map(|s| exact(s[1])),
        })
        .collect()
}

impl BoundaryTransform {
    /// `T` for the given supports on `basis`.
    pub fn new(basis: &CubicBasis, root: Support, tip: Support) -> Self {
        let n = basis.len();
        // Values and u-derivatives of the end splines, in element coordinates.
        let (at_root, at_tip) = {
            let (r, t) = (local_pieces(0.0), local_pieces(1.0));
            ([r[0], r[1], r[2]], [t[1], t[2], t[3]])
        };
        BoundaryTransform {
            splines: n,
            root: admissible_combinations(&end_rows(root, at_root)),
            tip: admissible_combinations(&end_rows(tip, at_tip)),
        }
    }

    /// Number of degrees of freedom (columns of `T`).
    pub fn dofs(&self) -> usize {
        self.root.len() + (self.splines - 6) + self.tip.len()
    }

    /// Number of splines (rows of `T`).
    pub fn splines(&self) -> usize {
        self.splines
    }

    /// Column `q` of `T` as `(spline, coefficient)` pairs.
    pub fn column(&self, q: usize) -> Vec<(usize, f64)> {
        let (r, mid) = (self.root.len(), self.splines - 6);
        if q < r {
            self.root[q].iter().map(|&c| c as f64).enumerate().collect()
        } else if q < r + mid {
            vec![(q - r + 3, 1.0)]
        } else {
            let base = self.splines - 3;
            self.tip[q - r - mid]
                .iter()
                .enumerate()
                .map(|(i, &c)| (base + i, c as f64))
                .collect()
        }
    }

    /// Spline coefficients `T q` for degrees of freedom `q`.
    pub fn to_splines(&self, q: &[f64]) -> Vec<f64> {
        assert_eq!(q.len(), self.dofs());
        let mut c = vec![0.0; self.splines];
        for (j, &qj) in q.iter().enumerate() {
            for (i, t) in self.column(j) {
                c[i] += t * qj;
            }
        }
        c
    }

    /// `T` as a dense matrix, rows = splines.
    pub fn to_dense(&self) -> faer::Mat<f64> {
        let mut t = faer::Mat::zeros(self.splines, self.dofs());
        for j in 0..self.dofs() {
            for (i, v) in self.column(j) {
                t[(i, j)] = v;
            }
        }
        t
    }

    /// `Tᵀ A T` for a symmetric banded `A` over the splines, banded again.
    /// `Tᵀ A T`: a banded matrix over the splines reduced to the degrees of
    /// freedom.
    pub fn reduce(&self, a: &SymBanded) -> SymBanded {
        let n = self.dofs();
        let cols: Vec<_> = (0..n).map(|q| self.column(q)).collect();
        // A combination spans at most three splines, so entries cannot reach
        // further than the spline band plus two.
        let reach = a.kd() + 2;
        let mut entries = Vec::new();
        let mut kd = 0;
        for i in 0..n {
            for j in i.saturating_sub(reach)..=i {
                let mut v = 0.0;
                for &(si, ti) in &cols[i] {
                    for &(sj, tj) in &cols[j] {
                        v += ti * tj * a.get(si, sj);
                    }
                }
                if v != 0.0 {
                    kd = kd.max(i - j);
                    entries.push((i, j, v));
                }
            }
        }
        let mut out = SymBanded::zeros(n, kd);
        entries.into_iter().for_each(|(i, j, v)| out.add(i, j, v));
        out
    }
}

/// Gauss–Legendre nodes and weights on `[0, 1]`: four points integrate
/// polynomials up to degree 7 exactly, and the mass integrand `φᵢφⱼ` has degree 6.
const GAUSS_4: [(f64, f64); 4] = [
    (0.069_431_844_202_973_71, 0.173_927_422_568_726_93),
    (0.330_009_478_207_571_87, 0.326_072_577_431_273_07),
    (0.669_990_521_792_428_1, 0.326_072_577_431_273_07),
    (0.930_568_155_797_026_3, 0.173_927_422_568_726_93),
];

/// Simpson's rule on `[0, 1]` as `(node, weight·6)`: exact up to degree 3,
/// and the curvature products `φᵢ''φⱼ''` have degree 2.
const SIMPSON_TIMES_6: [(f64, f64); 3] = [(0.0, 1.0), (0.5, 4.0), (1.0, 1.0)];

/// The assembled model over the degrees of freedom.
///
/// `M = mass_scale · M̂` and `K = stiffness_scale · K̂`, with `M̂ = Tᵀ[∫φᵢφⱼ du]T`
/// and `K̂ = Tᵀ[∫φᵢ''φⱼ'' du]T` in the element coordinate `u`. `K̂` is exactly
/// an integer matrix (see [`spline_integrals`]); eigensolvers work on
/// `(K̂, M̂)` so that no rounding spoils the low modes of a fine mesh.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct FemModel {
    pub beam: Beam,
    pub basis: CubicBasis,
    pub transform: BoundaryTransform,
    /// `M`, kg per unit of the spline coefficients squared.
    pub mass: SymBanded,
    /// `K`, N/m in the same units.
    pub stiffness: SymBanded,
    /// `M̂`, dimensionless.
    pub unit_mass: SymBanded,
    /// `K̂`, exact integers.
    pub unit_stiffness: SymBanded,
    /// `ρA·h`, kg.
    pub mass_scale: f64,
    /// `EI/h³`, N/m.
    pub stiffness_scale: f64,
}

/// What the `fem` stage reports of the assembled model.
#[derive(Debug, Clone, PartialEq, Serialize, schemars::JsonSchema)]
pub struct ModelSummary {
    pub elements: usize,
    pub splines: usize,
    pub dofs: usize,
    pub half_bandwidth: usize,
    pub rigid_body_modes: usize,
    pub bending_stiffness_n_m2: f64,
    pub mass_per_length_kg_m: f64,
    pub mass_kg: f64,
}

impl FemModel {
    /// The model's sizes and the beam's section properties.
    pub fn summary(&self) -> ModelSummary {
        ModelSummary {
            elements: self.basis.elements(),
            splines: self.transform.splines(),
            dofs: self.dofs(),
            half_bandwidth: self.stiffness.used_half_bandwidth(),
            rigid_body_modes: self.rigid_body_modes(),
            bending_stiffness_n_m2: self.beam.bending_stiffness,
            mass_per_length_kg_m: self.beam.mass_per_length,
            mass_kg: self.beam.mass_per_length * self.beam.config.length_m,
        }
    }

    /// Number of degrees of freedom.
    pub fn dofs(&self) -> usize {
        self.transform.dofs()
    }

    /// `ω² = eigenvalue_scale · μ` for an eigenvalue `μ` of `(K̂, M̂)`.
    pub fn eigenvalue_scale(&self) -> f64 {
        self.stiffness_scale / self.mass_scale
    }

    /// How many rigid-body modes the supports admit: a beam has two
    /// (translation and rotation), and each essential constraint removes one.
    pub fn rigid_body_modes(&self) -> usize {
        let c = &self.beam.config;
        2usize.saturating_sub(c.root.constraints().len() + c.tip.constraints().len())
    }

    /// Each degree of freedom's deflection, slope and curvature at `x`: the
    /// row that turns `q` into the field at that point (`Tᵀ φ(x)`).
    pub fn dof_values(&self, x: f64) -> Vec<SplineValue> {
        (0..self.dofs())
            .map(|q| {
                let mut v = SplineValue {
                    value: 0.0,
                    slope: 0.0,
                    curvature: 0.0,
                };
                for (s, w) in self.transform.column(q) {
                    let p = self.basis.eval(s, x);
                    v.value += w * p.value;
                    v.slope += w * p.slope;
                    v.curvature += w * p.curvature;
                }
                v
            })
            .collect()
    }

    /// Each column of `shapes` (a field over the degrees of freedom)'s
    /// deflection at `x`: the mode shapes' values a point force or a point
    /// sensor there sees.
    pub fn field_at(&self, shapes: faer::MatRef<'_, f64>, x: f64) -> Vec<f64> {
        let row = self.dof_values(x);
        (0..shapes.ncols())
            .map(|i| (0..row.len()).map(|q| row[q].value * shapes[(q, i)]).sum())
            .collect()
    }

    /// Deflection (and its derivatives) at `x` of the displacement field with
    /// degrees of freedom `q`.
    pub fn deflection(&self, q: &[f64], x: f64) -> SplineValue {
        self.basis.combine(&self.transform.to_splines(q), x)
    }
}

/// The element integrals `[∫φₐφ_b du]` and `[∫φₐ''φ_b'' du]` (`u`-derivatives)
/// of the four splines active on an element.
///
/// The mass integrals use four-point Gauss–Legendre quadrature. The stiffness
/// integrals use Simpson's rule, equally exact for their degree but with
/// nodes where the curvatures are integers, so the result is the exact
/// integer matrix `[[12, −18, 0, 6], [−18, 36, −18, 0], …]`: its rows sum to
/// exactly zero, and the assembled `K̂` annihilates constants exactly. A
/// rounded `K̂` would perturb the lowest eigenvalue of an `n`-element beam by
/// up to ε·n⁴ relative, 1e-4 at 2000 elements.
pub fn element_integrals() -> ([[f64; 4]; 4], [[f64; 4]; 4]) {
    let ke6 = products(&SIMPSON_TIMES_6, 2);
    (products(&GAUSS_4, 0), ke6.map(|row| row.map(|v| v / 6.0)))
}

/// `Σ_g w_g·φₐ⁽ᵈ⁾(u_g)·φ_b⁽ᵈ⁾(u_g)` over a quadrature rule, for derivative
/// order `d` (0 values, 2 curvatures) of the four active splines.
fn products(rule: &[(f64, f64)], d: usize) -> [[f64; 4]; 4] {
    let mut out = [[0.0; 4]; 4];
    for &(u, w) in rule {
        let p = local_pieces(u);
        for a in 0..4 {
            for b in 0..4 {
                out[a][b] += w * p[a][d] * p[b][d];
            }
        }
    }
    out
}

/// Assembles `[∫ φᵢ φⱼ du]` and `[∫ φᵢ'' φⱼ'' du]` over all splines
/// (half-bandwidth 3), in the element coordinate `u`.
pub fn spline_integrals(basis: &CubicBasis) -> (SymBanded, SymBanded) {
    let n = basis.len();
    let mut mass = SymBanded::zeros(n, 3);
    let mut stiff = SymBanded::zeros(n, 3);
    // Every element sees the same local integrals on a uniform mesh.
    let (me, ke) = element_integrals();
    for e in 0..basis.elements() {
        for a in 0..4 {
            for b in 0..=a {
                mass.add(e + a, e + b, me[a][b]);
                stiff.add(e + a, e + b, ke[a][b]);
            }
        }
    }
    (mass, stiff)
}

/// `[∫ φᵢ φⱼ dx]` and `[∫ φᵢ'' φⱼ'' dx]` over the splines, on `[from, to]`
/// only (physical units: m and 1/m³). A span need not fall on nodes: each
/// element it overlaps is integrated over the overlap, with four-point
/// Gauss–Legendre, exact for both integrands. This is how a bonded patch's
/// extra mass and bending stiffness enter a model.
pub fn span_integrals(basis: &CubicBasis, from: f64, to: f64) -> (SymBanded, SymBanded) {
    let n = basis.len();
    let h = basis.element_length();
    let mut mass = SymBanded::zeros(n, 3);
    let mut stiff = SymBanded::zeros(n, 3);
    for e in 0..basis.elements() {
        let (a, b) = ((e as f64 * h).max(from), ((e + 1) as f64 * h).min(to));
        if b <= a {
            continue;
        }
        let (ua, ub) = (a / h - e as f64, b / h - e as f64);
        for &(g, w) in &GAUSS_4 {
            let p = local_pieces(ua + (ub - ua) * g);
            let dx = w * (b - a);
            for i in 0..4 {
                for j in 0..=i {
                    mass.add(e + i, e + j, dx * p[i][0] * p[j][0]);
                    stiff.add(e + i, e + j, dx * p[i][2] * p[j][2] / h.powi(4));
                }
            }
        }
    }
    (mass, stiff)
}

/// Runs the `fem` stage: validates the beam and assembles `M` and `K`.
pub fn run(config: &BeamConfig) -> Result<FemModel> {
    let beam = config.validate()?;
    let basis = CubicBasis::new(config.length_m, config.elements);
    let transform = BoundaryTransform::new(&basis, config.root, config.tip);
    let (phi_phi, curv_curv) = spline_integrals(&basis);
    let unit_mass = transform.reduce(&phi_phi);
    let unit_stiffness = transform.reduce(&curv_curv);
    let h = basis.element_length();
    let mass_scale = beam.mass_per_length * h;
    let stiffness_scale = beam.bending_stiffness / (h * h * h);
    Ok(FemModel {
        mass: unit_mass.scaled(mass_scale),
        stiffness: unit_stiffness.scaled(stiffness_scale),
        beam,
        basis,
        transform,
        unit_mass,
        unit_stiffness,
        mass_scale,
        stiffness_scale,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use faer::Mat;

    #[test]
    fn a_section_with_only_the_length_is_checked_key_by_key() {
        let rough: BeamSection = toml::from_str("length_m = 0.35").unwrap();
        assert_eq!(rough.validate().unwrap(), 0.35);
        let e = rough.model().unwrap_err().to_string();
        assert!(e.contains("beam.width_m") && e.contains("not set"), "{e}");
        // A key that is set is held to its range, with the others unset.
        let careless: BeamSection = toml::from_str("length_m = 0.35\nwidth_m = -0.02").unwrap();
        let e = careless.validate().unwrap_err().to_string();
        assert!(e.contains("beam.width_m") && e.contains("-0.02"), "{e}");
        // Whole, it is the model's own config.
        let paper = BeamConfig::paper(20);
        let whole: BeamSection = toml::from_str(&toml::to_string(&paper).unwrap()).unwrap();
        assert_eq!(whole.model().unwrap(), paper);
    }

    /// The paper's beam (§2.5) on other supports.
    pub(crate) fn paper_beam(elements: usize, root: Support, tip: Support) -> BeamConfig {
        BeamConfig {
            root,
            tip,
            ..BeamConfig::paper(elements)
        }
    }

    /// Gauss–Legendre rule with `k` points on [-1, 1], nodes by Newton's method
    /// on the Legendre polynomial: independent of the hard-coded table.
    fn gauss_legendre(k: usize) -> Vec<(f64, f64)> {
        (0..k)
            .map(|i| {
                let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (k as f64 + 0.5)).cos();
                let mut dp = 0.0;
                for _ in 0..100 {
                    let (mut p0, mut p1) = (1.0, x);
                    for n in 2..=k {
                        let p2 = ((2 * n - 1) as f64 * x * p1 - (n - 1) as f64 * p0) / n as f64;
                        p0 = p1;
                        p1 = p2;
                    }
                    dp = k as f64 * (x * p1 - p0) / (x * x - 1.0);
                    let dx = p1 / dp;
                    x -= dx;
                    if dx.abs() < 1e-16 {
                        break;
                    }
                }
                (x, 2.0 / ((1.0 - x * x) * dp * dp))
            })
            .collect()
    }

    /// Dense reference: each entry `∫ ψᵢ ψⱼ` and `∫ ψᵢ'' ψⱼ''` integrated
    /// separately (no symmetry assumed) with a 6-point rule over every element.
    fn dense_reference(model: &FemModel) -> (Mat<f64>, Mat<f64>) {
        let n = model.dofs();
        let basis = &model.basis;
        let h = basis.element_length();
        let rule = gauss_legendre(6);
        let psi = |q: usize, x: f64| {
            let mut unit = vec![0.0; n];
            unit[q] = 1.0;
            model.deflection(&unit, x)
        };
        let mut m = Mat::<f64>::zeros(n, n);
        let mut k = Mat::<f64>::zeros(n, n);
        for e in 0..basis.elements() {
            for &(xi, w) in &rule {
                let x = h * (e as f64 + 0.5 * (1.0 + xi));
                let vals: Vec<_> = (0..n).map(|q| psi(q, x)).collect();
                for i in 0..n {
                    for j in 0..n {
                        m[(i, j)] += 0.5 * h * w * vals[i].value * vals[j].value;
                        k[(i, j)] += 0.5 * h * w * vals[i].curvature * vals[j].curvature;
                    }
                }
            }
        }
        (
            m * model.beam.mass_per_length,
            k * model.beam.bending_stiffness,
        )
    }

    const SUPPORTS: [Support; 3] = [Support::Clamped, Support::Pinned, Support::Free];

    #[test]
    fn assembly_matches_independent_quadrature_and_is_symmetric() {
        for root in SUPPORTS {
            for tip in SUPPORTS {
                let model = run(&paper_beam(6, root, tip)).unwrap();
                let (m_ref, k_ref) = dense_reference(&model);
                let (m, k) = (model.mass.to_dense(), model.stiffness.to_dense());
                let dm = (&m - &m_ref).norm_max() / m_ref.norm_max();
                let dk = (&k - &k_ref).norm_max() / k_ref.norm_max();
                assert!(dm < 1e-13 && dk < 1e-13, "{root:?}-{tip:?}: {dm:e} {dk:e}");
                // The reference did not assume symmetry.
                let asym_m = (&m_ref - m_ref.transpose()).norm_max() / m_ref.norm_max();
                let asym_k = (&k_ref - k_ref.transpose()).norm_max() / k_ref.norm_max();
                assert!(asym_m < 1e-14 && asym_k < 1e-14);
            }
        }
    }

    #[test]
    fn clamped_root_reproduces_the_papers_psi_1() {
        let basis = CubicBasis::new(1.0, 10);
        let t = BoundaryTransform::new(&basis, Support::Clamped, Support::Free);
        let c: Vec<f64> = t.column(0).into_iter().map(|(_, v)| v).collect();
        // ψ₁ ∝ −2φ₁ + φ₂ − 2φ₃ (eq. 2.10)
        let s = c[1];
        let want = [-2.0, 1.0, -2.0];
        for i in 0..3 {
            crate::assert_close!(c[i] / s, want[i], abs = 1e-14, "{c:?}");
        }
        assert_eq!(t.dofs(), basis.len() - 2);
        // A free tip keeps all three tip splines.
        let last: Vec<_> = (t.dofs() - 3..t.dofs()).map(|q| t.column(q)).collect();
        assert_eq!(last.iter().map(|c| c.len()).sum::<usize>(), 9);
    }

    #[test]
    fn every_basis_function_satisfies_its_end_conditions() {
        for root in SUPPORTS {
            for tip in SUPPORTS {
                let model = run(&paper_beam(5, root, tip)).unwrap();
                for q in 0..model.dofs() {
                    let mut unit = vec![0.0; model.dofs()];
                    unit[q] = 1.0;
                    for (support, x) in [(root, 0.0), (tip, 0.330)] {
                        let d = model.deflection(&unit, x);
                        let h = model.basis.element_length();
                        if support != Support::Free {
                            crate::assert_close!(
                                d.value,
                                0.0,
                                abs = 1e-14,
                                "{support:?} q={q}: {d:?}"
                            );
                        }
                        if support == Support::Clamped {
                            assert!(d.slope.abs() * h < 1e-14, "{support:?} q={q}: {d:?}");
                        }
                    }
                }
                let removed = |s: Support| match s {
                    Support::Clamped => 2,
                    Support::Pinned => 1,
                    Support::Free => 0,
                };
                assert_eq!(model.dofs(), 5 + 3 - removed(root) - removed(tip));
            }
        }
    }

    #[test]
    fn bandwidth_and_positive_definiteness() {
        for root in SUPPORTS {
            for tip in SUPPORTS {
                let model = run(&paper_beam(12, root, tip)).unwrap();
                assert_eq!(model.mass.used_half_bandwidth(), model.mass.kd());
                assert!(model.mass.kd() <= 4, "{root:?}-{tip:?}");
                assert!(model.mass.cholesky().is_ok());
                // The stiffness is definite exactly when no rigid-body motion
                // is admissible; otherwise the motions are exactly its kernel.
                let rigid = match (root, tip) {
                    (Support::Free, Support::Free) => 2,
                    (Support::Free, Support::Pinned) | (Support::Pinned, Support::Free) => 1,
                    _ => 0,
                };
                assert_eq!(model.rigid_body_modes(), rigid, "{root:?}-{tip:?}");
                if rigid == 0 {
                    assert!(model.unit_stiffness.cholesky().is_ok(), "{root:?}-{tip:?}");
                }
            }
        }
        // Free–free: translation (all coefficients 1) and rotation
        // (coefficient k at spline k) are annihilated exactly.
        let ff = run(&paper_beam(12, Support::Free, Support::Free)).unwrap();
        let n = ff.dofs();
        let mut y = vec![0.0; n];
        for q in [vec![1.0; n], (0..n).map(|k| k as f64).collect()] {
            ff.unit_stiffness.mul_vec(&q, &mut y);
            assert!(y.iter().all(|&v| v == 0.0), "{y:?}");
        }
        // Pinned–free: rotation about the pin. The root's second combination
        // is −φ₀ + φ₂, the pinned-end rotation, so q = (0, 1, 2, 3, …).
        let pf = run(&paper_beam(12, Support::Pinned, Support::Free)).unwrap();
        let q: Vec<f64> = (0..pf.dofs()).map(|k| k as f64).collect();
        let mut y = vec![0.0; pf.dofs()];
        pf.unit_stiffness.mul_vec(&q, &mut y);
        assert!(y.iter().all(|&v| v == 0.0), "{y:?}");
        // The cantilever keeps the spline band: each function meets three
        // neighbours on either side, so the matrix has bandwidth 2·3 + 1 = 7
        // (the paper's "bandwidth of 9" counts the full spline band).
        let cantilever = run(&paper_beam(20, Support::Clamped, Support::Free)).unwrap();
        assert_eq!(cantilever.mass.kd(), 3);
        assert_eq!(cantilever.stiffness.kd(), 3);
    }

    #[test]
    fn element_integrals_in_closed_form() {
        let (me, ke) = element_integrals();
        // ∫BₐB_b for the standard cubic B-spline is [..]/5040; times 6² that is /140.
        let m140 = [
            [20.0, 129.0, 60.0, 1.0],
            [129.0, 1188.0, 933.0, 60.0],
            [60.0, 933.0, 1188.0, 129.0],
            [1.0, 60.0, 129.0, 20.0],
        ];
        let k = [
            [12.0, -18.0, 0.0, 6.0],
            [-18.0, 36.0, -18.0, 0.0],
            [0.0, -18.0, 36.0, -18.0],
            [6.0, 0.0, -18.0, 12.0],
        ];
        for a in 0..4 {
            for b in 0..4 {
                let exact = m140[a][b] / 140.0;
                crate::assert_close!(
                    me[a][b],
                    exact,
                    abs = 4.0 * f64::EPSILON * exact,
                    "M {a}{b}"
                );
                assert_eq!(ke[a][b], k[a][b], "K {a}{b}: exact, not merely close");
            }
        }
        // Gauss quadrature, as for the mass, agrees with the exact stiffness.
        let kg = products(&GAUSS_4, 2);
        for a in 0..4 {
            for b in 0..4 {
                crate::assert_close!(kg[a][b], k[a][b], abs = 1e-13);
            }
        }
    }

    #[test]
    fn mass_matrix_integrates_to_the_beam_mass() {
        // Σφₖ = 6 everywhere, so 1ᵀ[∫φᵢφⱼ du]1 = 36 per element before any constraint.
        let basis = CubicBasis::new(0.33, 17);
        let (m, k) = spline_integrals(&basis);
        let ones = vec![1.0; basis.len()];
        let mut y = vec![0.0; basis.len()];
        m.mul_vec(&ones, &mut y);
        crate::assert_close!(y.iter().sum::<f64>(), 36.0 * 17.0, abs = 1e-12);
        // A constant (or linear) field has no curvature: exactly in the kernel of K̂.
        k.mul_vec(&ones, &mut y);
        assert!(y.iter().all(|&v| v == 0.0));
        let linear: Vec<f64> = (0..basis.len()).map(|i| i as f64).collect();
        k.mul_vec(&linear, &mut y);
        assert!(y.iter().all(|&v| v == 0.0), "{y:?}");
        // Physical mass of the constrained model: ρA·h·M̂.
        let model = run(&paper_beam(17, Support::Free, Support::Free)).unwrap();
        crate::assert_close!(
            model.mass.get(5, 4),
            model.mass_scale * model.unit_mass.get(5, 4),
            abs = 1e-18
        );
    }

    #[test]
    fn integer_null_spaces() {
        assert_eq!(
            admissible_combinations(&[[1, 4, 1], [-3, 0, 3]]),
            vec![[2, -1, 2]]
        );
        assert_eq!(
            admissible_combinations(&[[1, 4, 1]]),
            vec![[-4, 1, 0], [-1, 0, 1]]
        );
        assert_eq!(
            admissible_combinations(&[]),
            vec![[1, 0, 0], [0, 1, 0], [0, 0, 1]]
        );
        // A slope-only (guided) end works through the same code.
        assert_eq!(
            admissible_combinations(&[[-3, 0, 3]]),
            vec![[0, 1, 0], [1, 0, 1]]
        );
    }

    #[test]
    fn bad_parameters_name_the_key_and_value() {
        let good = paper_beam(20, Support::Clamped, Support::Free);
        let cases: Vec<(BeamConfig, &str, &str)> = vec![
            (
                BeamConfig {
                    length_m: -0.33,
                    ..good.clone()
                },
                "beam.length_m",
                "-0.33",
            ),
            (
                BeamConfig {
                    length_m: 0.0,
                    ..good.clone()
                },
                "beam.length_m",
                "0",
            ),
            (
                BeamConfig {
                    thickness_m: 0.0,
                    ..good.clone()
                },
                "beam.thickness_m",
                "0",
            ),
            (
                BeamConfig {
                    width_m: f64::NAN,
                    ..good.clone()
                },
                "beam.width_m",
                "NaN",
            ),
            (
                BeamConfig {
                    youngs_modulus_pa: -1.0,
                    ..good.clone()
                },
                "beam.youngs_modulus_pa",
                "-1",
            ),
            (
                BeamConfig {
                    density_kg_m3: f64::INFINITY,
                    ..good.clone()
                },
                "beam.density_kg_m3",
                "inf",
            ),
            (
                BeamConfig {
                    elements: 0,
                    ..good.clone()
                },
                "beam.elements",
                "0",
            ),
            (
                BeamConfig {
                    elements: 2,
                    ..good.clone()
                },
                "beam.elements",
                "2",
            ),
        ];
        for (config, key, value) in cases {
            let err = run(&config).unwrap_err();
            match &err {
                Error::InvalidParameter { key: k, found, .. } => {
                    assert_eq!((k.as_str(), found.as_str()), (key, value));
                }
                other => panic!("{other:?}"),
            }
            assert!(err.to_string().contains(key), "{err}");
        }
    }
}
