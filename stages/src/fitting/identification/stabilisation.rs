//! The stabilisation diagram and the automatic choice of physical poles.
//!
//! A pole at order `n` is *stable* in frequency, damping and shape when a
//! pole of order `n − 1` lies within the frequency tolerance, its damping
//! ratio within the damping tolerance, and their shapes' MAC above the
//! shape threshold (the diagram's usual letters: `f`, `d`, `s`).
//! Physical poles recur at every order; numerical ones wander. Stable
//! poles are therefore clustered by frequency, at the resolution of the
//! modes' own half-power bands ([`select`]), and a cluster that holds
//! poles from enough orders is a mode: its representative is the member
//! of median frequency (a pole some order actually computed, so its
//! frequency, damping and shape belong together). A mode is kept only
//! when the band holds its resonance ([`resonance_inside`]): at a band's
//! edge, where the force spectrum rolls off and the out-of-band modes'
//! influence bends the data, pLSCF finds stable poles that stand for the
//! edge rather than for a mode.

use super::mac;
use super::plscf::Pole;
use serde::{Deserialize, Serialize};

/// When a pole counts as stable, and when a cluster as a mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StabilityCriteria {
    /// Largest relative change of frequency from the previous order.
    #[serde(default = "default_frequency")]
    pub frequency: f64,
    /// Largest relative change of damping ratio.
    #[serde(default = "default_damping")]
    pub damping: f64,
    /// Smallest MAC between the two orders' shapes.
    #[serde(default = "default_mac")]
    pub mac: f64,
    /// A cluster is a mode when it holds stable poles from at least this
    /// fraction of the orders computed.
    #[serde(default = "default_cluster_share")]
    pub cluster_share: f64,
    /// Poles damped more than this are numerical, whatever their stability.
    #[serde(default = "default_max_damping")]
    pub max_damping_ratio: f64,
}

fn default_frequency() -> f64 {
    0.01
}
fn default_damping() -> f64 {
    0.05
}
fn default_mac() -> f64 {
    0.98
}
fn default_cluster_share() -> f64 {
    0.3
}
fn default_max_damping() -> f64 {
    0.2
}

impl Default for StabilityCriteria {
    fn default() -> Self {
        StabilityCriteria {
            frequency: default_frequency(),
            damping: default_damping(),
            mac: default_mac(),
            cluster_share: default_cluster_share(),
            max_damping_ratio: default_max_damping(),
        }
    }
}

/// How stable a pole is against the previous order.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stability {
    /// No pole of the previous order near it.
    New,
    /// Frequency stable.
    Frequency,
    /// Frequency and damping stable.
    Damping,
    /// Frequency, damping and shape stable.
    Stable,
}

/// One point of the diagram.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DiagramPole {
    pub order: usize,
    pub frequency_hz: f64,
    pub damping_ratio: f64,
    pub stability: Stability,
}

/// Labels each order's poles against the previous order's.
pub fn label(orders: &[(usize, Vec<Pole>)], cfg: &StabilityCriteria) -> Vec<Vec<Stability>> {
    let mut labels = Vec::with_capacity(orders.len());
    for (k, (_, poles)) in orders.iter().enumerate() {
        let previous = if k == 0 {
            &[][..]
        } else {
            &orders[k - 1].1[..]
        };
        labels.push(poles.iter().map(|p| stability(p, previous, cfg)).collect());
    }
    labels
}

fn stability(pole: &Pole, previous: &[Pole], cfg: &StabilityCriteria) -> Stability {
    let f = pole.frequency_hz();
    let nearest = previous.iter().min_by(|a, b| {
        (a.frequency_hz() - f)
            .abs()
            .total_cmp(&(b.frequency_hz() - f).abs())
    });
    let Some(q) = nearest else {
        return Stability::New;
    };
    if (q.frequency_hz() - f).abs() > cfg.frequency * f {
        return Stability::New;
    }
    let zeta = pole.damping_ratio();
    if (q.damping_ratio() - zeta).abs() > cfg.damping * zeta {
        return Stability::Frequency;
    }
    if mac(&pole.shape, &q.shape) < cfg.mac {
        return Stability::Damping;
    }
    Stability::Stable
}

