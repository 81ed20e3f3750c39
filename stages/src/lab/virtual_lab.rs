//! The virtual lab: synthetic but realistic lab files, from a truth
//! description the pipeline's stages never read.
//!
//! There is no beam on this bench, so the project makes its own
//! measurements the way a lab would, from a plant that is *not* the
//! pipeline's model:
//!
//! - the truth beam has its own mesh, modulus and thickness, and the PZT
//!   pairs add their mass and bending stiffness over their length;
//! - Rayleigh damping with known `α1`, `α2`;
//! - the measured loop runs through the sensor chain of §9 (an analog
//!   differentiator and a Butterworth anti-alias filter) and the
//!   amplifier and sensor gains, none of which the nominal model has;
//! - hammer pulses about 1 ms long with pre-trigger noise and, where the
//!   truth says so, a second hit, recorded with the PZT sensor's voltage;
//! - analyzer traces on the instrument's grid with multiplicative and
//!   additive measurement noise, open loop and closed loop.
//!
//! The closed-loop traces are measured with the gain designed as the paper
//! does (§8.2, eq. 8.12 for one pair): on the *nominal* model (the
//! pipeline's `[beam]` and `[piezo]`) for the truth's requested reduction of
//! the open-loop H∞ norm (§9.1 asked 20 %). That is the gain a lab would
//! have applied, so it is what the inventory records as applied.
//!
//! Everything is a pure function of the truth, the nominal design and the
//! seed: each file draws its noise from its own stream (seeded by the
//! truth's seed and the file's name), so the bytes are reproducible and
//! adding a file leaves the others unchanged.

use crate::beam::fem::{self, BeamConfig, FemModel};
use crate::beam::modal::{self, ModalConfig};
use crate::beam::piezo::{self, PiezoConfig};
use crate::dynamics::duhamel::RampStep;
use crate::dynamics::{ModalLoop, Mode, RayleighDamping, SensorChain, jw};
use crate::error::{Error, Result};
use crate::formats::hammer::{
    HammerConfig, HammerPoint, HammerRecord, Measures, ResponseColumn, Signal,
};
use crate::formats::response::{self, ResponseValues, Role};
use crate::formats::{sdf, uff};
use crate::output::table::{Channel, Recording, encode_mcap};
use crate::random::SplitMix64;
use faer::c64;
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// `raw_data/virtual_lab/truth.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Truth {
    /// Seed of every noise stream.
    pub seed: u64,
    /// How many of the truth beam's modes the simulation keeps; all by
    /// default. A collocated slope sensor's modal sum converges slowly
    /// (the tail adds a quasi-static term that grows with frequency), so a
    /// truncated truth would not be the truth model.
    #[serde(default)]
    pub modes: Option<usize>,
    pub beam: BeamConfig,
    pub piezo: PiezoConfig,
    pub damping: RayleighDamping,
    pub sensor_chain: SensorChain,
    pub instrument: Instrument,
    pub design: Design,
    #[serde(default)]
    pub hammer: Vec<HammerTest>,
    /// A roving-hammer test read by an accelerometer, if any.
    #[serde(default)]
    pub roving: Option<RovingTest>,
    #[serde(default)]
    pub response: Vec<Measurement>,
}

/// A roving-hammer test: every point struck `hits` times, the response
/// read by one accelerometer, as a lab measures FRFs for modal analysis.
/// Hit `k` of a point strikes with `peak_n·(0.8 + 0.1·k)`, as no two
/// strikes are alike.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RovingTest {
    /// Where the accelerometer sits, m from the root.
    pub accelerometer_m: f64,
    pub sample_rate_hz: f64,
    pub duration_s: f64,
    pub pre_trigger_s: f64,
    pub pulse_s: f64,
    pub peak_n: f64,
    pub hits: usize,
    pub force_noise_n: f64,
    pub accel_noise_m_s2: f64,
    /// The accelerometer channel's input range (±): a hit beyond it clips.
    pub accel_range_m_s2: f64,
    pub points: Vec<RovingPoint>,
}

/// One point of a roving-hammer test.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RovingPoint {
    pub name: String,
    pub impact_m: f64,
    /// `.lvm`: one file, a segment per hit (LabVIEW's triggered logging,
    /// comma decimals). `.tdms`: one file, a group per hit. `.mat`: one
    /// file, a column per hit. `.csv`: a file per hit, `_hit<k>` before the
    /// extension.
    pub file: String,
    /// This hit (from 1) bounces.
    #[serde(default)]
    pub double_hit: Option<RovingDoubleHit>,
    /// This hit (from 1) strikes twenty times harder and overloads the
    /// accelerometer.
    #[serde(default)]
    pub overload_hit: Option<usize>,
}

/// Which hit of a point bounces, and how.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RovingDoubleHit {
    pub hit: usize,
    pub delay_s: f64,
    pub fraction: f64,
}

/// Gains between the analyzer and the beam that no model knows a priori.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Instrument {
    /// Actuator amplifier: patch volts per drive volt.
    pub amplifier_gain: f64,
    /// PZT sensor: volts per radian of slope difference across the patch.
    pub sensor_v_per_rad: f64,
}

/// How the closed-loop experiment's gain was chosen.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Design {
    /// Requested reduction of the open-loop H∞ norm, e.g. 0.2 for §9.1's 20 %.
    pub open_loop_norm_reduction: f64,
}

/// A second impact shortly after the first (the hammer bouncing).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SecondHit {
    pub delay_s: f64,
    /// Its peak as a fraction of the first.
    pub fraction: f64,
}

/// One hammer test: where and how hard the beam was struck, and how the
/// record was sampled and saved.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HammerTest {
    /// Relative to the raw-data directory; `.csv` or `.mcap`.
    pub file: String,
    pub impact_m: f64,
    pub sample_rate_hz: f64,
    pub duration_s: f64,
    /// Record time before the impact (Figure 5-2's noise before the pulse).
    pub pre_trigger_s: f64,
    pub peak_n: f64,
    /// Contact time of the pulse.
    pub pulse_s: f64,
    #[serde(default)]
    pub second_hit: Option<SecondHit>,
    /// Standard deviation of the force channel's noise.
    pub force_noise_n: f64,
    /// Standard deviation of the sensor channel's noise.
    pub sensor_noise_v: f64,
}

/// The analyzer's frequency grid.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, tag = "kind", rename_all = "snake_case")]
pub enum Grid {
    /// An FFT measurement: `lines` lines from `start_hz` over `span_hz`
    /// (`lines + 1` points, as the analyzer displays them).
    Fft {
        start_hz: f64,
        span_hz: f64,
        lines: usize,
    },
    /// A logarithmic swept sine.
    Swept {
        start_hz: f64,
        stop_hz: f64,
        points: usize,
    },
}

impl Grid {
    fn frequencies(&self) -> Vec<f64> {
        match *self {
            Grid::Fft {
                start_hz,
                span_hz,
                lines,
            } => (0..=lines)
                .map(|k| start_hz + span_hz * k as f64 / lines as f64)
                .collect(),
            Grid::Swept {
                start_hz,
                stop_hz,
                points,
            } => {
                let r = (stop_hz / start_hz).powf(1.0 / (points - 1) as f64);
                (0..points).map(|k| start_hz * r.powi(k as i32)).collect()
            }
        }
    }
}

