//! Modal identification from measured FRFs, without a beam model: pLSCF
//! poles over a range of model orders ([`plscf`]), the stabilisation
//! diagram and the automatic choice of physical poles
//! ([`stabilisation`]), then modal constants and residual terms by least
//! squares in the frequency domain ([`lsfd`]).
//!
//! The FRFs may come from the hammer stage or an analyzer; with an
//! exponential window (time constant `τ`), every identified pole is moved
//! back by `1/τ` (`λ = λ_w + 1/τ`, see [`crate::hammer`]) before its
//! damping is reported, and the modal constants are fitted on the
//! windowed frequency axis, so neither carries the window's damping.

pub mod lsfd;
pub mod measured;
pub mod peaks;
pub mod plscf;
pub mod stabilisation;

use crate::error::{Error, Result};
use faer::c64;
pub use plscf::FrfMatrix;
use serde::{Deserialize, Serialize};
pub use stabilisation::{DiagramPole, Stability, StabilityCriteria};

/// The `[modal_id]` section.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct IdentificationConfig {
    /// The band fitted, Hz; by default every line above 0 Hz.
    #[serde(default)]
    pub band_hz: Option<[f64; 2]>,
    /// The highest model order of the diagram (orders 1 … this), or
    /// `"auto"`: raised until every significant peak is explained.
    #[serde(default)]
    pub max_order: ModelOrder,
    #[serde(default)]
    pub stability: StabilityCriteria,
}

impl Default for IdentificationConfig {
    fn default() -> Self {
        IdentificationConfig {
            band_hz: None,
            max_order: ModelOrder::Auto,
            stability: StabilityCriteria::default(),
        }
    }
}

/// The diagram's highest model order: an integer, or `"auto"`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ModelOrder {
    /// Orders up to this one.
    Fixed(usize),
    /// From [`AUTO_START`], doubled while a significant peak of the FRFs
    /// ([`peaks::significant`]) is neither a mode nor an edge pole, up to
    /// [`MAX_ORDER`] or what the band's lines support.
    #[default]
    Auto,
}

impl Serialize for ModelOrder {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        match self {
            ModelOrder::Fixed(n) => s.serialize_u64(*n as u64),
            ModelOrder::Auto => s.serialize_str("auto"),
        }
    }
}

impl<'de> Deserialize<'de> for ModelOrder {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Order(u64),
            Word(String),
        }
        let bad = || serde::de::Error::custom("expected \"auto\" or a model order (an integer)");
        match Raw::deserialize(d).map_err(|_| bad())? {
            Raw::Order(n) => usize::try_from(n).map(ModelOrder::Fixed).map_err(|_| bad()),
            Raw::Word(w) if w == "auto" => Ok(ModelOrder::Auto),
            Raw::Word(_) => Err(bad()),
        }
    }
}

/// Where an automatic order starts: enough for a dozen modes in clean
/// data; noisy FRFs with many modes need the doublings after it.
pub const AUTO_START: usize = 40;
/// Largest model order the config accepts: the normal equations grow as
/// its square and the companion matrix as its square too.
pub const MAX_ORDER: usize = 200;

impl IdentificationConfig {
    pub fn validate(&self) -> Result<()> {
        if let ModelOrder::Fixed(n) = self.max_order {
            crate::error::count_in("modal_id.max_order", n, 2..=MAX_ORDER)?;
        }
        if let Some([lo, hi]) = self.band_hz
            && !(lo.is_finite() && hi.is_finite() && lo >= 0.0 && hi > lo)
        {
            return Err(Error::invalid(
                "modal_id.band_hz",
                format!("[{lo}, {hi}]"),
                "[low, high] in Hz with 0 ≤ low < high",
            ));
        }
        let s = &self.stability;
        for (key, v, ok) in [
            (
                "frequency",
                s.frequency,
                s.frequency > 0.0 && s.frequency < 0.5,
            ),
            ("damping", s.damping, s.damping > 0.0 && s.damping < 1.0),
            ("mac", s.mac, s.mac > 0.0 && s.mac <= 1.0),
            (
                "cluster_share",
                s.cluster_share,
                s.cluster_share > 0.0 && s.cluster_share <= 1.0,
            ),
            (
                "max_damping_ratio",
                s.max_damping_ratio,
                s.max_damping_ratio > 0.0 && s.max_damping_ratio < 1.0,
            ),
        ] {
            if !(ok && v.is_finite()) {
                return Err(Error::invalid(
                    &format!("modal_id.stability.{key}"),
                    v,
                    "a fraction between 0 and 1 (frequency below 0.5)",
                ));
            }
        }
        Ok(())
    }
}

