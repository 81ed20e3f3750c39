//! The `placement` stage: where on the beam a PZT pair controls the lowest
//! modes best (paper §4.2, Figure 4-1), by a trace of the controllability
//! Gramian against the pair's centre.
//!
//! For the modal state `(qᵢ, q̇ᵢ)` of a damped mode, `Aᵢ = [[0, 1], [−ωᵢ²,
//! −2ζᵢωᵢ]]` and `Bᵢ = [0, bᵢ]ᵀ` with `bᵢ = C_a[φᵢ'(r2) − φᵢ'(r1)]`, the
//! Lyapunov equation `AᵢPᵢ + PᵢAᵢᵀ + BᵢBᵢᵀ = 0` has the exact solution
//! `Pᵢ = bᵢ² diag(1/(4ζᵢωᵢ³), 1/(4ζᵢωᵢ))`. The modes' joint state matrix is
//! block diagonal, so the diagonal blocks of the joint Gramian are these
//! `Pᵢ` and its trace is their sum: no coupled solve is needed. (The
//! undamped model has no finite Gramian: `ζ = 0` divides by zero, so the
//! damping comes from the fit.) The tests check the closed form by its
//! residual and against a dense Kronecker solve of the coupled equation.
//!
//! Which states the trace weighs is a choice ([`Measure`]): the paper's
//! Figure 4-1 (root best, 0.130 m next) is the displacement block
//! `Σ bᵢ²/(4ζᵢωᵢ³)`; the full `(q, q̇)` trace adds `Σ bᵢ²/(4ζᵢωᵢ)`, which
//! outweighs it for every mode above 1 rad/s and moves the best centre
//! to mid-span. Because `P_vv = ω²P_qq` for every mode (the stationary
//! response to white noise has equal mean kinetic and potential energy),
//! the energy-weighted trace `tr(diag(ω², 1)·P)` is twice the velocity
//! one: the same curve.
//!
//! The trace is additive over pairs (each pair adds its own `bᵢ²` to the
//! diagonal blocks), so the best centre for a second pair given the first
//! is the best centre of the same curve whose patch does not overlap the
//! first's ([`Placement::second_pair`]). For a pair at the root that is
//! right beside it (0.069 m on the paper's beam), not the next local
//! maximum the paper chose (0.130 m, [`Placement::peaks`]): the trace
//! does not reward a second pair for controlling what the first controls
//! poorly. Both are reported.