/// The file format an analyzer measurement is saved in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LabFormat {
    /// HP SDF, complex f32 (the analyzer's own save).
    Sdf,
    /// UFF 58, ASCII, complex double.
    Uff,
    /// UFF 58b, little-endian binary, complex single.
    UffBinary,
    /// The HP ASCII export of the dB-magnitude display (`.TXT` + `.X`).
    HpAsciiDb,
    /// CSV `freq_hz,re,im`.
    Csv,
}

/// One analyzer measurement.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Measurement {
    pub file: String,
    pub role: Role,
    pub format: LabFormat,
    pub grid: Grid,
    /// Relative standard deviation of the complex measurement noise.
    pub noise: f64,
    /// Standard deviation of the additive noise floor, V/V.
    pub floor: f64,
    /// An exponential window on the measurement (SDF only, which records
    /// it): every mode decays faster by 1/τ.
    #[serde(default)]
    pub exponential_window_s: Option<f64>,
}

/// The design model and the pair that drives the measured loop: what the
/// pipeline's config says the beam is.
#[derive(Debug, Clone, PartialEq)]
pub struct Nominal {
    pub beam: BeamConfig,
    pub piezo: PiezoConfig,
}

/// What the closed-loop experiment was designed for.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DesignedGain {
    /// `‖T‖∞` of the nominal open loop, V/V.
    pub open_loop_norm: f64,
    /// The bound `γ0 = B0ᵀD⁻¹B0` of the nominal open loop, V/V.
    pub open_loop_bound: f64,
    /// `γ = (1 − reduction)·‖T‖∞`.
    pub gamma: f64,
    /// `G = 1/γ − 1/γ0` (eq. 8.12 for one pair).
    pub gain: f64,
}

/// The generated lab: files to write under `raw_data/`, and the
/// `[[hammer]]` and `[[response]]` entries that describe them.
#[derive(Debug, Clone)]
pub struct VirtualLab {
    pub files: Vec<(String, Vec<u8>)>,
    pub hammer: Vec<HammerConfig>,
    pub hammer_point: Vec<HammerPoint>,
    pub response: Vec<response::ResponseConfig>,
    pub design: DesignedGain,
}

/// The lab's beam: its collocated loop (frequency and damping of each
/// mode, the pairs' modal inputs `bᵢ = Xᵢᵀ B0`), and the mass-normalised
/// shapes for point forces.
struct Plant {
    model: FemModel,
    shapes: faer::Mat<f64>,
    collocated: ModalLoop,
    /// `C_a`, N·m/V.
    moment_per_volt: f64,
}

impl Plant {
    fn new(
        model: FemModel,
        eigen: (Vec<f64>, faer::Mat<f64>),
        count: usize,
        b0: &faer::Mat<f64>,
        damping: &RayleighDamping,
        piezo: &PiezoConfig,
    ) -> Result<Self> {
        let (eigenvalues, shapes) = eigen;
        let count = count.min(eigenvalues.len());
        let shapes = shapes.subcols(0, count).to_owned();
        let omega: Vec<f64> = eigenvalues[..count]
            .iter()
            .map(|&l| l.max(0.0).sqrt())
            .collect();
        let collocated =
            ModalLoop::of_shapes(&omega, shapes.as_ref(), b0.as_ref(), |w| damping.ratio(w))?;
        let moment_per_volt = piezo.moment_per_volt(model.beam.config.thickness_m);
        Ok(Plant {
            model,
            shapes,
            collocated,
            moment_per_volt,
        })
    }

    fn modes(&self) -> &[Mode] {
        &self.collocated.modes
    }

    /// The first pair's modal input to mode `i`.
    fn input(&self, i: usize) -> f64 {
        self.collocated.input[(i, 0)]
    }

    /// `B0ᵀ (Ms² + Ds + K)⁻¹ B0`, N·m/V per N/V: slope difference per volt
    /// on the actuator, times `C_a`.
    fn collocated(&self, s: c64) -> c64 {
        self.collocated.receptance(s, 0, 0)
    }

    /// Each mode's shape at `x`.
    fn shape_at(&self, x: f64) -> Vec<f64> {
        let kept = self.shapes.as_ref().subcols(0, self.modes().len());
        self.model.field_at(kept, x)
    }
}

fn check(key: &str, v: f64, ok: bool, expected: &str) -> Result<()> {
    if ok && v.is_finite() {
        Ok(())
    } else {
        Err(Error::invalid(key, v, expected))
    }
}

impl Truth {
    /// Checks what the sections' own validation does not.
    fn validate(&self) -> Result<()> {
        self.damping.validate("damping")?;
        self.sensor_chain.validate("sensor_chain")?;
        let i = &self.instrument;
        check(
            "instrument.amplifier_gain",
            i.amplifier_gain,
            i.amplifier_gain > 0.0,
            "a positive gain",
        )?;
        check(
            "instrument.sensor_v_per_rad",
            i.sensor_v_per_rad,
            i.sensor_v_per_rad > 0.0,
            "a positive sensitivity",
        )?;
        let r = self.design.open_loop_norm_reduction;
        check(
            "design.open_loop_norm_reduction",
            r,
            r > 0.0 && r < 1.0,
            "a fraction between 0 and 1",
        )?;
        if self.modes == Some(0) {
            return Err(Error::invalid("modes", 0, "at least one mode"));
        }
        for (k, h) in self.hammer.iter().enumerate() {
            let key = |f: &str| format!("hammer[{k}].{f}");
            for (f, v) in [
                ("sample_rate_hz", h.sample_rate_hz),
                ("duration_s", h.duration_s),
                ("peak_n", h.peak_n),
                ("pulse_s", h.pulse_s),
            ] {
                check(&key(f), v, v > 0.0, "a positive number")?;
            }
            for (f, v) in [
                ("pre_trigger_s", h.pre_trigger_s),
                ("force_noise_n", h.force_noise_n),
                ("sensor_noise_v", h.sensor_noise_v),
            ] {
                check(&key(f), v, v >= 0.0, "a number ≥ 0")?;
            }
            check(
                &key("impact_m"),
                h.impact_m,
                (0.0..=self.beam.length_m).contains(&h.impact_m),
                "a point on the beam",
            )?;
            let samples = h.duration_s * h.sample_rate_hz;
            check(
                &key("duration_s"),
                h.duration_s,
                (16.0..=2e7).contains(&samples),
                "16 to 2e7 samples at the sample rate",
            )?;
            check(
                &key("pulse_s"),
                h.pulse_s,
                h.pulse_s * h.sample_rate_hz >= 4.0,
                "at least four samples of contact",
            )?;
        }
        if let Some(r) = &self.roving {
            self.validate_roving(r)?;
        }
        for (k, m) in self.response.iter().enumerate() {
            let key = |f: &str| format!("response[{k}].{f}");
            check(&key("noise"), m.noise, m.noise >= 0.0, "a number ≥ 0")?;
            check(&key("floor"), m.floor, m.floor >= 0.0, "a number ≥ 0")?;
            let ok = match m.grid {
                Grid::Fft {
                    start_hz,
                    span_hz,
                    lines,
                } => start_hz >= 0.0 && span_hz > 0.0 && (1..=32_000).contains(&lines),
                Grid::Swept {
                    start_hz,
                    stop_hz,
                    points,
                } => start_hz > 0.0 && stop_hz > start_hz && (2..=32_000).contains(&points),
            };
            if !ok {
                return Err(Error::invalid(
                    &key("grid"),
                    format!("{:?}", m.grid),
                    "a positive band and 1 to 32000 lines (2 to 32000 swept points)",
                ));
            }
            if m.exponential_window_s.is_some() && m.format != LabFormat::Sdf {
                return Err(Error::invalid(
                    &key("exponential_window_s"),
                    format!("{:?}", m.format),
                    "an SDF measurement (the only format that records the window)",
                ));
            }
        }
        Ok(())
    }
}

