use super::*;
use crate::dynamics::{ModalLoop, Mode, Motion, PointPath};
use faer::Mat;
use std::f64::consts::PI;

/// Four modes in the band and, if `above`, one above it; six points, the
/// reference at the first. Shapes are a cantilever's in spirit: values that change
/// sign more often for the higher modes.
struct Truth {
    beam: ModalLoop,
    shapes: Vec<Vec<f64>>,
}

const POINTS: usize = 6;

fn truth(above: bool) -> Truth {
    truth_with(above.then_some((3500.0, 0.01)))
}

/// The four modes in the band and a `fifth` (frequency in Hz, damping
/// ratio), if given.
fn truth_with(fifth: Option<(f64, f64)>) -> Truth {
    let mut table = vec![
        (38.0, 0.012, 1.0),
        (241.0, 0.008, 1.0),
        (672.0, 0.006, 1.0),
        (1318.0, 0.01, 1.0),
    ];
    table.extend(fifth.map(|(f, z)| (f, z, 1.0)));
    truth_of(&table)
}

/// Modes of `(frequency Hz, damping ratio, amplitude)`, mode `i` with the
/// `i`-th shape times its amplitude (its modal constants scale as the
/// amplitude's square).
fn truth_of(table: &[(f64, f64, f64)]) -> Truth {
    let modes: Vec<Mode> = table
        .iter()
        .map(|&(hz, zeta, _)| Mode {
            omega: 2.0 * PI * hz,
            zeta,
        })
        .collect();
    let shapes = table
        .iter()
        .enumerate()
        .map(|(i, &(_, _, amplitude))| {
            (0..POINTS)
                .map(|o| {
                    let x = (o as f64 + 1.0) / POINTS as f64;
                    amplitude * ((((2 * i + 1) as f64) * PI * x / 2.0).sin() + 0.2 * x)
                })
                .collect()
        })
        .collect();
    let n = modes.len();
    Truth {
        beam: ModalLoop::new(modes, Mat::from_fn(n, 1, |_, _| 1.0)).unwrap(),
        shapes,
    }
}

impl Truth {
    fn path(&self, o: usize) -> PointPath {
        PointPath {
            force: self.shapes.iter().map(|s| s[0]).collect(),
            sensor: self.shapes.iter().map(|s| s[o]).collect(),
            motion: Motion::Acceleration,
        }
    }

    /// Accelerances on 4000 lines to 2 kHz at `jω + shift`, with complex
    /// noise of `noise` times each value's magnitude.
    fn frfs(&self, shift: f64, noise: f64, seed: u64) -> FrfMatrix {
        let freq_hz: Vec<f64> = (1..=4000).map(|k| 0.5 * k as f64).collect();
        let mut next = crate::testing::uniform(seed);
        let mut values = Vec::with_capacity(freq_hz.len() * POINTS);
        for &f in &freq_hz {
            for o in 0..POINTS {
                let s = c64::new(shift, 2.0 * PI * f);
                let h = self.beam.point_frf(&self.path(o), s).unwrap();
                values.push(h * c64::new(1.0 + noise * 1.7 * next(), noise * 1.7 * next()));
            }
        }
        FrfMatrix {
            freq_hz,
            outputs: POINTS,
            inputs: 1,
            values,
        }
    }
}

fn check(found: &Identification, truth: &Truth, freq_rel: f64, zeta_rel: f64, mac_min: f64) {
    // The modes in the band: below the last line, 2 kHz.
    let n = truth
        .beam
        .modes
        .iter()
        .filter(|m| m.omega < 2.0 * PI * 2000.0)
        .count();
    let got: Vec<f64> = found.modes.iter().map(|m| m.frequency_hz).collect();
    assert_eq!(found.modes.len(), n, "{got:?}");
    for (m, want) in found.modes.iter().zip(&truth.beam.modes) {
        let f = want.omega / (2.0 * PI);
        crate::assert_close!(m.frequency_hz, f, rel = freq_rel, "{f} Hz");
        crate::assert_close!(m.damping_ratio, want.zeta, rel = zeta_rel, "{f} Hz");
    }
    for (i, m) in found.modes.iter().enumerate() {
        let want: Vec<c64> = (0..POINTS)
            .map(|o| c64::new(truth.shapes[i][o] * truth.shapes[i][0], 0.0))
            .collect();
        let mac = mac(&m.constants(), &want);
        assert!(mac >= mac_min, "mode {i}: MAC {mac}");
    }
}

