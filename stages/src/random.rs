//! Deterministic pseudo-random numbers (SplitMix64: Steele, Lea & Flood,
//! *Fast splittable pseudorandom number generators*, OOPSLA 2014), so that
//! what uses them (a solver's start vectors, the Monte Carlo's draws, the
//! virtual lab's noise, a benchmark's synthetic record, the tests' random
//! systems) depends on nothing but its inputs and a seed. The one
//! generator of the crate, on its ground floor.

/// A SplitMix64 stream from a seed.
#[derive(Debug, Clone)]
pub struct SplitMix64(pub u64);

impl SplitMix64 {
    /// Stream `index` of the family `seed`: seeded by one step of the
    /// generator from the seed and the index, so that neighbouring
    /// indices' streams are unrelated, and each draw of a Monte Carlo can
    /// be made on its own (in any order, on any thread or machine).
    pub fn stream(seed: u64, index: u64) -> SplitMix64 {
        let mut mix = SplitMix64(seed ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03));
        SplitMix64(mix.next_u64())
    }

    /// The stream named `name` under `seed`: the seed mixed with the
    /// name's FNV-1a hash (the virtual lab's noise, one stream a file).
    pub fn named(seed: u64, name: &str) -> SplitMix64 {
        let fnv = name.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
        });
        SplitMix64(seed ^ fnv)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1), 53 bits.
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform on (0, 1], 53 bits: safe under a logarithm.
    pub fn uniform_positive(&mut self) -> f64 {
        ((self.next_u64() >> 11) + 1) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [−1, 1).
    pub fn symmetric(&mut self) -> f64 {
        self.uniform() * 2.0 - 1.0
    }

    /// Standard normal, by Box–Muller (the cosine branch); the first draw
    /// is taken on (0, 1] so that its logarithm stays finite.
    pub fn normal(&mut self) -> f64 {
        let u = 1.0 - self.uniform();
        let v = self.uniform();
        box_muller(u, v)
    }

    /// Standard normal, by Box–Muller with both draws on (0, 1] (the
    /// virtual lab's noise, whose shipped files were drawn this way).
    pub fn normal_positive(&mut self) -> f64 {
        let (u, v) = (self.uniform_positive(), self.uniform_positive());
        box_muller(u, v)
    }
}

/// Box–Muller's cosine branch: a standard normal from `u` on (0, 1] and
/// `v` on [0, 1].
fn box_muller(u: f64, v: f64) -> f64 {
    (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stream_is_splitmix64() {
        // Reference values of SplitMix64 from seed 0 (the published
        // generator's first outputs).
        let mut r = SplitMix64(0);
        assert_eq!(r.next_u64(), 0xE220_A839_7B1D_CDAF);
        assert_eq!(r.next_u64(), 0x6E78_9E6A_A1B9_65F4);
        let u = SplitMix64(7).uniform();
        assert!((0.0..1.0).contains(&u));
    }

    /// The normal draws' first four moments, each within four of its
    /// standard errors over 10⁵ draws (√(m₂ₖ − mₖ²)/√n: 1, √2, √15, √96).
    #[test]
    fn normal_draws_have_the_standard_normals_moments() {
        let mut r = SplitMix64(11);
        let n = 100_000;
        let x: Vec<f64> = (0..n).map(|_| r.normal()).collect();
        let moment = |k: i32| x.iter().map(|v| v.powi(k)).sum::<f64>() / n as f64;
        for (k, want, sd) in [
            (1, 0.0, 1.0),
            (2, 1.0, 2f64.sqrt()),
            (3, 0.0, 15f64.sqrt()),
            (4, 3.0, 96f64.sqrt()),
        ] {
            let found = moment(k);
            assert!(
                (found - want).abs() < 4.0 * sd / (n as f64).sqrt(),
                "moment {k}: {found}"
            );
        }
        assert!(x.iter().all(|v| v.is_finite()));
    }
}