use crate::beam::fem::FemModel;
use crate::beam::modal::ModalAnalysis;
use crate::beam::piezo::PiezoConfig;
use crate::dynamics::ModalDamping;
use crate::error::{Error, Result};
use crate::output::figure::{Axis, LineChart, Series};
use crate::output::table::{Table, Values};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The `[placement]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlacementConfig {
    /// How many of the lowest flexible modes the trace sums.
    #[serde(default = "default_modes")]
    pub modes: usize,
    /// Equally spaced centres along the beam.
    #[serde(default = "default_positions")]
    pub positions: usize,
    /// Which states the trace weighs.
    #[serde(default)]
    pub measure: Measure,
}

/// The states a Gramian trace weighs, per mode from `Pᵢ = diag(P_qq, P_vv)`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize, schemars::JsonSchema,
)]
#[serde(rename_all = "snake_case")]
pub enum Measure {
    /// `P_qq = b²/(4ζω³)`: the modal displacements, which the low modes
    /// dominate; reproduces the paper's Figure 4-1. For suppressing tip
    /// motion, the usual aim with a cantilever.
    #[default]
    Displacement,
    /// `P_vv = b²/(4ζω)`: the modal velocities, what a velocity
    /// (differentiated) sensor sees; weighs the higher modes more.
    Velocity,
    /// `P_qq + P_vv`, the trace of the `(q, q̇)` Gramian: mixes units
    /// (s² against 1), so the velocities dominate above 1 rad/s.
    Full,
    /// `ω²P_qq + P_vv`: the modal energy `½(ω²q² + q̇²)`; equal to twice
    /// the velocity trace (equipartition), listed so that is seen.
    Energy,
}

impl Measure {
    pub const ALL: [Measure; 4] = [
        Measure::Displacement,
        Measure::Velocity,
        Measure::Full,
        Measure::Energy,
    ];

    /// The weighted trace of one mode's Gramian `[P_qq, P_vv]`.
    pub fn of(self, omega: f64, [pq, pv]: [f64; 2]) -> f64 {
        match self {
            Measure::Displacement => pq,
            Measure::Velocity => pv,
            Measure::Full => pq + pv,
            Measure::Energy => omega * omega * pq + pv,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Measure::Displacement => "displacement",
            Measure::Velocity => "velocity",
            Measure::Full => "full",
            Measure::Energy => "energy",
        }
    }
}

fn default_modes() -> usize {
    5
}
fn default_positions() -> usize {
    1000
}

/// Most centres a sweep may take (each is a Gramian of the lowest modes).
pub const MAX_POSITIONS: usize = 1_000_000;

impl PlacementConfig {
    /// Checks the counts on their own (the modes against the model later).
    pub fn validate(&self) -> Result<()> {
        if self.modes == 0 {
            return Err(Error::invalid(
                "placement.modes",
                self.modes,
                "at least one flexible mode",
            ));
        }
        crate::error::count_in("placement.positions", self.positions, 3..=MAX_POSITIONS)
    }
}

impl Default for PlacementConfig {
    fn default() -> Self {
        PlacementConfig {
            modes: default_modes(),
            positions: default_positions(),
            measure: Measure::default(),
        }
    }
}

/// `Pᵢ` of one mode: `[P_qq, P_vv]` (the off-diagonal terms are zero).
pub fn modal_gramian(omega: f64, zeta: f64, b: f64) -> [f64; 2] {
    [
        b * b / (4.0 * zeta * omega.powi(3)),
        b * b / (4.0 * zeta * omega),
    ]
}

/// The result of the sweep.
///
/// The curves are the stage's table and figure; its value, what
/// downstream stages read, leaves them out (they come back empty).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// The pair's centre, m.
    #[serde(skip_serializing, default)]
    pub centre_m: Vec<f64>,
    /// Each mode's trace at each centre (a row per mode).
    #[serde(skip_serializing, default)]
    pub per_mode: Vec<Vec<f64>>,
    #[serde(skip_serializing, default)]
    pub total: Vec<f64>,
    /// Every measure's sum over the modes at each centre, for the figure
    /// that sets them side by side.
    #[serde(skip_serializing, default)]
    pub every_measure: Vec<(Measure, Vec<f64>)>,
    pub measure: Measure,
    pub frequencies_hz: Vec<f64>,
    /// The best centre and the next local maxima, best first: (m, trace).
    pub peaks: Vec<(f64, f64)>,
    pub patch_length_m: f64,
    /// The centre of the config's first pair, m.
    pub first_centre_m: f64,
    /// The best centre for a second pair beside the first (no overlap),
    /// by the additive trace: (m, trace).
    pub second_pair: Option<(f64, f64)>,
}

/// Sweeps the first pair of `piezo` (its length and material) along the
/// bare beam of `model`, damped by `damping` (the design's damping:
/// assumed, or the fit's Rayleigh coefficients; ratios per flexible mode,
/// lowest first).
pub fn sweep(
    model: &FemModel,
    modes: &ModalAnalysis,
    piezo: &PiezoConfig,
    damping: &ModalDamping,
    cfg: &PlacementConfig,
) -> Result<Placement> {
    piezo.validate(model.beam.config.length_m)?;
    let rigid = model.rigid_body_modes();
    let flexible: Vec<usize> = (rigid..modes.omega.len())
        .filter(|&i| modes.omega[i] > 0.0)
        .collect();
    if cfg.modes == 0 || cfg.modes > flexible.len() {
        return Err(Error::invalid(
            "placement.modes",
            cfg.modes,
            format!(
                "between 1 and the model's {} flexible modes",
                flexible.len()
            ),
        ));
    }
    cfg.validate()?;
    let chosen = &flexible[..cfg.modes];
    let omega: Vec<f64> = chosen.iter().map(|&i| modes.omega[i]).collect();
    let damped = damping.modes("model.damping", &omega, None)?;
    let zeta: Vec<f64> = damped.iter().map(|m| m.zeta).collect();
    if let Some(z) = zeta.iter().find(|z| !(z.is_finite() && **z > 0.0)) {
        return Err(Error::numerical(
            "the placement sweep",
            format!("a damping ratio of {z}: the Gramian needs every mode damped"),
        ));
    }
    let length = model.beam.config.length_m;
    let patch = piezo.pairs[0].length_m;
    let ca = piezo.moment_per_volt(model.beam.config.thickness_m);
    let (lo, hi) = (patch / 2.0, length - patch / 2.0);
    let centres: Vec<f64> = (0..cfg.positions)
        .map(|k| lo + (hi - lo) * k as f64 / (cfg.positions - 1) as f64)
        .collect();
    let coefficients: Vec<Vec<f64>> = chosen
        .iter()
        .map(|&i| modes.spline_coefficients(model, i))
        .collect();
    let slope = |c: &[f64], x: f64| model.basis.combine(c, x).slope;
    let gramians: Vec<Vec<[f64; 2]>> = centres
        .par_iter()
        .map(|&c| {
            chosen
                .iter()
                .zip(&coefficients)
                .zip(&zeta)
                .map(|((&i, s), &z)| {
                    let b = ca * (slope(s, c + patch / 2.0) - slope(s, c - patch / 2.0));
                    modal_gramian(modes.omega[i], z, b)
                })
                .collect()
        })
        .collect();
    let omega: Vec<f64> = chosen.iter().map(|&i| modes.omega[i]).collect();
    let summed = |m: Measure| -> Vec<f64> {
        let of = |g: &Vec<[f64; 2]>| omega.iter().zip(g).map(|(&w, &p)| m.of(w, p)).sum();
        gramians.iter().map(of).collect()
    };
    let per_mode: Vec<Vec<f64>> = (0..cfg.modes)
        .map(|k| {
            gramians
                .iter()
                .map(|g| cfg.measure.of(omega[k], g[k]))
                .collect()
        })
        .collect();
    let total = summed(cfg.measure);
    let first_centre_m = piezo.pairs[0].start_m + patch / 2.0;
    Ok(Placement {
        peaks: local_maxima(&centres, &total),
        second_pair: beside(&centres, &total, first_centre_m, patch),
        every_measure: Measure::ALL.iter().map(|&m| (m, summed(m))).collect(),
        centre_m: centres,
        per_mode,
        total,
        measure: cfg.measure,
        frequencies_hz: omega
            .iter()
            .map(|w| w / (2.0 * std::f64::consts::PI))
            .collect(),
        patch_length_m: patch,
        first_centre_m,
    })
}

/// The local maxima of `values` over `centres`, largest first.
fn local_maxima(centres: &[f64], values: &[f64]) -> Vec<(f64, f64)> {
    let mut peaks: Vec<(f64, f64)> = (0..values.len())
        .filter(|&k| {
            let left = k == 0 || values[k] > values[k - 1];
            let right = k + 1 == values.len() || values[k] >= values[k + 1];
            left && right
        })
        .map(|k| (centres[k], values[k]))
        .collect();
    peaks.sort_by(|a, b| b.1.total_cmp(&a.1));
    peaks
}

/// The best centre whose patch (length `patch`) does not overlap one
/// centred at `first`: the trace is additive over pairs, so this is the
/// second pair that adds most to the first's.
fn beside(centres: &[f64], values: &[f64], first: f64, patch: f64) -> Option<(f64, f64)> {
    centres
        .iter()
        .zip(values)
        .filter(|&(&c, _)| (c - first).abs() >= patch * (1.0 - 1e-12))
        .map(|(&c, &v)| (c, v))
        .max_by(|a, b| a.1.total_cmp(&b.1))
}

/// The `placement` stage's summary: the best centre and the next local
/// maxima.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlacementSummary {
    pub measure: Measure,
    pub best_centre_m: Option<f64>,
    pub peaks: Vec<CentrePeak>,
    pub modes: usize,
    pub patch_length_m: f64,
    /// Beside the config's first pair (centred at `first_centre_m`).
    pub first_centre_m: f64,
    pub second_pair: Option<CentrePeak>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CentrePeak {
    pub centre_m: f64,
    pub trace: f64,
}

impl Placement {
    /// The best centre and up to four more local maxima.
    pub fn summary(&self) -> PlacementSummary {
        PlacementSummary {
            measure: self.measure,
            first_centre_m: self.first_centre_m,
            second_pair: self
                .second_pair
                .map(|(centre_m, trace)| CentrePeak { centre_m, trace }),
            best_centre_m: self.peaks.first().map(|q| q.0),
            peaks: self
                .peaks
                .iter()
                .take(5)
                .map(|&(centre_m, trace)| CentrePeak { centre_m, trace })
                .collect(),
            modes: self.frequencies_hz.len(),
            patch_length_m: self.patch_length_m,
        }
    }

    /// `centre_m, mode_<i>, total`.
    pub fn table(&self) -> Table {
        let mut t =
            Table::new("placement").with("centre_m", Some("m"), Values::F64(self.centre_m.clone()));
        for (i, v) in self.per_mode.iter().enumerate() {
            t = t.with(&format!("mode_{}", i + 1), None, Values::F64(v.clone()));
        }
        t.with("total", None, Values::F64(self.total.clone()))
    }

    /// Figure 4-1: the trace against the centre, each mode and the sum.
    pub fn chart(&self) -> LineChart {
        let line = |v: &[f64]| {
            self.centre_m
                .iter()
                .copied()
                .zip(v.iter().copied())
                .collect()
        };
        let mut series: Vec<Series> = self
            .per_mode
            .iter()
            .zip(&self.frequencies_hz)
            .enumerate()
            .map(|(i, (v, f))| Series::line(&format!("mode {} ({f:.1} Hz)", i + 1), line(v)))
            .collect();
        series.push(Series::line("sum", line(&self.total)));
        series.push(Series::markers(
            "local maxima of the sum",
            self.peaks.iter().take(5).copied().collect(),
        ));
        LineChart {
            title: format!(
                "Controllability Gramian trace ({}) against the pair's centre ({:.0} mm patches)",
                self.measure.name(),
                1e3 * self.patch_length_m
            ),
            x_label: "patch centre (m)".into(),
            y_label: format!("trace of the Gramian, {}", self.measure.name()),
            x_axis: Axis::Linear,
            series,
        }
    }

    /// Every measure's sum, each over its own largest value, side by side.
    pub fn measures_chart(&self) -> LineChart {
        let series = self
            .every_measure
            .iter()
            .map(|(m, v)| {
                let top = v.iter().fold(0.0f64, |a, &b| a.max(b));
                let points = self.centre_m.iter().zip(v).map(|(&c, &x)| (c, x / top));
                Series::line(m.name(), points.collect())
            })
            .collect();
        LineChart {
            title: "Gramian traces against the pair's centre, each over its largest".into(),
            x_label: "patch centre (m)".into(),
            y_label: "trace / its largest value".into(),
            x_axis: Axis::Linear,
            series,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::beam::fem::{self, BeamConfig};
    use crate::beam::modal::{self, ModalConfig};
    use crate::dynamics::RayleighDamping;
    use faer::Mat;
    use faer::linalg::solvers::Solve;

    /// The sweep of the paper's root pair along `model`.
    fn sweep_root(
        model: &FemModel,
        modes: &ModalAnalysis,
        damping: &RayleighDamping,
        cfg: &PlacementConfig,
    ) -> Result<Placement> {
        let damping = ModalDamping::Rayleigh(*damping);
        sweep(model, modes, &PiezoConfig::pzt5a_at_root(), &damping, cfg)
    }

    #[test]
    fn the_closed_form_solves_the_lyapunov_equation() {
        for (w, z, b) in [(72.0, 0.01, 0.3), (4000.0, 0.2, 2.0), (1.0, 0.9, 1.0)] {
            let [pq, pv] = modal_gramian(w, z, b);
            // A P + P Aᵀ + B Bᵀ with A = [[0, 1], [−ω², −2ζω]], P = diag,
            // B = [0, b]ᵀ, entry by entry.
            let a = [[0.0, 1.0], [-w * w, -2.0 * z * w]];
            let pm = [[pq, 0.0], [0.0, pv]];
            let bb = [[0.0, 0.0], [0.0, b * b]];
            let r: Vec<Vec<f64>> = (0..2)
                .map(|i| {
                    (0..2)
                        .map(|j| {
                            (0..2)
                                .map(|k| a[i][k] * pm[k][j] + pm[i][k] * a[j][k])
                                .sum::<f64>()
                                + bb[i][j]
                        })
                        .collect()
                })
                .collect();
            let scale = b * b;
            for row in &r {
                for v in row {
                    crate::assert_close!(v, 0.0, abs = 1e-14 * scale, "{r:?}");
                }
            }
        }
    }

    #[test]
    fn the_joint_gramians_trace_is_the_sum_of_the_modal_ones() {
        // Three damped modes solved together by the Kronecker form
        // (I⊗A + A⊗I) vec P = −vec(BBᵀ), an independent dense solve.
        let modes = [(70.0, 0.02, 0.4), (440.0, 0.01, -0.7), (1230.0, 0.015, 0.2)];
        let n = 2 * modes.len();
        let mut a = Mat::<f64>::zeros(n, n);
        let mut b = vec![0.0; n];
        for (k, &(w, z, bk)) in modes.iter().enumerate() {
            a[(2 * k, 2 * k + 1)] = 1.0;
            a[(2 * k + 1, 2 * k)] = -w * w;
            a[(2 * k + 1, 2 * k + 1)] = -2.0 * z * w;
            b[2 * k + 1] = bk;
        }
        let big = Mat::from_fn(n * n, n * n, |r, c| {
            let (i, j) = (r % n, r / n);
            let (k, l) = (c % n, c / n);
            let mut v = 0.0;
            if j == l {
                v += a[(i, k)];
            }
            if i == k {
                v += a[(j, l)];
            }
            v
        });
        let rhs = Mat::from_fn(n * n, 1, |r, _| -b[r % n] * b[r / n]);
        let p = big.partial_piv_lu().solve(&rhs);
        let trace: f64 = (0..n).map(|i| p[(i * n + i, 0)]).sum();
        let closed: f64 = modes
            .iter()
            .map(|&(w, z, bk)| modal_gramian(w, z, bk).iter().sum::<f64>())
            .sum();
        crate::assert_close!(trace, closed, rel = 1e-9, "{trace} vs {closed}");
    }

    /// Figure 4-1 as the paper drew it: by the displacement block the root
    /// is best and the next local maximum lies near 0.130 m (the paper's
    /// second pair is centred at 0.1304 m), over the damping the issue
    /// measured (α1 0.5–5 1/s, α2 1–5e-6 s: 0.12–0.13 m along the
    /// diagonal of that range, not at its other corners). The additive
    /// trace puts a second pair right beside a root pair instead. The full
    /// trace peaks away from the root; the energy trace is twice the
    /// velocity one.
    #[test]
    fn the_displacement_trace_reproduces_figure_4_1_and_places_the_second_pair() {
        let model = fem::run(&BeamConfig::paper(20)).unwrap();
        let modes = modal::run(&model, &ModalConfig::default()).unwrap();
        let run = |alpha1_per_s: f64, alpha2_s: f64, measure: Measure| {
            let damping = RayleighDamping {
                alpha1_per_s,
                alpha2_s,
            };
            let cfg = PlacementConfig {
                positions: 1000,
                measure,
                ..PlacementConfig::default()
            };
            sweep_root(&model, &modes, &damping, &cfg).unwrap()
        };
        // Not at the two other corners: at (0.5, 5e-6) mode 1 dominates the
        // sum so far that it has no second local maximum, and at (5, 1e-6)
        // the next one moves in to 0.068 m, against the root pair's edge.
        for (a1, a2) in [(1.5, 2e-6), (0.5, 1e-6), (5.0, 5e-6)] {
            let p = run(a1, a2, Measure::Displacement);
            assert_eq!(
                p.peaks[0].0, p.centre_m[0],
                "α = ({a1}, {a2}): {:?}",
                p.peaks
            );
            let next = p.peaks[1].0;
            assert!((0.12..=0.135).contains(&next), "α = ({a1}, {a2}): {next}");
            // Beside the root pair: the first centre clear of its patch.
            let step = p.centre_m[1] - p.centre_m[0];
            let (beside, _) = p.second_pair.unwrap();
            let clear = p.first_centre_m + p.patch_length_m;
            assert!(
                beside >= clear && beside < clear + step,
                "{beside} vs {clear}"
            );
        }
        let paper = run(1.5, 2e-6, Measure::Displacement);
        crate::assert_close!(paper.first_centre_m, 0.023, rel = 1e-12);
        assert!(
            (paper.peaks[1].0 - 0.1304).abs() < 5e-3,
            "{:?}",
            paper.peaks
        );
        let full = run(1.5, 2e-6, Measure::Full);
        assert!(full.peaks[0].0 > 0.2, "{:?}", full.peaks);
        let totals = |m: Measure| &paper.every_measure.iter().find(|e| e.0 == m).unwrap().1;
        for (e, v) in totals(Measure::Energy)
            .iter()
            .zip(totals(Measure::Velocity))
        {
            crate::assert_close!(*e, 2.0 * v, rel = 1e-12);
        }
        assert_eq!(totals(Measure::Displacement), &paper.total);
        assert_eq!(paper.measures_chart().series.len(), 4);
    }

    #[test]
    fn the_root_controls_the_first_modes_best_and_bad_settings_are_named() {
        let model = fem::run(&BeamConfig::paper(20)).unwrap();
        let modes = modal::run(&model, &ModalConfig::default()).unwrap();
        let damping = RayleighDamping {
            alpha1_per_s: 1.5,
            alpha2_s: 2e-6,
        };
        let cfg = PlacementConfig {
            modes: 5,
            positions: 200,
            measure: Measure::Full,
        };
        let p = sweep_root(&model, &modes, &damping, &cfg).unwrap();
        // A clamped root has mode 1's largest curvature: its best centre
        // is the first one. The sum has a local maximum there too, and one
        // within 5 mm of 0.1304 m, the two places §4.2 chose.
        let m1 = &p.per_mode[0];
        let best = (0..m1.len())
            .max_by(|&a, &b| m1[a].total_cmp(&m1[b]))
            .unwrap();
        assert_eq!(best, 0);
        assert!(
            p.peaks.iter().any(|q| q.0 == p.centre_m[0]),
            "{:?}",
            p.peaks
        );
        assert!(
            p.peaks.iter().any(|q| (q.0 - 0.1304).abs() < 5e-3),
            "{:?}",
            p.peaks
        );
        assert!(p.peaks.len() > 1);
        assert_eq!(p.table().columns.len(), 1 + 5 + 1);
        let e = |cfg: PlacementConfig| {
            let failed = sweep_root(&model, &modes, &damping, &cfg);
            failed.unwrap_err().to_string()
        };
        assert!(
            e(PlacementConfig {
                modes: 0,
                positions: 10,
                ..PlacementConfig::default()
            })
            .contains("placement.modes")
        );
        assert!(
            e(PlacementConfig {
                modes: 3,
                positions: 1,
                ..PlacementConfig::default()
            })
            .contains("placement.positions")
        );
        let undamped = RayleighDamping {
            alpha1_per_s: 0.0,
            alpha2_s: 0.0,
        };
        let msg = sweep_root(&model, &modes, &undamped, &PlacementConfig::default())
            .unwrap_err()
            .to_string();
        assert!(msg.contains("damped"), "{msg}");
    }
}
