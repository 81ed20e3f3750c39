//! Which model mode each measured resonance belongs to, decided for the
//! peaks as a whole.
//!
//! Anchoring the model's stiffness scale on one peak (the strongest, say)
//! and taking the nearest mode for each of the others goes wrong whenever
//! the anchor is matched to the wrong mode: every other peak follows it.
//! Here the pattern decides. For a frequency scale `s` (measured over
//! model), the best order-preserving match of the peaks `w₁ < … < w_m` to
//! the modes `ω₁ < … < ω_n` minimises
//!
//! ```text
//! Σⱼ (ln wⱼ − ln s − ln ω_{iⱼ})²  +  SKIPPED · (modes passed over that the loop shows)
//!                                 +  UNMATCHED · (peaks left without a mode)
//! ```
//!
//! by dynamic programming over (peak, mode); `s` is tried from every
//! plausible (peak, mode) anchor and then refined to the mean log ratio of
//! its own match. The ratios between the peaks carry the decision, so a
//! uniformly stiffer or softer rig is matched as readily as the model.
//! A peak with no mode within a factor [`REACH`] of it (above the highest
//! mode kept, for one) is reported unmatched instead of being forced onto
//! the nearest mode.

use crate::error::{Error, Result};

/// A model mode farther than this factor in frequency from a peak cannot
/// explain it.
pub const REACH: f64 = 1.25;
/// The cost of passing over a mode the loop shows (one 10 % frequency
/// error's worth): modes on a node of the pairs are passed over freely.
const SKIPPED: f64 = 0.0091; // (ln 1.1)²
/// The cost of leaving a peak without a mode: a match within [`REACH`]
/// always costs less.
const UNMATCHED: f64 = 0.0498; // (ln 1.25)²
/// A mode whose level `bᵢ²/ωᵢ` is below this fraction of the largest is one
/// the loop barely shows.
pub(crate) const VISIBLE: f64 = 1e-2;
/// The widest stiffness mismatch tried: anchors pair a peak with a mode
/// within this factor in frequency.
const ANCHOR_REACH: f64 = 3.0;

/// The match of a measurement's peaks to the model's modes.
#[derive(Debug, Clone, PartialEq)]
pub struct Assignment {
    /// Per peak (ascending frequency), the 0-based mode, or none.
    pub modes: Vec<Option<usize>>,
    /// Measured over model frequency, the geometric mean over the matches.
    pub scale: f64,
    /// RMS of the matched peaks' log frequency errors after `scale`.
    pub spread: f64,
}

/// The best match of `peaks_rad_s` (ascending) to `omega` (ascending), the
/// modes' levels `level` (`bᵢ²/ωᵢ`: how strongly the loop shows each).
pub fn assign(omega: &[f64], level: &[f64], peaks_rad_s: &[f64]) -> Option<Assignment> {
    let top = level.iter().copied().fold(0.0, f64::max);
    let visible: Vec<bool> = level.iter().map(|&l| l >= VISIBLE * top).collect();
    let mut best: Option<(f64, Assignment)> = None;
    for &w in peaks_rad_s {
        for &om in omega {
            if (w / om).ln().abs() > ANCHOR_REACH.ln() {
                continue;
            }
            let mut scale = w / om;
            // The match for the anchor's scale, then for its own mean ratio.
            for _ in 0..2 {
                let (cost, modes) = match_at(omega, &visible, peaks_rad_s, scale);
                let Some(refined) = mean_ratio(omega, peaks_rad_s, &modes) else {
                    break;
                };
                let assignment = Assignment {
                    spread: spread(omega, peaks_rad_s, &modes, refined),
                    modes,
                    scale: refined,
                };
                if best.as_ref().is_none_or(|(c, _)| cost < *c) {
                    best = Some((cost, assignment));
                }
                scale = refined;
            }
        }
    }
    best.map(|(_, a)| a)
}

/// The assignment the user pinned: `modes` are 1-based mode numbers, one
/// per peak in ascending frequency (`key` names the config entry).
pub fn pinned(
    omega: &[f64],
    peaks_rad_s: &[f64],
    modes: &[usize],
    key: &str,
) -> Result<Assignment> {
    if modes.len() != peaks_rad_s.len() {
        return Err(Error::invalid(
            key,
            format!("{} modes", modes.len()),
            format!(
                "one mode number per peak found: {} peaks",
                peaks_rad_s.len()
            ),
        ));
    }
    if let Some(&bad) = modes.iter().find(|&&m| m == 0 || m > omega.len()) {
        return Err(Error::invalid(
            key,
            bad,
            format!("mode numbers from 1 to the model's {}", omega.len()),
        ));
    }
    if modes.windows(2).any(|w| w[0] >= w[1]) {
        return Err(Error::invalid(
            key,
            format!("{modes:?}"),
            "increasing mode numbers (peaks are in ascending frequency)",
        ));
    }
    let modes: Vec<Option<usize>> = modes.iter().map(|&m| Some(m - 1)).collect();
    let scale = mean_ratio(omega, peaks_rad_s, &modes).unwrap_or(1.0);
    Ok(Assignment {
        spread: spread(omega, peaks_rad_s, &modes, scale),
        modes,
        scale,
    })
}

fn log_error(w: f64, scale: f64, om: f64) -> f64 {
    (w / (scale * om)).ln()
}

fn mean_ratio(omega: &[f64], peaks: &[f64], modes: &[Option<usize>]) -> Option<f64> {
    let logs: Vec<f64> = peaks
        .iter()
        .zip(modes)
        .filter_map(|(&w, m)| Some((w / omega[(*m)?]).ln()))
        .collect();
    (!logs.is_empty()).then(|| (logs.iter().sum::<f64>() / logs.len() as f64).exp())
}