#[test]
fn exact_frfs_give_the_true_poles_and_modal_constants() {
    // Without a mode outside the band the model is exact, and so are the
    // poles and constants, to rounding in normal equations (which square
    // the basis' condition; the 38 Hz mode, 2 % of the band, is the most
    // sensitive: 2.5e-8 here). Beyond order 8 noise-free data leave the
    // equations rank-deficient, which rounding resolves: the damping
    // ratios, and with them the constants, are exact to 1e-5 (2.4e-6 and
    // 1.3e-6 here).
    let t = truth(false);
    let found = identify(
        &t.frfs(0.0, 0.0, 1),
        2,
        None,
        &IdentificationConfig::default(),
    )
    .unwrap();
    check(&found, &t, 1e-7, 1e-5, 1.0 - 1e-10);
    for (i, m) in found.modes.iter().enumerate() {
        for (o, a) in m.constants().iter().enumerate() {
            let want = t.shapes[i][o] * t.shapes[i][0];
            crate::assert_close!((a - want).norm(), 0.0, abs = 1e-5 * t.shapes[i][0].powi(2));
        }
    }
}

#[test]
fn residual_terms_stand_in_for_the_mode_above_the_band() {
    // The 3.5 kHz mode's receptance changes by (2/3.5)² ≈ 33 % over the
    // band, so the constant upper residual only approximates it: the
    // poles stay exact, the constants take a small share of that error
    // (MAC within 1e-6), and the synthesised FRF matches to 1e-3 of its
    // peak (worst near 2 kHz).
    let t = truth(true);
    let data = t.frfs(0.0, 0.0, 1);
    let found = identify(&data, 2, None, &IdentificationConfig::default()).unwrap();
    check(&found, &t, 1e-7, 1e-5, 1.0 - 1e-6);
    assert_synthesis_matches(&found, &data, 0.0);
}

#[test]
fn a_mode_the_band_edge_cuts_off_is_left_out_and_named() {
    // A fifth mode at 1995 Hz, damping 2 %: its half-power band, 1955 to
    // 2035 Hz, runs past the band's last line (2000 Hz), so the FRFs show
    // one flank of it, which a band edge's effects mimic (25.6 kHz hammer
    // records gave a stable ζ = 0.04 pole just above the force's
    // −20 dB line). Even from exact data its pole comes out 6 Hz off
    // (2001.2 Hz: the band's top is the pLSCF basis' Nyquist line), where
    // the modes inside are exact to 1e-7. The four stay modes; the fifth
    // is named, and kept in the least-squares fit as a computational
    // pole (without it the flank leaks into the constants: MAC 0.991 for
    // mode 1); its error leaves them within a MAC of 1e-4 (1.3e-5 at
    // worst here, mode 2).
    let t = truth_with(Some((1995.0, 0.02)));
    let data = t.frfs(0.0, 0.0, 1);
    let found = identify(&data, 2, None, &IdentificationConfig::default()).unwrap();
    assert_eq!(found.at_band_edges.len(), 1, "{:?}", found.at_band_edges);
    crate::assert_close!(found.at_band_edges[0].frequency_hz(), 1995.0, rel = 0.01);
    let four = Truth {
        beam: ModalLoop::new(t.beam.modes[..4].to_vec(), Mat::from_fn(4, 1, |_, _| 1.0)).unwrap(),
        shapes: t.shapes[..4].to_vec(),
    };
    check(&found, &four, 1e-6, 1e-4, 1.0 - 1e-4);
    // Every mode inside holds its half-power band within the band.
    for m in &t.beam.modes[..4] {
        let pole = plscf::Pole {
            lambda: c64::new(-m.zeta * m.omega, m.omega * (1.0 - m.zeta * m.zeta).sqrt()),
            shape: vec![],
            participation: vec![],
        };
        assert!(stabilisation::resonance_inside(&pole, found.band_hz, 0.0));
        // The window's decay widens the resonance the FRFs show.
        assert!(!stabilisation::resonance_inside(
            &pole,
            found.band_hz,
            m.omega
        ));
    }
}