/// The physical poles: the median member of every cluster of stable
/// poles that recurs in at least `cluster_share` of the orders, ascending.
///
/// What tells two modes apart is their resonances, not a fixed fraction
/// of frequency: the FRFs resolve two poles whose distance exceeds their
/// half-power half-width `σ/2π` (`σ` the decay the data show, the window's
/// `decay_per_s` included), which for a lightly damped mode is far below
/// the stability tolerance (ζ = 0.1 %: a thousandth of its frequency). So
/// the stable poles, sorted by frequency, are split wherever a gap exceeds
/// the half-width of the poles beside it (and the frequency tolerance);
/// a piece is the same mode as its neighbour only when their frequencies
/// lie within each other's half-power band and their shapes agree
/// (MAC ≥ `mac`), which pools the orders of a mode whose poles scatter
/// more than usual without ever joining two modes a MAC tells apart.
pub fn select(
    orders: &[(usize, Vec<Pole>)],
    labels: &[Vec<Stability>],
    cfg: &StabilityCriteria,
    decay_per_s: f64,
) -> Vec<Pole> {
    let stable = stable_poles(orders, labels, cfg);
    let half_width = |p: &Pole| (-p.lambda.re + decay_per_s) / (2.0 * std::f64::consts::PI);
    let mut pieces: Vec<Vec<(usize, &Pole)>> = Vec::new();
    for (order, pole) in stable {
        let joins = pieces.last().and_then(|c| c.last()).is_some_and(|(_, q)| {
            let gap = pole.frequency_hz() - q.frequency_hz();
            gap <= cfg.frequency * q.frequency_hz() && gap <= half_width(q).max(half_width(pole))
        });
        match pieces.last_mut() {
            Some(piece) if joins => piece.push((order, pole)),
            _ => pieces.push(vec![(order, pole)]),
        }
    }
    let mut clusters: Vec<Vec<(usize, &Pole)>> = Vec::new();
    for piece in pieces {
        let same_mode = clusters.last().is_some_and(|c| {
            let (a, b) = (median(c), median(&piece));
            let gap = b.frequency_hz() - a.frequency_hz();
            gap <= half_width(a).max(half_width(b)) && mac(&a.shape, &b.shape) >= cfg.mac
        });
        match clusters.last_mut() {
            Some(c) if same_mode => c.extend(piece),
            _ => clusters.push(piece),
        }
    }
    let needed = ((cfg.cluster_share * orders.len() as f64).ceil() as usize).max(2);
    clusters
        .iter()
        .filter(|c| {
            let mut seen: Vec<usize> = c.iter().map(|(o, _)| *o).collect();
            seen.sort_unstable();
            seen.dedup();
            seen.len() >= needed
        })
        .map(|c| median(c).clone())
        .collect()
}

/// The stable poles no more damped than `max_damping_ratio`, with their
/// orders, by ascending frequency.
fn stable_poles<'a>(
    orders: &'a [(usize, Vec<Pole>)],
    labels: &[Vec<Stability>],
    cfg: &StabilityCriteria,
) -> Vec<(usize, &'a Pole)> {
    let mut stable: Vec<(usize, &Pole)> = orders
        .iter()
        .zip(labels)
        .flat_map(|((order, poles), l)| {
            poles
                .iter()
                .zip(l)
                .filter(|(p, s)| {
                    **s == Stability::Stable && p.damping_ratio() <= cfg.max_damping_ratio
                })
                .map(move |(p, _)| (*order, p))
        })
        .collect();
    stable.sort_by(|a, b| a.1.frequency_hz().total_cmp(&b.1.frequency_hz()));
    stable
}

/// The member of median frequency: a pole some order computed, so that
/// its frequency, damping and shape belong together.
fn median<'a>(cluster: &[(usize, &'a Pole)]) -> &'a Pole {
    cluster[cluster.len() / 2].1
}

/// Whether the band `[lo, hi]` Hz holds `pole`'s resonance: its
/// half-power band `Im λ ± σ` (`σ` the decay rate the FRFs show, the
/// exponential window's `decay_per_s` included) between the band's
/// edges. A stable pole whose resonance the band cuts off cannot be
/// told from the edge effects (rolled-off force, the residual of the
/// modes beyond): the FRFs show only a flank of it.
pub fn resonance_inside(pole: &Pole, band_hz: [f64; 2], decay_per_s: f64) -> bool {
    let sigma = -pole.lambda.re + decay_per_s;
    let to_hz = 1.0 / (2.0 * std::f64::consts::PI);
    let (low, high) = (
        (pole.lambda.im - sigma) * to_hz,
        (pole.lambda.im + sigma) * to_hz,
    );
    low >= band_hz[0] && high <= band_hz[1]
}