fn spread(omega: &[f64], peaks: &[f64], modes: &[Option<usize>], scale: f64) -> f64 {
    let errors: Vec<f64> = peaks
        .iter()
        .zip(modes)
        .filter_map(|(&w, m)| Some(log_error(w, scale, omega[(*m)?])))
        .collect();
    if errors.is_empty() {
        return 0.0;
    }
    (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt()
}

/// The cheapest order-preserving match at `scale`, by dynamic programming:
/// `cost[i]` is the cheapest match of the peaks so far whose last matched
/// mode is `i − 1` (`cost[0]`: none matched yet).
fn match_at(
    omega: &[f64],
    visible: &[bool],
    peaks: &[f64],
    scale: f64,
) -> (f64, Vec<Option<usize>>) {
    let n = omega.len();
    // Visible modes in 0..i, so passing over modes a..b costs
    // SKIPPED·(shown[b] − shown[a]).
    let mut shown = vec![0usize; n + 1];
    for i in 0..n {
        shown[i + 1] = shown[i] + usize::from(visible[i]);
    }
    let mut cost = vec![f64::INFINITY; n + 1];
    cost[0] = 0.0;
    // Per peak, where each state came from (and whether it matched).
    let mut back: Vec<Vec<(usize, bool)>> = Vec::with_capacity(peaks.len());
    for &w in peaks {
        let mut next = vec![f64::INFINITY; n + 1];
        let mut from = vec![(0usize, false); n + 1];
        // Leave the peak unmatched: the state stays.
        for s in 0..=n {
            if cost[s] + UNMATCHED < next[s] {
                next[s] = cost[s] + UNMATCHED;
                from[s] = (s, false);
            }
        }
        // Match it to mode i after a state s ≤ i.
        for i in 0..n {
            let e = log_error(w, scale, omega[i]);
            if e.abs() > REACH.ln() {
                continue;
            }
            for s in 0..=i {
                if !cost[s].is_finite() {
                    continue;
                }
                // Modes s..i are passed over (state s: modes before s used).
                let passed = if s == 0 { 0 } else { shown[i] - shown[s] };
                let c = cost[s] + e * e + SKIPPED * passed as f64;
                if c < next[i + 1] {
                    next[i + 1] = c;
                    from[i + 1] = (s, true);
                }
            }
        }
        cost = next;
        back.push(from);
    }
    let (mut state, total) = cost
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))
        .map(|(s, &c)| (s, c))
        .unwrap_or((0, f64::INFINITY));
    let mut modes = vec![None; peaks.len()];
    for j in (0..peaks.len()).rev() {
        let (prev, matched) = back[j][state];
        if matched {
            modes[j] = Some(state - 1);
        }
        state = prev;
    }
    (total, modes)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A free-free beam's flexible modes, ω ∝ (βL)².
    fn free_free(count: usize) -> Vec<f64> {
        let beta = [4.730, 7.853, 10.996, 14.137, 17.279, 20.420, 23.562, 26.704];
        beta[..count].iter().map(|b| 10.0 * b * b).collect()
    }

    #[test]
    fn the_pattern_decides_not_the_strongest_peak() {
        // Modes 2–5 measured on a rig 8 % softer than the model. Matched
        // one by one from the strongest (mode 4, say, taken for mode 5), the
        // others would follow it off by one; as a whole, 2–5 is the only
        // consistent reading.
        let omega = free_free(8);
        let level = vec![1.0; 8];
        let peaks: Vec<f64> = omega[1..5].iter().map(|w| w * 0.92).collect();
        let a = assign(&omega, &level, &peaks).unwrap();
        assert_eq!(a.modes, [Some(1), Some(2), Some(3), Some(4)]);
        crate::assert_close!(a.scale, 0.92, abs = 1e-12, "{}", a.scale);
        assert!(a.spread < 1e-12);
    }

    #[test]
    fn a_peak_above_every_mode_is_left_unmatched() {
        let omega = free_free(3);
        let level = vec![1.0; 3];
        let mut peaks: Vec<f64> = omega.to_vec();
        peaks.push(omega[2] * 2.5);
        let a = assign(&omega, &level, &peaks).unwrap();
        assert_eq!(a.modes, [Some(0), Some(1), Some(2), None]);
    }

    #[test]
    fn a_mode_the_loop_does_not_show_is_passed_over() {
        // Mode 2 sits on a node of the pairs: the peaks are modes 1, 3, 4.
        let omega = free_free(5);
        let level = [1.0, 1e-6, 1.0, 1.0, 1.0];
        let peaks = [omega[0], omega[2], omega[3]];
        let a = assign(&omega, &level, &peaks).unwrap();
        assert_eq!(a.modes, [Some(0), Some(2), Some(3)]);
    }

    #[test]
    fn pinned_modes_are_checked_against_the_peaks() {
        let omega = free_free(5);
        let peaks = [omega[1], omega[2]];
        let a = pinned(&omega, &peaks, &[2, 3], "damping.peak_modes").unwrap();
        assert_eq!(a.modes, [Some(1), Some(2)]);
        for (bad, says) in [
            (&[2][..], "one mode number per peak"),
            (&[3, 2][..], "increasing"),
            (&[2, 9][..], "from 1 to the model's 5"),
        ] {
            let e = pinned(&omega, &peaks, bad, "damping.peak_modes").unwrap_err();
            assert!(e.to_string().contains(says), "{e}");
        }
    }
}