/// Every FRF's synthesis within 1e-3 of its peak at every line.
fn assert_synthesis_matches(found: &Identification, data: &FrfMatrix, shift: f64) {
    for o in 0..data.outputs {
        let peak = (0..data.freq_hz.len())
            .map(|k| data.at(k, o, 0).norm())
            .fold(0.0, f64::max);
        for (k, &f) in data.freq_hz.iter().enumerate() {
            let got = found.fit.synthesise(o, 0, f, shift);
            crate::assert_close!(
                (got - data.at(k, o, 0)).norm(),
                0.0,
                abs = 1e-3 * peak,
                "{f} Hz"
            );
        }
    }
}

#[test]
fn noisy_frfs_give_frequencies_within_a_thousandth_and_damping_within_five_percent() {
    let t = truth(true);
    let found = identify(
        &t.frfs(0.0, 0.02, 2),
        2,
        None,
        &IdentificationConfig::default(),
    )
    .unwrap();
    check(&found, &t, 1e-3, 0.05, 0.999);
}

#[test]
fn the_exponential_windows_damping_is_taken_back_out() {
    // Measured at jω + 1/τ with τ = 0.25 s: 4/s more decay, which at the
    // first mode is 1.4 times its own damping.
    let t = truth(true);
    let data = t.frfs(4.0, 0.0, 3);
    let found = identify(&data, 2, Some(0.25), &IdentificationConfig::default()).unwrap();
    check(&found, &t, 1e-7, 1e-5, 1.0 - 1e-6);
    assert_synthesis_matches(&found, &data, 4.0);
}

#[test]
fn the_diagram_holds_every_order_and_marks_the_modes_stable() {
    let t = truth(true);
    let found = identify(
        &t.frfs(0.0, 0.0, 1),
        2,
        None,
        &IdentificationConfig::default(),
    )
    .unwrap();
    // Order 1 has one real root and no mode; every order after it has poles.
    let orders: std::collections::BTreeSet<usize> = found.diagram.iter().map(|p| p.order).collect();
    assert_eq!(orders, (2..=40).collect());
    // From order 16 on, every true mode has a stable pole at every order
    // (the 38 Hz mode, at 2 % of the band, is the last to settle: 15).
    for mode in &t.beam.modes[..4] {
        let f = mode.omega / (2.0 * PI);
        for n in 16..=40 {
            assert!(
                found.diagram.iter().any(|p| p.order == n
                    && p.stability == Stability::Stable
                    && (p.frequency_hz - f).abs() < 1e-4 * f),
                "{f} Hz at order {n}"
            );
        }
    }
}