impl Truth {
    fn validate_roving(&self, r: &RovingTest) -> Result<()> {
        for (f, v) in [
            ("sample_rate_hz", r.sample_rate_hz),
            ("duration_s", r.duration_s),
            ("pulse_s", r.pulse_s),
            ("peak_n", r.peak_n),
            ("accel_range_m_s2", r.accel_range_m_s2),
        ] {
            check(&format!("roving.{f}"), v, v > 0.0, "a positive number")?;
        }
        for (f, v) in [
            ("pre_trigger_s", r.pre_trigger_s),
            ("force_noise_n", r.force_noise_n),
            ("accel_noise_m_s2", r.accel_noise_m_s2),
        ] {
            check(&format!("roving.{f}"), v, v >= 0.0, "a number ≥ 0")?;
        }
        let samples = r.duration_s * r.sample_rate_hz;
        check(
            "roving.duration_s",
            r.duration_s,
            (16.0..=2e7).contains(&samples),
            "16 to 2e7 samples",
        )?;
        check(
            "roving.pulse_s",
            r.pulse_s,
            r.pulse_s * r.sample_rate_hz >= 4.0,
            "at least four samples of contact",
        )?;
        let on_beam = |x: f64| (0.0..=self.beam.length_m).contains(&x);
        check(
            "roving.accelerometer_m",
            r.accelerometer_m,
            on_beam(r.accelerometer_m),
            "a point on the beam",
        )?;
        crate::error::count_in("roving.hits", r.hits, 1..=100)?;
        for (k, p) in r.points.iter().enumerate() {
            let ext = p.file.rsplit_once('.').map(|(_, e)| e.to_ascii_lowercase());
            if !matches!(ext.as_deref(), Some("lvm" | "tdms" | "mat" | "csv")) {
                return Err(Error::invalid(
                    &format!("roving.points[{k}].file"),
                    format!("{:?}", p.file),
                    "a file ending .lvm, .tdms, .mat or .csv",
                ));
            }
            check(
                &format!("roving.points[{k}].impact_m"),
                p.impact_m,
                on_beam(p.impact_m),
                "a point on the beam",
            )?;
            let hits = p
                .double_hit
                .map(|d| d.hit)
                .into_iter()
                .chain(p.overload_hit);
            for h in hits {
                crate::error::count_in(&format!("roving.points[{k}] hit"), h, 1..=r.hits)?;
            }
        }
        Ok(())
    }
}

/// The gain the nominal model prescribes: `γ = (1 − r)·‖T‖∞` and, for one
/// pair, `G = 1/γ − 1/γ0` with `γ0 = g·Σ bᵢ²/(2ζᵢωᵢ)`, the bound `B0ᵀD⁻¹B0`
/// in modal coordinates, where `T(s) = g·s·B0ᵀ(Ms² + Ds + K)⁻¹B0` and `g`
/// is the loop's instrument gain (amplifier, sensor and differentiator).
fn designed_gain(plant: &Plant, loop_gain: f64, reduction: f64) -> Result<DesignedGain> {
    let t = |w: f64| (plant.collocated(c64::new(0.0, w)) * c64::new(0.0, w) * loop_gain).norm();
    let bound = loop_gain * plant.collocated.bound_matrix()?[(0, 0)];
    // |T| peaks within a few half-power bandwidths of a resonance: scan
    // each and polish the best point by golden section.
    let mut norm = 0.0f64;
    for m in plant.modes() {
        let half = 5.0 * m.zeta.max(1e-4) * m.omega;
        let (lo, hi) = ((m.omega - half).max(1e-3 * m.omega), m.omega + half);
        let grid = |k: usize| lo + (hi - lo) * k as f64 / 400.0;
        let best = (0..=400)
            .max_by(|&a, &b| t(grid(a)).total_cmp(&t(grid(b))))
            .unwrap_or(0);
        let bracket = (grid(best.saturating_sub(1)), grid((best + 1).min(400)));
        let at = |w: f64| Ok::<_, std::convert::Infallible>(t(w));
        let done = |a: f64, b: f64| b - a <= 4.0 * f64::EPSILON * (0.5 * (a + b)).abs();
        let Ok(peak) = crate::search::golden_max(at, bracket, done, 80);
        norm = norm.max(t(peak.midpoint()));
    }
    if !(norm.is_finite() && norm > 0.0 && bound.is_finite()) {
        return Err(Error::numerical(
            "virtual lab design",
            format!(
                "open-loop norm {norm}, bound {bound}: the nominal loop needs damping and a pair that moves some mode"
            ),
        ));
    }
    let gamma = (1.0 - reduction) * norm;
    Ok(DesignedGain {
        open_loop_norm: norm,
        open_loop_bound: bound,
        gamma,
        gain: 1.0 / gamma - 1.0 / bound,
    })
}

/// The truth beam with its bonded pairs, damped, after checking the truth.
fn truth_plant(truth: &Truth) -> Result<Plant> {
    truth.validate()?;
    let truth_model = fem::run(&truth.beam)?;
    let b0 = piezo::forcing(&truth_model, &truth.piezo)?;
    let eigen = piezo::bonded_modes(&truth_model, &truth.piezo, usize::MAX)?;
    Plant::new(
        truth_model,
        eigen,
        truth.modes.unwrap_or(usize::MAX),
        &b0,
        &truth.damping,
        &truth.piezo,
    )
}