/// One identified mode.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct IdentifiedMode {
    pub frequency_hz: f64,
    /// Without the exponential window's share.
    pub damping_ratio: f64,
    /// Modal constants `Aᵢ` over the outputs, for the first input: the
    /// shape times its value at the reference, `φ(x_o)φ(x_ref)`.
    pub constants_re: Vec<f64>,
    pub constants_im: Vec<f64>,
}

impl IdentifiedMode {
    pub fn constants(&self) -> Vec<c64> {
        self.constants_re
            .iter()
            .zip(&self.constants_im)
            .map(|(r, i)| c64::new(*r, *i))
            .collect()
    }
}

/// What identification found.
#[derive(Debug, Clone, PartialEq)]
pub struct Identification {
    pub modes: Vec<IdentifiedMode>,
    pub diagram: Vec<DiagramPole>,
    pub fit: lsfd::ModalFit,
    /// The lines fitted, Hz.
    pub band_hz: [f64; 2],
    /// The window's `1/τ`, 1/s (0 without one).
    pub shift_per_s: f64,
    /// Stable clusters not taken for modes because the band cuts off
    /// their resonance (see [`stabilisation::resonance_inside`]); `fit`
    /// holds them after the modes.
    pub at_band_edges: Vec<plscf::Pole>,
    /// The diagram's highest order.
    pub max_order: usize,
    /// Significant peaks of the summed FRF no mode or edge pole explains.
    pub unexplained: Vec<peaks::Peak>,
    /// `‖H − Ĥ‖/‖H‖` at every output ([`Identification::synthesis_error`]).
    pub synthesis_error: Vec<f64>,
}

/// Identifies the modes of `frfs` (their power of `s` is `power`: 0
/// receptance, 1 mobility, 2 accelerance), measured under an exponential
/// window of `window_s` if any. With `max_order = "auto"` the order is
/// doubled from [`AUTO_START`] while a significant peak is unexplained
/// ([`Identification::unexplained`]); a fixed order is used as given,
/// and what it leaves unexplained is named all the same.
pub fn identify(
    frfs: &FrfMatrix,
    power: i32,
    window_s: Option<f64>,
    cfg: &IdentificationConfig,
) -> Result<Identification> {
    cfg.validate()?;
    let band = in_band(frfs, cfg.band_hz)?;
    // Order n fits n + 1 coefficients per input to every line: fewer lines
    // than that leave the equations without a solution.
    let supported = band.freq_hz.len() / 2 - 1;
    let (mut order, cap) = match cfg.max_order {
        ModelOrder::Fixed(n) if n > supported => {
            return Err(Error::invalid(
                "modal_id.max_order",
                n,
                format!(
                    "an order the band's {} lines can support: at most {supported}",
                    band.freq_hz.len(),
                ),
            ));
        }
        ModelOrder::Fixed(n) => (n, n),
        ModelOrder::Auto => (AUTO_START.min(supported), MAX_ORDER.min(supported)),
    };
    let shift = window_s.map_or(0.0, |tau| 1.0 / tau);
    let peaks = peaks::significant(&band);
    loop {
        let mut found = at_order(&band, power, shift, order, cfg)?;
        found.unexplained = found.unexplained(&peaks);
        if found.unexplained.is_empty() || order >= cap {
            found.synthesis_error = found.synthesis_error(&band);
            return Ok(found);
        }
        order = (2 * order).min(cap);
    }
}

/// Identification over orders `1 … max_order` of the lines `band`.
fn at_order(
    band: &FrfMatrix,
    power: i32,
    shift: f64,
    max_order: usize,
    cfg: &IdentificationConfig,
) -> Result<Identification> {
    let sums = plscf::LagSums::new(band, max_order)?;
    let mut orders = Vec::with_capacity(max_order);
    for n in 1..=max_order {
        let mut poles = sums.poles(n)?;
        for p in &mut poles {
            p.lambda += shift;
        }
        // The window moved every pole left by 1/τ; one it leaves in the
        // right half plane was not a decaying mode.
        poles.retain(|p| p.lambda.re < 0.0);
        orders.push((n, poles));
    }
    let labels = stabilisation::label(&orders, &cfg.stability);
    let diagram = diagram(&orders, &labels);
    let f = &band.freq_hz;
    let band_hz = [f[0], f[f.len() - 1]];
    let (physical, at_edges): (Vec<_>, Vec<_>) =
        stabilisation::select(&orders, &labels, &cfg.stability, shift)
            .into_iter()
            .partition(|p| stabilisation::resonance_inside(p, band_hz, shift));
    // The edge poles stay in the least-squares fit, as the computational
    // poles they are: the FRFs hold the flank they stand for, which the
    // constant residuals cannot, and without them it leaks into the
    // modes' constants.
    let lambdas: Vec<c64> = physical.iter().chain(&at_edges).map(|p| p.lambda).collect();
    let fit = lsfd::fit(band, &lambdas, power, shift)?;
    let modes = (0..physical.len())
        .map(|i| {
            let a: Vec<c64> = (0..band.outputs)
                .map(|o| fit.modal_constant(o, 0, i))
                .collect();
            IdentifiedMode {
                frequency_hz: physical[i].frequency_hz(),
                damping_ratio: physical[i].damping_ratio(),
                constants_re: a.iter().map(|z| z.re).collect(),
                constants_im: a.iter().map(|z| z.im).collect(),
            }
        })
        .collect();
    Ok(Identification {
        modes,
        diagram,
        fit,
        band_hz,
        shift_per_s: shift,
        at_band_edges: at_edges,
        max_order,
        unexplained: Vec::new(),
        synthesis_error: Vec::new(),
    })
}