#[test]
fn a_careless_config_is_refused_by_key() {
    let t = truth(true);
    let data = t.frfs(0.0, 0.0, 1);
    for (cfg, key) in [
        (
            IdentificationConfig {
                max_order: ModelOrder::Fixed(100_000),
                ..IdentificationConfig::default()
            },
            "modal_id.max_order",
        ),
        (
            IdentificationConfig {
                band_hz: Some([500.0, 100.0]),
                ..IdentificationConfig::default()
            },
            "modal_id.band_hz",
        ),
        (
            IdentificationConfig {
                band_hz: Some([5000.0, 6000.0]),
                ..IdentificationConfig::default()
            },
            "modal_id.band_hz",
        ),
        (
            IdentificationConfig {
                stability: StabilityCriteria {
                    mac: 1.5,
                    ..StabilityCriteria::default()
                },
                ..IdentificationConfig::default()
            },
            "modal_id.stability.mac",
        ),
    ] {
        let e = identify(&data, 2, None, &cfg).unwrap_err().to_string();
        assert!(e.contains(key), "{e}");
    }
    // A band too narrow for the order asked (an automatic order stays
    // within what the lines support).
    let narrow = IdentificationConfig {
        band_hz: Some([100.0, 110.0]),
        max_order: ModelOrder::Fixed(40),
        ..IdentificationConfig::default()
    };
    let e = identify(&data, 2, None, &narrow).unwrap_err().to_string();
    assert!(
        e.contains("modal_id.max_order") && e.contains("21 lines"),
        "{e}"
    );
    let mut broken = data.clone();
    broken.values[17] = c64::new(f64::NAN, 0.0);
    let e = identify(&broken, 2, None, &IdentificationConfig::default()).unwrap_err();
    assert!(e.to_string().contains("not finite"), "{e}");
}

#[test]
fn mac_is_one_for_scaled_shapes_and_zero_for_orthogonal_ones() {
    let a = [c64::new(1.0, 0.0), c64::new(-2.0, 0.0)];
    let b: Vec<c64> = a.iter().map(|x| x * c64::new(0.3, -4.0)).collect();
    crate::assert_close!(mac(&a, &b), 1.0, eps_n = 8, scale = 1.0);
    let c = [c64::new(2.0, 0.0), c64::new(1.0, 0.0)];
    crate::assert_close!(mac(&a, &c), 0.0, abs = 1e-15);
    assert_eq!(mac(&a, &[c64::new(0.0, 0.0); 2]), 0.0);
}

/// Identification with the default `[modal_id]` of `table`'s modes from
/// accelerances with `noise`.
fn identify_default(table: &[(f64, f64, f64)], noise: f64) -> (Truth, Identification) {
    let t = truth_of(table);
    let found = identify(
        &t.frfs(0.0, noise, 7),
        2,
        None,
        &IdentificationConfig::default(),
    )
    .unwrap();
    (t, found)
}

#[test]
fn two_modes_half_a_percent_apart_are_two_modes() {
    // 672 and 675.4 Hz at ζ = 0.1 %: 0.5 % apart, five half-power
    // half-widths (0.67 Hz each), inside the 1 % stability tolerance that
    // used to join them. From exact data and under 1 % noise.
    let table = [
        (38.0, 0.012, 1.0),
        (241.0, 0.008, 1.0),
        (672.0, 0.001, 1.0),
        (675.4, 0.001, 1.0),
        (1318.0, 0.01, 1.0),
    ];
    let (t, found) = identify_default(&table, 0.0);
    check(&found, &t, 1e-6, 1e-3, 1.0 - 1e-4);
    let (t, found) = identify_default(&table, 0.01);
    check(&found, &t, 1e-4, 0.05, 0.99);
}

#[test]
fn a_weak_mode_beside_a_strong_one_is_found() {
    // 700 Hz with a fifth of the shape beside 672 Hz: its modal constants
    // are 1/25 of the strong mode's, its peak 26 dB under it, and it sits
    // 4 % above it, on the strong mode's flank.
    let table = [
        (38.0, 0.012, 1.0),
        (241.0, 0.008, 1.0),
        (672.0, 0.004, 1.0),
        (700.0, 0.004, 0.2),
        (1318.0, 0.01, 1.0),
    ];
    let (t, found) = identify_default(&table, 0.0);
    check(&found, &t, 1e-6, 1e-3, 1.0 - 1e-4);
    let (t, found) = identify_default(&table, 0.005);
    check(&found, &t, 1e-3, 0.1, 0.98);
}