/// Runs the virtual lab.
pub fn generate(truth: &Truth, nominal: &Nominal) -> Result<VirtualLab> {
    let plant = truth_plant(truth)?;
    let inst = truth.instrument;
    // Sensor volts per N·m/V of `B0ᵀq`, and the whole analyzer-to-analyzer gain.
    let sensor = inst.sensor_v_per_rad / plant.moment_per_volt;
    let gain = inst.amplifier_gain * sensor;
    let measured = |s: c64| plant.collocated(s) * gain * truth.sensor_chain.response(s);

    let nominal_model = fem::run(&nominal.beam)?;
    let nb0 = piezo::forcing(&nominal_model, &nominal.piezo)?;
    // The dense reference, as when the shipped files were made: the lab's
    // designer is part of what generates them, and `auto` may change.
    let reference = ModalConfig {
        solver: modal::Solver::Dense,
        ..ModalConfig::default()
    };
    let ne = modal::run(&nominal_model, &reference)?;
    let design_plant = Plant::new(
        nominal_model,
        (ne.eigenvalues.clone(), ne.shapes.clone()),
        usize::MAX,
        &nb0,
        &truth.damping,
        &nominal.piezo,
    )?;
    // The designer knows the loop gain from the open-loop fit; in the
    // nominal model's units it is the amplifier and sensor gain over the
    // nominal C_a, times the differentiator's k.
    let k = truth.sensor_chain.differentiator.map_or(1.0, |d| d.gain_s);
    let design_loop_gain =
        inst.amplifier_gain * inst.sensor_v_per_rad / design_plant.moment_per_volt * k;
    let design = designed_gain(
        &design_plant,
        design_loop_gain,
        truth.design.open_loop_norm_reduction,
    )?;

    let mut files = Vec::new();
    let mut hammer = Vec::new();
    for h in &truth.hammer {
        let mut noise = SplitMix64::named(truth.seed, &h.file);
        let cfg = HammerConfig {
            responses: vec![ResponseColumn {
                column: "sensor_V".into(),
                unit: "V".into(),
                measures: Measures::Sensor,
                at_m: None,
            }],
            ..HammerConfig::new(&h.file, h.impact_m)
        };
        let record = hammer_record(&plant, h, sensor, &mut noise);
        let bytes = if h.file.to_ascii_lowercase().ends_with(".mcap") {
            let rec = Recording {
                name: h.file.clone(),
                time_s: record.time_s.clone(),
                channels: vec![
                    Channel {
                        name: "force_N".into(),
                        unit: "N".into(),
                        values: record.force_n.clone(),
                    },
                    Channel {
                        name: "sensor_V".into(),
                        unit: "V".into(),
                        values: record.responses[0].values.clone(),
                    },
                ],
            };
            // LZ4 chunks, as the shipped recording has them: `synth --check`
            // compares bytes, and the readers' LZ4 path stays in use.
            encode_mcap(&rec, mcap::Compression::Lz4)
                .map_err(|e| Error::numerical("MCAP encoding", e.to_string()))?
        } else {
            crate::formats::hammer::write_csv(&cfg, &record)?
        };
        files.push((h.file.clone(), bytes));
        hammer.push(cfg);
    }

    let mut responses = Vec::new();
    for m in &truth.response {
        let mut noise = SplitMix64::named(truth.seed, &m.file);
        let freq = m.grid.frequencies();
        let window = m.exponential_window_s.map(|tau| 1.0 / tau);
        let values: Vec<c64> = freq
            .iter()
            .map(|&f| {
                let s = jw(f);
                // An exponential window multiplies the impulse response by
                // e^(−t/τ): the response is seen at s + 1/τ.
                let seen = window.map_or(s, |d| s + d);
                let open = measured(seen);
                let h = match m.role {
                    Role::OpenLoop => open,
                    Role::ClosedLoop => open / (open * design.gain + 1.0),
                };
                let mult = c64::new(noise.normal_positive(), noise.normal_positive())
                    * (m.noise / 2f64.sqrt());
                let add = c64::new(noise.normal_positive(), noise.normal_positive())
                    * (m.floor / 2f64.sqrt());
                // The analyzer keeps single precision.
                let v = h * (mult + 1.0) + add;
                c64::new(f64::from(v.re as f32), f64::from(v.im as f32))
            })
            .collect();
        let gain = (m.role == Role::ClosedLoop).then_some(design.gain);
        let mut cfg = response::ResponseConfig::new(&m.file, m.role);
        cfg.gain = gain;
        cfg.quantity = Some("sensor V / drive V (through the sensor chain)".into());
        match m.format {
            LabFormat::Sdf => files.push((m.file.clone(), sdf_file(m, &freq, &values)?)),
            LabFormat::Uff | LabFormat::UffBinary => files.push((
                m.file.clone(),
                uff::write(&[uff_function(m, &freq, &values)])?,
            )),
            LabFormat::HpAsciiDb => {
                let db: Vec<f64> = values.iter().map(|v| 20.0 * v.norm().log10()).collect();
                let (txt, x) = response::write_hp_ascii(&freq, &db)?;
                files.push((m.file.clone(), txt));
                files.push((response::x_file(&m.file), x));
                cfg.holds = Some(response::RealTrace::DbMagnitude);
            }
            LabFormat::Csv => {
                let v = ResponseValues::Complex {
                    re: values.iter().map(|v| v.re).collect(),
                    im: values.iter().map(|v| v.im).collect(),
                };
                files.push((m.file.clone(), response::write_csv(&freq, &v)?));
            }
        }
        responses.push(cfg);
    }
    let mut hammer_point = Vec::new();
    if let Some(r) = &truth.roving {
        let seen = roving_paths(&plant, r)?;
        for (p, path) in r.points.iter().zip(&seen.paths) {
            let (entry, written) = roving_point(&seen.beam.modes, path, r, p, truth.seed)?;
            files.extend(written);
            hammer_point.push(entry);
        }
    }
    Ok(VirtualLab {
        files,
        hammer,
        hammer_point,
        response: responses,
        design,
    })
}

/// The accelerometer channel of a roving test.
const ACCEL: &str = "accel_m_s2";

/// The roving test as the truth has it, to check what the pipeline
/// estimates from its files: the truth beam's loop on the modes the
/// simulation's fine grid resolves (below 0.45 of its rate, 32 times the
/// sampling rate; the anti-alias filter, the same on both channels, takes
/// the higher ones' lines out but leaves their static share in the band,
/// as on a real beam), and each point's path from hammer to accelerometer.
pub struct RovingTruth {
    pub beam: ModalLoop,
    pub paths: Vec<crate::dynamics::PointPath>,
}

impl RovingTruth {
    /// Point `k`'s accelerance at `s`, m/s² per N.
    pub fn accelerance(&self, k: usize, s: c64) -> Result<c64> {
        self.beam.point_frf(&self.paths[k], s)
    }
}

/// The truth of `truth`'s roving test, if it has one.
pub fn roving_truth(truth: &Truth) -> Result<Option<RovingTruth>> {
    let Some(r) = &truth.roving else {
        return Ok(None);
    };
    let plant = truth_plant(truth)?;
    Ok(Some(roving_paths(&plant, r)?))
}

fn roving_paths(plant: &Plant, r: &RovingTest) -> Result<RovingTruth> {
    let kept = plant
        .modes()
        .iter()
        .take_while(|m| m.omega < 2.0 * PI * 0.45 * r.sample_rate_hz * OVERSAMPLING as f64)
        .count();
    let beam = ModalLoop::new(
        plant.modes()[..kept].to_vec(),
        plant.collocated.input.subrows(0, kept).to_owned(),
    )?;
    let sensor = plant.shape_at(r.accelerometer_m);
    let paths = r
        .points
        .iter()
        .map(|p| crate::dynamics::PointPath {
            force: plant.shape_at(p.impact_m)[..kept].to_vec(),
            sensor: sensor[..kept].to_vec(),
            motion: crate::dynamics::Motion::Acceleration,
        })
        .collect();
    Ok(RovingTruth { beam, paths })
}

/// How many steps of the roving test's simulation make one sample.
const OVERSAMPLING: usize = 32;

/// The roving test's anti-alias filter, on force and acceleration alike:
/// twelve poles at 0.35 of the sampling rate, 73 dB down at `fs − 600 Hz`,
/// the highest line that folds onto the band. The same filter on both
/// channels cancels in an FRF, so the truth's FRF is the beam's alone; an
/// eight-pole filter at 0.45 `fs` is only 31 dB down there, which leaves
/// 0.5 % of folded response at 600 Hz.
fn anti_alias(r: &RovingTest) -> crate::dynamics::Butterworth {
    crate::dynamics::Butterworth {
        order: 12,
        cutoff_hz: 0.35 * r.sample_rate_hz,
    }
}

/// Files to write: name and bytes.
type Files = Vec<(String, Vec<u8>)>;