impl Identification {
    /// The `peaks` no pole of the fit explains: none lies within its
    /// resonance's half-power bandwidth as the FRFs show it (window
    /// included), or a line and a half where the lines are coarser.
    pub fn unexplained(&self, peaks: &[peaks::Peak]) -> Vec<peaks::Peak> {
        let to_hz = 1.0 / (2.0 * std::f64::consts::PI);
        peaks
            .iter()
            .filter(|p| {
                !self.fit.poles.iter().any(|l| {
                    let bandwidth = 2.0 * (-l.re + self.shift_per_s) * to_hz;
                    let reach = bandwidth.max(1.5 * p.line_spacing_hz);
                    (l.norm() * to_hz - p.frequency_hz).abs() <= reach
                })
            })
            .copied()
            .collect()
    }

    /// The synthesised FRFs' error at every output, relative to the
    /// measured ones: `‖H − Ĥ‖/‖H‖` over the band's lines and the inputs.
    pub fn synthesis_error(&self, band: &FrfMatrix) -> Vec<f64> {
        (0..band.outputs)
            .map(|o| {
                let (mut error, mut size) = (0.0, 0.0);
                for (k, &f) in band.freq_hz.iter().enumerate() {
                    for j in 0..band.inputs {
                        let h = band.at(k, o, j);
                        error += (h - self.fit.synthesise(o, j, f, self.shift_per_s)).norm_sqr();
                        size += h.norm_sqr();
                    }
                }
                if size > 0.0 {
                    (error / size).sqrt()
                } else {
                    0.0
                }
            })
            .collect()
    }
}

fn diagram(orders: &[(usize, Vec<plscf::Pole>)], labels: &[Vec<Stability>]) -> Vec<DiagramPole> {
    orders
        .iter()
        .zip(labels)
        .flat_map(|((order, poles), l)| {
            poles.iter().zip(l).map(|(p, s)| DiagramPole {
                order: *order,
                frequency_hz: p.frequency_hz(),
                damping_ratio: p.damping_ratio(),
                stability: *s,
            })
        })
        .collect()
}

/// The lines of `frfs` inside `band` (every line above 0 Hz by default).
fn in_band(frfs: &FrfMatrix, band: Option<[f64; 2]>) -> Result<FrfMatrix> {
    let [lo, hi] = band.unwrap_or([f64::MIN_POSITIVE, f64::INFINITY]);
    let per_line = frfs.outputs * frfs.inputs;
    let keep: Vec<usize> = (0..frfs.freq_hz.len())
        .filter(|&k| (lo..=hi).contains(&frfs.freq_hz[k]) && frfs.freq_hz[k] > 0.0)
        .collect();
    if keep.len() < 8 {
        return Err(Error::invalid(
            "modal_id.band_hz",
            format!("{} lines between {lo} and {hi} Hz", keep.len()),
            "a band holding at least 8 of the FRFs' lines",
        ));
    }
    Ok(FrfMatrix {
        freq_hz: keep.iter().map(|&k| frfs.freq_hz[k]).collect(),
        outputs: frfs.outputs,
        inputs: frfs.inputs,
        values: keep
            .iter()
            .flat_map(|&k| {
                frfs.values[k * per_line..(k + 1) * per_line]
                    .iter()
                    .copied()
            })
            .collect(),
    })
}

/// The modal assurance criterion `|aᴴb|²/((aᴴa)(bᴴb))`: 1 for shapes
/// that differ by a (complex) factor, 0 for orthogonal ones; 0 when
/// either is zero.
pub fn mac(a: &[c64], b: &[c64]) -> f64 {
    let dot: c64 = a.iter().zip(b).map(|(x, y)| x.conj() * y).sum();
    let na: f64 = a.iter().map(|x| x.norm_sqr()).sum();
    let nb: f64 = b.iter().map(|x| x.norm_sqr()).sum();
    if na == 0.0 || nb == 0.0 {
        return 0.0;
    }
    dot.norm_sqr() / (na * nb)
}

#[cfg(test)]
mod tests;
