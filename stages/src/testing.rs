//! Fixtures the unit tests of several modules share.

use crate::dynamics::ModalLoop;
use crate::dynamics::Mode;
use faer::Mat;
use std::f64::consts::PI;

/// A deterministic stream of numbers in [−½, ½) (the crate's one
/// generator), so tests draw "random" systems reproducibly.
pub fn uniform(seed: u64) -> impl FnMut() -> f64 {
    let mut stream = crate::random::SplitMix64(seed);
    move || stream.uniform() - 0.5
}

/// Verified static designs for `gammas` on [`six_mode_loop`]`(3.0)`, at
/// a bound of 1 on the loop scale: 50 is stable through the paper's
/// chain, 1e-3 is not.
pub fn six_mode_designs(gammas: &[f64]) -> crate::control::hinf::design::Gains {
    use crate::control::hinf::design::{GainsConfig, design};
    let cfg = GainsConfig {
        gammas: gammas.to_vec(),
        reductions: vec![],
        verify: Some(true),
    };
    design(six_mode_loop(3.0), 1.0, &cfg).expect("the six-mode designs")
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

/// `n` modes near `70·i²` rad/s with damping ratios near `zeta` and
/// random inputs on `p` pairs.
pub fn beam_like(n: usize, p: usize, zeta: f64, seed: u64) -> ModalLoop {
    let mut next = crate::testing::uniform(seed);
    let modes = (1..=n)
        .map(|i| Mode {
            omega: 70.0 * (i * i) as f64 * (1.0 + 0.1 * next()),
            zeta: zeta * (1.0 + 0.5 * next()),
        })
        .collect();
    ModalLoop::new(modes, Mat::from_fn(n, p, |_, _| next())).unwrap()
}

/// A fine mesh's loop: beam frequencies `ω₁i²` (12 Hz), inputs growing
/// as `√ωᵢ` with alternating signs, and Rayleigh damping
/// `2ζᵢωᵢ = α1 + α2ωᵢ²` (2/s, 5e-4 s) under which every mode above the
/// 7th is over-damped, their slow poles crowding `−1/α2` (at 120 modes,
/// two lie 1.2e-7 apart, relative to their size).
pub fn rayleigh_beam(n: usize, p: usize) -> ModalLoop {
    let damping = crate::dynamics::RayleighDamping {
        alpha1_per_s: 2.0,
        alpha2_s: 5e-4,
    };
    let mut next = crate::testing::uniform(7);
    let modes: Vec<Mode> = (1..=n)
        .map(|i| {
            let omega = 2.0 * std::f64::consts::PI * 12.0 * (i * i) as f64;
            Mode {
                omega,
                zeta: damping.ratio(omega),
            }
        })
        .collect();
    let input = Mat::from_fn(n, p, |i, a| {
        let sign = if (i + a) % 2 == 0 { 1.0 } else { -1.0 };
        sign * 1e-2 * modes[i].omega.sqrt() * (1.0 + 0.3 * next())
    });
    ModalLoop::new(modes, input).unwrap()
}

/// The test binary's allocator: the system's, counting the bytes each
/// thread holds, so a test can measure the peak a reader reaches
/// ([`peak_allocation`]), as the input budget's property tests do.
pub mod allocation {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    pub struct Counting;

    thread_local! {
        static LIVE: Cell<isize> = const { Cell::new(0) };
        static PEAK: Cell<isize> = const { Cell::new(0) };
    }

    fn add(bytes: isize) {
        // `try_with`: a thread being torn down has no counters left.
        let _ = LIVE.try_with(|live| {
            let now = live.get() + bytes;
            live.set(now);
            let _ = PEAK.try_with(|peak| peak.set(peak.get().max(now)));
        });
    }

    // SAFETY: every call is forwarded to `System` unchanged; the counters
    // are thread-local cells that never allocate.
    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            add(layout.size() as isize);
            // SAFETY: the caller's contract is `System`'s.
            unsafe { System.alloc(layout) }
        }

        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            add(-(layout.size() as isize));
            // SAFETY: as above.
            unsafe { System.dealloc(ptr, layout) }
        }

        unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new: usize) -> *mut u8 {
            // Counted as the new block's allocation before the old one's
            // release: the peak a copying reallocation reaches.
            add(new as isize);
            // SAFETY: as above.
            let out = unsafe { System.realloc(ptr, layout, new) };
            add(-(layout.size() as isize));
            out
        }
    }

    /// `read` of a file of `len` bytes within a budget of `limit`: its
    /// result, and whether the most it held at once stayed within the
    /// budget and a slack of 32 bytes per byte of the file and 1 MiB for
    /// the reader's own bookkeeping (or the bytes it held, if not).
    pub fn read_within_budget<R>(
        len: usize,
        limit: u64,
        read: impl FnOnce() -> R,
    ) -> (R, Result<(), String>) {
        let (r, peak) = peak_allocation(read);
        let allowed = limit as usize + 32 * len + (1 << 20);
        let held = if peak <= allowed {
            Ok(())
        } else {
            Err(format!(
                "{peak} bytes held from a {len}-byte file, budget {limit}"
            ))
        };
        (r, held)
    }

    /// `f`'s result and the most bytes this thread held at once during
    /// it, beyond what it held before.
    pub fn peak_allocation<R>(f: impl FnOnce() -> R) -> (R, usize) {
        let start = LIVE.with(Cell::get);
        PEAK.with(|p| p.set(start));
        let r = f();
        let peak = PEAK.with(Cell::get);
        (r, (peak - start).max(0) as usize)
    }
}
