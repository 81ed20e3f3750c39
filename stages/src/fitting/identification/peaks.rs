//! The significant peaks of a set of FRFs, which identification must
//! explain: local maxima of the FRFs' summed magnitude that stand out by
//! their topographic prominence (how far one must descend from the peak
//! before climbing to a higher one, the lower of the two sides), so that
//! a weak mode on a strong one's flank counts and a ripple does not.

use super::plscf::FrfMatrix;
use serde::{Deserialize, Serialize};

/// A peak must stand this far above the lower of its two bounding
/// valleys: a factor of two in magnitude. Noise of a few per cent moves a
/// line by tenths of a decibel.
pub const PROMINENCE_DB: f64 = 6.0;

/// A peak of the summed FRF.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, schemars::JsonSchema)]
pub struct Peak {
    pub frequency_hz: f64,
    /// Above the higher of the valleys on either side, dB.
    pub prominence_db: f64,
    /// The line spacing there, Hz: the resolution of `frequency_hz`.
    pub line_spacing_hz: f64,
}

/// `Σₒⱼ |H_oj|` at every line.
pub fn summed_magnitude(m: &FrfMatrix) -> Vec<f64> {
    let per_line = m.outputs * m.inputs;
    m.values
        .chunks_exact(per_line)
        .map(|line| line.iter().map(|h| h.norm()).sum())
        .collect()
}

/// The peaks of `m`'s summed magnitude at least [`PROMINENCE_DB`]
/// prominent, away from the band's first and last lines (where a
/// maximum is the edge's, not a resonance's), by ascending frequency.
pub fn significant(m: &FrfMatrix) -> Vec<Peak> {
    let sum = summed_magnitude(m);
    let n = sum.len();
    let mut peaks = Vec::new();
    for k in 1..n.saturating_sub(1) {
        if !(sum[k] > sum[k - 1] && sum[k] >= sum[k + 1]) {
            continue;
        }
        let (left, right) = (valley(&sum, k, -1), valley(&sum, k, 1));
        // A side that reaches the band's edge without a higher line bounds
        // the peak by its lowest value, as the edge's own maximum would.
        let floor = left.max(right);
        if floor.is_nan() || floor <= 0.0 {
            continue;
        }
        let prominence_db = 20.0 * (sum[k] / floor).log10();
        if prominence_db >= PROMINENCE_DB {
            peaks.push(Peak {
                frequency_hz: m.freq_hz[k],
                prominence_db,
                line_spacing_hz: 0.5 * (m.freq_hz[k + 1] - m.freq_hz[k - 1]),
            });
        }
    }
    peaks
}

/// The lowest value between line `k` and the first line beyond it, in
/// direction `step`, higher than it (or the band's end).
fn valley(sum: &[f64], k: usize, step: isize) -> f64 {
    let mut lowest = sum[k];
    let mut i = k as isize + step;
    while i >= 0 && (i as usize) < sum.len() {
        let v = sum[i as usize];
        if v > sum[k] {
            break;
        }
        lowest = lowest.min(v);
        i += step;
    }
    lowest
}

#[cfg(test)]
mod tests {
    use super::*;
    use faer::c64;

    fn frf(values: &[f64]) -> FrfMatrix {
        FrfMatrix {
            freq_hz: (0..values.len()).map(|k| k as f64).collect(),
            outputs: 1,
            inputs: 1,
            values: values.iter().map(|&v| c64::new(0.0, v)).collect(),
        }
    }

    #[test]
    fn prominence_is_measured_from_the_higher_valley() {
        // A strong peak at 2, a weak one at 6 on its flank: the weak one's
        // valley towards the strong peak is 1.0, the other side 0.5, so
        // its prominence is 20 log₁₀(2.4/1.0) = 7.6 dB.
        let f = frf(&[1.0, 4.0, 10.0, 4.0, 1.0, 1.5, 2.4, 0.5, 0.4]);
        let p = significant(&f);
        assert_eq!(p.len(), 2, "{p:?}");
        crate::assert_close!(
            p[0].prominence_db,
            20.0 * 10f64.log10(),
            eps_n = 4,
            scale = 20.0
        );
        crate::assert_close!(
            p[1].prominence_db,
            20.0 * 2.4f64.log10(),
            eps_n = 4,
            scale = 20.0
        );
        assert_eq!((p[0].frequency_hz, p[1].frequency_hz), (2.0, 6.0));
    }

    #[test]
    fn ripples_and_the_band_edges_are_not_peaks() {
        // 5 % ripple on a slope, and the slope's maximum at the last line.
        let values: Vec<f64> = (0..40)
            .map(|k| (1.0 + 0.1 * k as f64) * (1.0 + 0.05 * (k as f64 * 2.1).sin()))
            .collect();
        assert!(significant(&frf(&values)).is_empty());
        assert!(significant(&frf(&[0.0; 5])).is_empty());
        assert!(significant(&frf(&[])).is_empty());
    }
}