#[test]
fn a_strong_mode_near_the_band_edge_is_found() {
    // 1960 Hz, ζ = 0.3 %: its half-power band (1954 to 1966 Hz) ends 34 Hz
    // below the last line, so it is a mode, not an edge effect.
    let table = [
        (38.0, 0.012, 1.0),
        (241.0, 0.008, 1.0),
        (672.0, 0.006, 1.0),
        (1318.0, 0.01, 1.0),
        (1960.0, 0.003, 2.0),
    ];
    let (t, found) = identify_default(&table, 0.0);
    assert!(found.at_band_edges.is_empty(), "{:?}", found.at_band_edges);
    check(&found, &t, 1e-5, 1e-2, 1.0 - 1e-3);
    let (t, found) = identify_default(&table, 0.01);
    check(&found, &t, 1e-3, 0.1, 0.98);
}

/// Eleven modes to 1964 Hz, two of them 0.5 % apart, amplitudes from 0.5
/// to 1.7: more than order 40 resolves once there is noise.
fn eleven_modes() -> Vec<(f64, f64, f64)> {
    [
        (110.0, 0.01),
        (250.0, 0.004),
        (405.0, 0.003),
        (450.0, 0.002),
        (810.0, 0.002),
        (900.0, 0.003),
        (1320.0, 0.002),
        (1517.0, 0.002),
        (1834.0, 0.0015),
        (1844.0, 0.0015),
        (1964.0, 0.002),
    ]
    .iter()
    .enumerate()
    .map(|(i, &(f, z))| (f, z, 0.5 + 0.3 * ((i * 7) % 5) as f64))
    .collect()
}

#[test]
fn the_automatic_order_rises_until_every_peak_is_a_mode() {
    // Under 2 % and 5 % noise, order 40 misses some of them (110, 1834,
    // 1844 and 1964 Hz at 2 %) and names the peaks it leaves; the default
    // doubles the order until every peak is a mode (80 here). Errors
    // measured: frequency 1.1e-6, 2.1e-5, 8.5e-5; damping 2.2e-3, 0.033,
    // 0.11; MAC 1 − 1e-9, 0.9997, 0.975 (the 110 Hz mode, weakest there).
    for (noise, f_rel, zeta_rel, mac_min) in [
        (0.0, 1e-5, 5e-3, 1.0 - 1e-6),
        (0.02, 1e-4, 0.05, 0.999),
        (0.05, 2e-4, 0.15, 0.97),
    ] {
        let (t, found) = identify_default(&eleven_modes(), noise);
        assert!(
            found.unexplained.is_empty(),
            "{noise}: {:?}",
            found.unexplained
        );
        check(&found, &t, f_rel, zeta_rel, mac_min);
        // The synthesis is as good as the noise allows: under 1e-4 of the
        // FRFs from exact data (4.4e-5 here), under twice the noise else.
        for e in &found.synthesis_error {
            assert!(*e < 2.0 * noise + 1e-4, "{noise}: synthesis error {e}");
        }
    }
    let t = truth_of(&eleven_modes());
    let fixed = IdentificationConfig {
        max_order: ModelOrder::Fixed(40),
        ..IdentificationConfig::default()
    };
    let data = t.frfs(0.0, 0.02, 7);
    let found = identify(&data, 2, None, &fixed).unwrap();
    // Every significant peak of the sum order 40 leaves without a mode is
    // named; the missed modes are among them, but for 1834 Hz, whose peak
    // on the flank of the stronger 1844 Hz mode is under 6 dB prominent.
    let named: Vec<f64> = found.unexplained.iter().map(|p| p.frequency_hz).collect();
    assert_eq!(named, [110.0, 1844.0, 1963.5]);
    for p in peaks::significant(&data) {
        let f = p.frequency_hz;
        let moded = found.modes.iter().any(|m| (m.frequency_hz - f).abs() < 1.0);
        assert!(moded != named.contains(&f), "{f} Hz");
    }
}
