//! Fixtures the unit tests of several modules share.

use crate::dynamics::Mode;
use crate::hinf::ModalLoop;
use faer::Mat;
use std::f64::consts::PI;

/// A deterministic stream of numbers in [−½, ½) (a 64-bit LCG, Knuth's
/// MMIX constants), so tests draw "random" systems reproducibly.
pub fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }
}

/// Six beam-like modes (12 Hz·i², ζ = 0.01) and one pair whose inputs grow
/// as `scale·√i`.
pub fn six_mode_loop(scale: f64) -> ModalLoop {
    let modes = (1..=6)
        .map(|i| Mode {
            omega: 2.0 * PI * 12.0 * (i * i) as f64,
            zeta: 0.01,
        })
        .collect();
    ModalLoop::new(
        modes,
        Mat::from_fn(6, 1, |i, _| scale * (1.0 + i as f64).sqrt()),
    )
    .unwrap()
}
