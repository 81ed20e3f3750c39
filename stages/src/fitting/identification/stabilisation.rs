//! The stabilisation diagram and the automatic choice of physical poles.
//!
//! A pole at order `n` is *stable* in frequency, damping and shape when a
//! pole of order `n − 1` lies within the frequency tolerance, its damping
//! ratio within the damping tolerance, and their shapes' MAC above the
//! shape threshold (the diagram's usual letters: `f`, `d`, `s`).
//! Physical poles recur at every order; numerical ones wander. Stable
//! poles are therefore clustered by frequency, and a cluster that holds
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
pub fn select(
    orders: &[(usize, Vec<Pole>)],
    labels: &[Vec<Stability>],
    cfg: &StabilityCriteria,
) -> Vec<Pole> {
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
    let needed = ((cfg.cluster_share * orders.len() as f64).ceil() as usize).max(2);
    let mut modes = Vec::new();
    let mut start = 0;
    while start < stable.len() {
        // A cluster grows while the next pole is within the frequency
        // tolerance of the cluster's first.
        let f0 = stable[start].1.frequency_hz();
        let mut end = start + 1;
        while end < stable.len() && stable[end].1.frequency_hz() - f0 <= cfg.frequency * f0 {
            end += 1;
        }
        let cluster = &stable[start..end];
        let mut orders_seen: Vec<usize> = cluster.iter().map(|(o, _)| *o).collect();
        orders_seen.sort_unstable();
        orders_seen.dedup();
        // A mode whose poles spread over more than one tolerance would
        // split into neighbouring clusters: the second is the same mode.
        let repeats = modes.last().is_some_and(|m: &Pole| {
            cluster[cluster.len() / 2].1.frequency_hz() - m.frequency_hz()
                <= 2.0 * cfg.frequency * m.frequency_hz()
        });
        if orders_seen.len() >= needed && !repeats {
            modes.push(cluster[cluster.len() / 2].1.clone());
        }
        start = end;
    }
    modes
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