/// One roving point's hits, as the files the lab saves and the
/// `[[hammer_point]]` entry that reads them.
/// `modes` are those the accelerometer sees and `path` the point's.
fn roving_point(
    modes: &[Mode],
    path: &crate::dynamics::PointPath,
    r: &RovingTest,
    p: &RovingPoint,
    seed: u64,
) -> Result<(HammerPoint, Files)> {
    let mut noise = SplitMix64::named(seed, &p.file);
    let dt = 1.0 / r.sample_rate_hz;
    let n = (r.duration_s * r.sample_rate_hz).round() as usize;
    let weights: Vec<f64> = path
        .force
        .iter()
        .zip(&path.sensor)
        .map(|(a, s)| a * s)
        .collect();
    let mut hits = Vec::with_capacity(r.hits);
    for k in 1..=r.hits {
        let overload = p.overload_hit == Some(k);
        let peak = r.peak_n * (0.8 + 0.1 * k as f64) * if overload { 20.0 } else { 1.0 };
        let bounce = p.double_hit.filter(|d| d.hit == k);
        let pulse = |t: f64, start: f64, peak: f64| contact_force(t - start, r.pulse_s, peak);
        let force_at = |t: f64| {
            pulse(t, r.pre_trigger_s, peak)
                + bounce.map_or(0.0, |b| {
                    pulse(t, r.pre_trigger_s + b.delay_s, peak * b.fraction)
                })
        };
        // The beam answers the continuous force, not one straight between
        // the converter's samples: simulated on a grid OVERSAMPLING times
        // as fine, the straight-line hold's loss `sinc²(fΔt/OVERSAMPLING)`
        // is 3e-4 at 600 Hz sampled at 2048 Hz (a quarter on the samples'
        // own grid). Both channels then pass the same anti-alias filter
        // before they are sampled, as in any analyzer: without it the
        // pulse's spectrum above Nyquist folds into the force's band (8 %
        // of the FRF at 400 Hz for a 3 ms tip at 2048 Hz).
        let h = dt / OVERSAMPLING as f64;
        let fine: Vec<f64> = (0..n * OVERSAMPLING)
            .map(|i| force_at(i as f64 * h))
            .collect();
        let motion = crate::dynamics::Motion::Acceleration;
        let accel = crate::dynamics::duhamel::point_motion(modes, &weights, motion, h, &fine);
        let filter = anti_alias(r);
        let sampled = |x: &[f64]| -> Vec<f64> {
            filter
                .filtered(h, x)
                .into_iter()
                .step_by(OVERSAMPLING)
                .collect()
        };
        let (clean, accel) = (sampled(&fine), sampled(&accel));
        let force: Vec<f64> = clean
            .iter()
            .map(|f| adc(f + r.force_noise_n * noise.normal_positive(), FORCE_RANGE_N))
            .collect();
        let accel: Vec<f64> = accel
            .iter()
            .map(|a| {
                adc(
                    a + r.accel_noise_m_s2 * noise.normal_positive(),
                    r.accel_range_m_s2,
                )
            })
            .collect();
        hits.push((force, accel));
    }
    let response = ResponseColumn {
        column: ACCEL.into(),
        unit: "m/s^2".into(),
        measures: Measures::Acceleration,
        at_m: Some(r.accelerometer_m),
    };
    let entry = |files: Vec<String>| HammerPoint {
        name: p.name.clone(),
        impact_m: p.impact_m,
        files,
        time_column: "time_s".into(),
        force_column: "force_N".into(),
        force_unit: "N".into(),
        force_n_per_unit: None,
        responses: vec![response.clone()],
        time_tolerance: 0.01,
    };
    if p.file.to_ascii_lowercase().ends_with(".lvm") {
        let channel = |name: &str, unit: &str, values: Vec<f64>| crate::formats::lvm::LvmChannel {
            name: name.into(),
            unit: unit.into(),
            x0: 0.0,
            delta_x: dt,
            x: None,
            values,
        };
        let segments: Vec<_> = hits
            .into_iter()
            .map(|(f, a)| crate::formats::lvm::LvmSegment {
                line: 0,
                channels: vec![channel("force_N", "N", f), channel(ACCEL, "m/s^2", a)],
                skipped: Vec::new(),
            })
            .collect();
        // Seven significant digits, as an acquisition prints them.
        let bytes = crate::formats::lvm::write(&segments, true, 7)?;
        return Ok((entry(vec![p.file.clone()]), vec![(p.file.clone(), bytes)]));
    }
    let record = |file: &str, (force, accel): (Vec<f64>, Vec<f64>)| HammerRecord {
        file: file.to_owned(),
        impact_m: p.impact_m,
        start_s: 0.0,
        interval_s: dt,
        time_s: (0..n).map(|i| i as f64 * dt).collect(),
        force_n: force,
        responses: vec![Signal {
            name: ACCEL.into(),
            unit: "m/s^2".into(),
            measures: Measures::Acceleration,
            at_m: Some(r.accelerometer_m),
            values: accel,
        }],
    };
    let name = p.file.to_ascii_lowercase();
    if name.ends_with(".tdms") || name.ends_with(".mat") {
        let records: Vec<HammerRecord> = hits.into_iter().map(|h| record(&p.file, h)).collect();
        let cfg = entry(vec![]).hit(&p.file);
        let bytes = if name.ends_with(".tdms") {
            crate::formats::hammer::write_tdms(&cfg, &records)?
        } else {
            crate::formats::hammer::write_mat(&cfg, &records)?
        };
        return Ok((entry(vec![p.file.clone()]), vec![(p.file.clone(), bytes)]));
    }
    let (stem, ext) = p.file.rsplit_once('.').unwrap_or((&p.file, "csv"));
    let mut written = Vec::new();
    for (k, hit) in hits.into_iter().enumerate() {
        let file = format!("{stem}_hit{}.{ext}", k + 1);
        let cfg = entry(vec![]).hit(&file);
        let bytes = crate::formats::hammer::write_csv(&cfg, &record(&file, hit))?;
        written.push((file, bytes));
    }
    let files = written.iter().map(|(f, _)| f.clone()).collect();
    Ok((entry(files), written))
}

/// Input ranges of the acquisition channels (±): the hammer's force and
/// the PZT sensor's voltage.
const FORCE_RANGE_N: f64 = 500.0;
const SENSOR_RANGE_V: f64 = 10.0;

/// A 24-bit converter over `±range`: the value rounded to its step,
/// clipped at the range's ends. Quantising as an instrument does also
/// keeps the files' bytes the same wherever they are generated: a
/// last-bit difference in the simulation (another CPU's vector kernels)
/// changes a quantised value only if it sits on a step's edge.
fn adc(v: f64, range: f64) -> f64 {
    let step = 2.0 * range / f64::from(1u32 << 24);
    (v / step)
        .round()
        .clamp(-(1 << 23) as f64, ((1 << 23) - 1) as f64)
        * step
}

/// A hammer tip's contact force `t` after contact, for a pulse of width
/// `pulse_s`: a half-sine that rises a little faster than it falls.
fn contact_force(t: f64, pulse_s: f64, peak: f64) -> f64 {
    let u = t / pulse_s;
    if (0.0..=1.0).contains(&u) {
        peak * (PI * u.powf(0.85)).sin()
    } else {
        0.0
    }
}

/// A hammer record: the pulse (with its second hit) and the sensor's
/// response to it, each with its channel noise.
fn hammer_record(
    plant: &Plant,
    h: &HammerTest,
    sensor: f64,
    noise: &mut SplitMix64,
) -> HammerRecord {
    let dt = 1.0 / h.sample_rate_hz;
    let n = (h.duration_s * h.sample_rate_hz).round() as usize;
    let time_s: Vec<f64> = (0..n).map(|k| k as f64 * dt).collect();
    let pulse = |t: f64, start: f64, peak: f64| contact_force(t - start, h.pulse_s, peak);
    let clean: Vec<f64> = time_s
        .iter()
        .map(|&t| {
            let first = pulse(t, h.pre_trigger_s, h.peak_n);
            let second = h.second_hit.map_or(0.0, |s| {
                pulse(t, h.pre_trigger_s + s.delay_s, h.peak_n * s.fraction)
            });
            first + second
        })
        .collect();
    let at = plant.shape_at(h.impact_m);
    let mut response = vec![0.0; n];
    for (i, mode) in plant.modes().iter().enumerate() {
        let step = RampStep::new(*mode, dt);
        let scale = at[i] * plant.input(i) * sensor;
        let mut s = [0.0, 0.0];
        // The mode's response to the force itself, scaled by how much the
        // impact point moves it and how much the sensor sees it.
        for k in 1..n {
            s = step.advance(s, clean[k - 1], clean[k]);
            response[k] += scale * s[0];
        }
    }
    let force_n = clean
        .iter()
        .map(|f| adc(f + h.force_noise_n * noise.normal_positive(), FORCE_RANGE_N))
        .collect();
    let sensor_v = response
        .iter()
        .map(|v| {
            adc(
                v + h.sensor_noise_v * noise.normal_positive(),
                SENSOR_RANGE_V,
            )
        })
        .collect();
    HammerRecord {
        file: h.file.clone(),
        impact_m: h.impact_m,
        start_s: 0.0,
        interval_s: dt,
        time_s,
        force_n,
        responses: vec![Signal {
            name: "sensor_V".into(),
            unit: "V".into(),
            measures: Measures::Sensor,
            at_m: None,
            values: sensor_v,
        }],
    }
}

fn volt_unit() -> sdf::Unit {
    // kg·m²·s⁻³·A⁻¹.
    sdf::Unit {
        label: "V".into(),
        factor: 1.0,
        exponents: [1, 2, -3, -1, 0, 0, 0, 0],
    }
}

/// An SDF file as the 35670A saves a frequency response: two channels
/// (drive and sensor), one complex f32 trace Ch2/Ch1.
fn sdf_file(m: &Measurement, freq: &[f64], values: &[c64]) -> Result<Vec<u8>> {
    let swept = matches!(m.grid, Grid::Swept { .. });
    let window = sdf::Window {
        // Swept sine needs no window; FFT measurements use Hann, or the
        // exponential window where the truth asks for one.
        kind: if swept {
            0
        } else if m.exponential_window_s.is_some() {
            5
        } else {
            1
        },
        correction_mode: 0,
        bandwidth: if swept { 0.0 } else { 1.5 },
        time_constant_s: m.exponential_window_s.unwrap_or(0.0) as f32,
        truncation: 0.0,
        wide_band_correction: 1.0,
        narrow_band_correction: 1.0,
    };
    let channel = |label: &str| sdf::ChannelHeader {
        label: label.into(),
        module_id: String::new(),
        serial: String::new(),
        window: window.clone(),
        range: 1.0,
        overloaded: false,
        engineering_unit: volt_unit(),
        volts_per_unit: 1.0,
        scale: 1.0,
        offset: 0.0,
    };
    let (center, span) = (
        0.5 * (freq[0] + freq[freq.len() - 1]),
        freq[freq.len() - 1] - freq[0],
    );
    let file = sdf::SdfFile {
        file: sdf::FileHeader {
            revision: 3,
            application: 10,
            year: 2026,
            month_day: 1214,
            hour_minute: 1000,
            application_version: "A.03.00".into(),
            counts: sdf::RecordCounts {
                data: 1,
                vector: 1,
                channel: 2,
                unique: 0,
                scan: 0,
                xdata: 0,
            },
        },
        measurement: sdf::MeasurementHeader {
            block_size: 0,
            zoom: false,
            start_index: 0,
            stop_index: (freq.len() - 1) as i16,
            average_type: 0,
            average_count: 1,
            title: format!("virtual lab {}", m.file),
            center_hz: center,
            span_hz: span,
            sweep_hz: 0.0,
            measurement_type: if swept { 2 } else { 0 },
        },
        channels: vec![channel("Ch1 drive"), channel("Ch2 PZT sensor")],
        traces: vec![sdf::Trace {
            title: "Freq Resp 2/1".into(),
            domain: 0,
            data_type: 4,
            x_unit: sdf::Unit {
                label: "Hz".into(),
                factor: 1.0,
                exponents: [0, 0, -1, 0, 0, 0, 0, 0],
            },
            y_unit: sdf::Unit {
                label: "V/V".into(),
                factor: 1.0,
                exponents: [0; 8],
            },
            x: freq.to_vec(),
            re: values.iter().map(|v| v.re).collect(),
            im: Some(values.iter().map(|v| v.im).collect()),
            vector: sdf::VectorHeader {
                channels: [1, 0],
                powers: [48, -48],
            },
            exponential_window_s: m.exponential_window_s,
        }],
    };
    let abscissa = if swept {
        sdf::Abscissa::Logarithmic
    } else {
        sdf::Abscissa::Linear
    };
    sdf::write(&file, abscissa, true)
}

/// A dataset 58 frequency response function: sensor over drive.
fn uff_function(m: &Measurement, freq: &[f64], values: &[c64]) -> uff::Function {
    let binary = m.format == LabFormat::UffBinary;
    let axis = uff::AxisInfo::plain;
    uff::Function {
        ids: vec![
            format!("virtual lab {}", m.file),
            "sensor V / drive V".into(),
            "2026-12-14".into(),
            "NONE".into(),
            "NONE".into(),
        ],
        function_type: 4,
        response: ("PZT".into(), 2, 1),
        reference: ("DRIVE".into(), 1, 1),
        ordinate_type: if binary { 5 } else { 6 },
        even: matches!(m.grid, Grid::Fft { .. }),
        abscissa: axis(18, "Frequency", "Hz"),
        numerator: axis(1, "PZT sensor", "V"),
        denominator: axis(1, "Drive", "V"),
        x: freq.to_vec(),
        re: values.iter().map(|v| v.re).collect(),
        im: Some(values.iter().map(|v| v.im).collect()),
        binary,
        line: 0,
        si_factors: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::formats::hammer;
    use faer::linalg::solvers::Solve;

    static TRUTH: &str = include_str!("../../../raw_data/virtual_lab/truth.toml");

    fn truth() -> Truth {
        toml::from_str(TRUTH).unwrap()
    }

    fn nominal() -> Nominal {
        Nominal {
            beam: BeamConfig::paper(20),
            piezo: PiezoConfig::pzt5a_at_root(),
        }
    }

    /// The shipped truth with short hammer records, so tests stay quick.
    fn quick() -> Truth {
        let mut t = truth();
        for h in &mut t.hammer {
            h.duration_s = 0.12;
        }
        t
    }

    fn raw(lab: &VirtualLab) -> impl Fn(&str) -> Vec<u8> + '_ {
        |name: &str| {
            lab.files
                .iter()
                .find(|(n, _)| n == name)
                .map(|(_, b)| b.clone())
                .unwrap_or_default()
        }
    }

    #[test]
    fn every_file_is_read_back_by_the_pipeline_readers() {
        let truth = quick();
        let lab = generate(&truth, &nominal()).unwrap();
        assert_eq!(lab.hammer.len(), 3);
        for (h, test) in lab.hammer.iter().zip(&truth.hammer) {
            let r = hammer::read(h, &raw(&lab)(&h.file)).unwrap();
            assert_eq!(r.responses[0].name, "sensor_V");
            // The sampled pulse's top is within 1 % of the truth's peak.
            let peak = r.force_n.iter().cloned().fold(f64::MIN, f64::max);
            crate::assert_close!(peak, test.peak_n, rel = 0.01, "{}: {peak}", h.file);
        }
        let formats: std::collections::BTreeSet<_> = lab
            .response
            .iter()
            .map(|c| c.format().unwrap())
            .map(|f| format!("{f:?}"))
            .collect();
        assert_eq!(formats.len(), 4, "SDF, UFF, HP ASCII and CSV: {formats:?}");
        for c in &lab.response {
            let r = response::read(c, &raw(&lab)).unwrap();
            assert!(r.freq_hz.len() >= 401, "{}", c.file);
            assert_eq!(r.gain.is_some(), c.role == Role::ClosedLoop);
            assert!(r.magnitude_db().unwrap().iter().all(|v| v.is_finite()));
        }
        let expwin = lab
            .response
            .iter()
            .find(|c| c.file.ends_with("expwin.dat"))
            .unwrap();
        assert_eq!(
            response::read(expwin, &raw(&lab))
                .unwrap()
                .exponential_window_s,
            Some(1.0)
        );
    }

    #[test]
    fn the_double_hit_is_where_the_truth_put_it_and_only_there() {
        let lab = generate(&quick(), &nominal()).unwrap();
        let cfg = crate::dynamics::duhamel::ImpactConfig::default();
        for (h, test) in lab.hammer.iter().zip(&quick().hammer) {
            let r = hammer::read(h, &raw(&lab)(&h.file)).unwrap();
            let i = crate::dynamics::duhamel::find_impact(&h.file, &r.force_n, &cfg).unwrap();
            let onset_s = i.onset as f64 * r.interval_s;
            crate::assert_close!(
                onset_s,
                test.pre_trigger_s,
                abs = 2.0 * r.interval_s,
                "{}: {onset_s}",
                h.file
            );
            assert!(!i.overloaded, "{}", h.file);
            match test.second_hit {
                Some(s) => {
                    assert_eq!(i.second_hits.len(), 1, "{}", h.file);
                    let at = i.second_hits[0].0 as f64 * r.interval_s;
                    crate::assert_close!(
                        at,
                        test.pre_trigger_s + s.delay_s,
                        abs = 2.0 * r.interval_s
                    );
                }
                None => assert!(i.second_hits.is_empty(), "{}: {:?}", h.file, i.second_hits),
            }
        }
    }

    #[test]
    fn files_are_reproducible_and_each_has_its_own_noise_stream() {
        let t = quick();
        let (a, b) = (
            generate(&t, &nominal()).unwrap(),
            generate(&t, &nominal()).unwrap(),
        );
        assert_eq!(a.files, b.files, "same truth, same bytes");
        // Dropping a measurement leaves every other file as it was.
        let mut fewer = t.clone();
        fewer.response.remove(0);
        let c = generate(&fewer, &nominal()).unwrap();
        for (name, bytes) in &c.files {
            assert_eq!(
                Some(bytes),
                a.files.iter().find(|(n, _)| n == name).map(|(_, b)| b),
                "{name}"
            );
        }
        let mut reseeded = t.clone();
        reseeded.seed += 1;
        let d = generate(&reseeded, &nominal()).unwrap();
        for (x, y) in a.files.iter().zip(&d.files) {
            // Only the HP export's abscissa file holds no noise.
            assert_eq!(
                x.1 == y.1,
                x.0.ends_with(".X"),
                "a new seed, new noise: {}",
                x.0
            );
        }
    }

    /// The truth with every noise source off.
    fn noiseless() -> Truth {
        let mut t = quick();
        for m in &mut t.response {
            m.noise = 0.0;
            m.floor = 0.0;
        }
        for h in &mut t.hammer {
            h.force_noise_n = 0.0;
            h.sensor_noise_v = 0.0;
            h.second_hit = None;
        }
        t
    }

    #[test]
    fn noiseless_traces_are_the_truth_plant_through_the_sensor_chain() {
        // An independent evaluation of the measured loop: the truth model's
        // matrices, solved directly at each frequency (no modal sum),
        // through the chain and the gains. On a 16-element truth, so that
        // the direct solve is itself accurate: its error grows as ε·cond(K),
        // that is as n⁴ (7e-10 here, 3e-8 at 40 elements, 1e-6 at 240).
        let mut t = noiseless();
        t.beam.elements = 16;
        let lab = generate(&t, &nominal()).unwrap();
        let model = fem::run(&t.beam).unwrap();
        let (dm, dk) = piezo::added_mass_and_stiffness(&model, &t.piezo).unwrap();
        let (m, k) = (
            model.mass.to_dense() + dm.to_dense(),
            model.stiffness.to_dense() + dk.to_dense(),
        );
        let d = &m * t.damping.alpha1_per_s + &k * t.damping.alpha2_s;
        let b0 = piezo::forcing(&model, &t.piezo).unwrap();
        let ca = t.piezo.moment_per_volt(t.beam.thickness_m);
        let gain = t.instrument.amplifier_gain * t.instrument.sensor_v_per_rad / ca;
        let direct = |f: f64| {
            let s = jw(f);
            let n = m.nrows();
            let a = faer::Mat::<c64>::from_fn(n, n, |i, j| {
                s * s * m[(i, j)] + s * d[(i, j)] + c64::new(k[(i, j)], 0.0)
            });
            let rhs = faer::Mat::<c64>::from_fn(n, 1, |i, _| c64::new(b0[(i, 0)], 0.0));
            let x = a.partial_piv_lu().solve(&rhs);
            let y: c64 = (0..n).map(|i| x[(i, 0)] * b0[(i, 0)]).sum();
            y * gain * t.sensor_chain.response(s)
        };
        let cfg = lab
            .response
            .iter()
            .find(|c| c.file == "analyzer/open_loop.csv")
            .unwrap();
        let r = response::read(cfg, &raw(&lab)).unwrap();
        let ResponseValues::Complex { re, im } = &r.values else {
            panic!("complex")
        };
        // The modal sum over all modes is the direct solve, to the latter's
        // rounding.
        let mut worst = 0.0f64;
        for i in (0..r.freq_hz.len()).step_by(7) {
            let h = direct(r.freq_hz[i]);
            worst = worst.max((c64::new(re[i], im[i]) - h).norm() / h.norm());
        }
        // The stored trace is single precision: each part rounded to 2⁻²⁴
        // relative, so the complex value to √2·2⁻²⁴ = 8.4e-8.
        assert!(worst < 8.5e-8, "worst relative error {worst}");
        // The closed loop is the open loop with the applied gain fed back.
        let cl = lab
            .response
            .iter()
            .find(|c| c.file == "analyzer/closed_loop.csv")
            .unwrap();
        let g = cl.gain.unwrap();
        let rc = response::read(cl, &raw(&lab)).unwrap();
        let ResponseValues::Complex { re: cre, im: cim } = &rc.values else {
            panic!("complex")
        };
        for i in (0..r.freq_hz.len()).step_by(13) {
            let open = c64::new(re[i], im[i]);
            let expected = open / (open * g + 1.0);
            // Both traces are stored in single precision (8.4e-8 each), and
            // the open loop's error passes through 1/(1 + G·H).
            let through = (open * g + 1.0).inv().norm().max(1.0);
            let tol = 8.5e-8 * (1.0 + through) * expected.norm();
            assert!((c64::new(cre[i], cim[i]) - expected).norm() <= tol, "{i}");
        }
    }

    #[test]
    fn truth_differs_from_the_nominal_model_as_a_real_beam_does() {
        let t = truth();
        let truth_model = fem::run(&t.beam).unwrap();
        let (w, _) = piezo::bonded_modes(&truth_model, &t.piezo, usize::MAX).unwrap();
        let nominal_model = fem::run(&BeamConfig::paper(20)).unwrap();
        let n = modal::run(&nominal_model, &ModalConfig::default()).unwrap();
        for i in 0..5 {
            let shift = w[i].sqrt() / n.omega[i] - 1.0;
            assert!(
                (0.005..0.15).contains(&shift.abs()),
                "mode {}: {shift:+.3}",
                i + 1
            );
        }
    }

    #[test]
    fn hammer_response_is_the_modal_impulse_response_after_a_short_tap() {
        // A tap much shorter than the periods kept acts as an impulse of its
        // area I: each mode then rings as I·φᵢ(a)/ω_dᵢ·e^(−ζωt)·sin(ω_d t)
        // (eq. 6.2), seen by the sensor through bᵢ.
        let mut t = noiseless();
        t.modes = Some(3);
        let h = &mut t.hammer[0];
        h.sample_rate_hz = 2.0e6;
        h.pulse_s = 4e-6;
        h.duration_s = 0.05;
        h.pre_trigger_s = 1e-3;
        let h = h.clone();
        let model = fem::run(&t.beam).unwrap();
        let b0 = piezo::forcing(&model, &t.piezo).unwrap();
        let eigen = piezo::bonded_modes(&model, &t.piezo, usize::MAX).unwrap();
        let plant = Plant::new(model, eigen, 3, &b0, &t.damping, &t.piezo).unwrap();
        let sensor = t.instrument.sensor_v_per_rad / plant.moment_per_volt;
        let rec = hammer_record(&plant, &h, sensor, &mut SplitMix64(0));
        let dt = 1.0 / h.sample_rate_hz;
        let area: f64 = rec
            .force_n
            .windows(2)
            .map(|w| 0.5 * (w[0] + w[1]) * dt)
            .sum();
        let centroid: f64 = rec
            .force_n
            .iter()
            .zip(&rec.time_s)
            .map(|(f, t)| f * t * dt)
            .sum::<f64>()
            / area;
        let at = plant.shape_at(h.impact_m);
        let v = &rec.responses[0].values;
        let peak = v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        for k in (rec.time_s.len() / 4..rec.time_s.len()).step_by(5003) {
            let tau = rec.time_s[k] - centroid;
            let expected: f64 = plant
                .modes()
                .iter()
                .enumerate()
                .map(|(i, m)| {
                    let wd = m.omega * (1.0 - m.zeta * m.zeta).sqrt();
                    sensor * plant.input(i) * area * at[i] / wd
                        * (-m.zeta * m.omega * tau).exp()
                        * (wd * tau).sin()
                })
                .sum();
            // Half a 24-bit step of the ±10 V channel, and the O((ωh)²) of a
            // tap that lasts 8 samples.
            crate::assert_close!(
                v[k],
                expected,
                abs = SENSOR_RANGE_V / f64::from(1u32 << 24) + 1e-6 * peak,
                "t={}",
                rec.time_s[k]
            );
        }
    }

    #[test]
    fn the_designed_gain_meets_its_bound_on_the_design_model() {
        // §8.2: with G = 1/γ − 1/γ0 the closed loop's norm is at most γ.
        let t = truth();
        let lab = generate(&quick(), &nominal()).unwrap();
        let d = lab.design;
        assert!(d.open_loop_norm <= d.open_loop_bound, "the bound bounds");
        crate::assert_close!(d.gamma, 0.8 * d.open_loop_norm, abs = 1e-12 * d.gamma);
        crate::assert_close!(
            d.gain,
            (1.0 / d.gamma - 1.0 / d.open_loop_bound),
            abs = 1e-15
        );
        let model = fem::run(&nominal().beam).unwrap();
        let b0 = piezo::forcing(&model, &nominal().piezo).unwrap();
        let e = modal::run(&model, &ModalConfig::default()).unwrap();
        let plant = Plant::new(
            model,
            (e.eigenvalues, e.shapes),
            usize::MAX,
            &b0,
            &t.damping,
            &nominal().piezo,
        )
        .unwrap();
        let g = t.instrument.amplifier_gain * t.instrument.sensor_v_per_rad / plant.moment_per_volt
            * t.sensor_chain.differentiator.unwrap().gain_s;
        let mut worst = 0.0f64;
        for k in 0..200_000 {
            let w = 2.0 * PI * 5.0 * (1000.0f64).powf(k as f64 / 200_000.0);
            let open = plant.collocated(c64::new(0.0, w)) * c64::new(0.0, w) * g;
            worst = worst.max((open / (open * d.gain + 1.0)).norm());
        }
        assert!(
            worst <= d.gamma,
            "closed-loop peak {worst} above γ = {}",
            d.gamma
        );
        assert!(
            worst >= 0.5 * d.gamma,
            "and not absurdly far below: {worst}"
        );
    }

    #[test]
    fn noise_streams_are_standard_normal() {
        let mut n = SplitMix64::named(1, "a");
        let x: Vec<f64> = (0..100_000).map(|_| n.normal_positive()).collect();
        let mean = x.iter().sum::<f64>() / x.len() as f64;
        let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / x.len() as f64;
        // Five standard errors: 0.016 on the mean, 0.022 on the variance.
        assert!(
            mean.abs() < 0.016 && (var - 1.0).abs() < 0.022,
            "{mean} {var}"
        );
        assert_ne!(
            SplitMix64::named(1, "a").next_u64(),
            SplitMix64::named(1, "b").next_u64()
        );
    }

    #[test]
    fn bad_truths_are_refused_by_key() {
        let mut t = quick();
        t.design.open_loop_norm_reduction = 1.5;
        let e = generate(&t, &nominal()).unwrap_err().to_string();
        assert!(e.contains("design.open_loop_norm_reduction"), "{e}");
        let mut t = quick();
        t.hammer[1].impact_m = 0.5;
        assert!(
            generate(&t, &nominal())
                .unwrap_err()
                .to_string()
                .contains("hammer[1].impact_m")
        );
        let mut t = quick();
        t.response[2].exponential_window_s = Some(1.0);
        assert!(
            generate(&t, &nominal())
                .unwrap_err()
                .to_string()
                .contains("response[2].exponential_window_s")
        );
    }
}
