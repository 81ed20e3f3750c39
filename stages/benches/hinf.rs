//! The paper's Tables II and III on this machine: the analytical bound
//! against the true norm at 120 elements (goals: bound under 20 µs, fast
//! true norm under 5 ms, both at least 100× faster than the reference),
//! the static design with its verification at 20, 60 and 120 elements
//! (goal: under 10 ms at 120), the dynamic (DGKF) controller for the same
//! γ with the default `[dynamic]` settings (goal: under 1 s at 120; the
//! static design is the reference measured in the same run), and the
//! placement sweep (1000 positions × 5 modes, goal: under 100 ms), and the
//! chain-safe rescaling of a gain through the paper's sensor chain at 120
//! elements, against one chain check of that gain (stability, certified
//! norm, gain and phase margins) and the target-safe search (the same
//! search on the sampled loop) in the same run; and one design checked
//! on the real-time target at 20 and 120 elements (goal: under 5 ms at
//! 120) beside the continuous chain check of it. The cases are
//! `stages::control::cases`, the ones `pipeline bench` times.

use criterion::{Criterion, criterion_group, criterion_main};
use stages::beam::fem::{self, BeamConfig};
use stages::beam::modal::{self, ModalConfig};
use stages::beam::piezo::PiezoConfig;
use stages::control::cases::{self, DAMPING, DesignCase, NormCase, TABLE_III_ELEMENTS};
use stages::control::chain::feedback::Feedback;
use stages::control::chain::{self, Required};
use stages::control::hinf;
use stages::control::norm;
use stages::control::placement::{self, PlacementConfig};
use stages::control::target::discrete;
use stages::control::target::{self, OnTarget, SampledPlant};
use stages::dynamics::Lag;
use stages::dynamics::{ModalDamping, SensorChain};
use std::hint::black_box;

fn benches(c: &mut Criterion) {
    let piezo = PiezoConfig::pzt5a_at_root();
    let case = NormCase::new(&piezo).unwrap();
    let l = &case.loop_;
    let open = case.fast_norm().unwrap().value;
    let gain = hinf::static_gain(l.damping().as_ref(), l.input.as_ref(), 0.5 * open).unwrap();
    let mut g = c.benchmark_group("table_ii_120_elements");
    g.bench_function("bound", |b| b.iter(|| black_box(&case).bound().unwrap()));
    g.bench_function("fast_norm_open_loop", |b| {
        b.iter(|| black_box(&case).fast_norm().unwrap());
    });
    g.bench_function("fast_norm_closed_loop", |b| {
        b.iter(|| norm::fast_norm(black_box(l), gain.as_ref()).unwrap());
    });
    g.sample_size(10);
    g.bench_function("reference_norm_open_loop", |b| {
        b.iter(|| black_box(&case).reference_norm().unwrap());
    });
    g.finish();

    let cfg = cases::table_iii_config();
    let cases: Vec<DesignCase> = TABLE_III_ELEMENTS
        .iter()
        .map(|&e| DesignCase::new(e, &piezo, &cfg).unwrap())
        .collect();
    let mut g = c.benchmark_group("table_iii_static_design");
    for case in &cases {
        g.bench_function(format!("{}_elements", case.elements), |b| {
            b.iter(|| black_box(case).static_design().unwrap());
        });
    }
    g.finish();

    let mut g = c.benchmark_group("table_iii_dynamic_design");
    g.sample_size(10);
    for case in &cases {
        let e = case.elements;
        g.bench_function(format!("{e}_elements_at_gamma"), |b| {
            b.iter(|| black_box(case).dynamic_design().unwrap());
        });
        g.bench_function(format!("{e}_elements_gamma_iteration"), |b| {
            b.iter(|| black_box(case).gamma_iteration().unwrap());
        });
        let k = case.dynamic_design().unwrap();
        g.bench_function(format!("{e}_elements_full_model_check"), |b| {
            b.iter(|| black_box(case).full_model_check(&k).unwrap());
        });
    }
    g.finish();

    chain_safe(c, l, &gain);
    target_check(c, &cases);

    let model = fem::run(&BeamConfig::paper(20)).unwrap();
    let modes = modal::run(&model, &ModalConfig::default()).unwrap();
    let mut g = c.benchmark_group("placement");
    g.bench_function("sweep_1000_positions_5_modes", |b| {
        b.iter(|| {
            placement::sweep(
                &model,
                &modes,
                &piezo,
                &ModalDamping::Rayleigh(DAMPING),
                &PlacementConfig::default(),
            )
            .unwrap()
        });
    });
    g.finish();
}

/// The chain-safe search at 120 elements (the gain for half the open
/// loop's norm, through the paper's chain), and one check of that gain,
/// the search's unit of work, as the reference.
fn chain_safe(c: &mut Criterion, l: &stages::dynamics::ModalLoop, gain: &faer::Mat<f64>) {
    let lag = Lag::of(&SensorChain::paper()).unwrap();
    let zero = l.no_gain();
    let open = chain::check(l, Feedback::Gain(zero.as_ref()), &lag).unwrap();
    let open = open.true_norm.unwrap().value;
    let required = Required {
        gain: 2.0,
        phase_deg: 30.0,
    };
    let designed = chain::check(l, Feedback::Gain(gain.as_ref()), &lag).unwrap();
    let mut g = c.benchmark_group("chain_safe_120_elements");
    g.sample_size(10);
    g.bench_function("one_chain_check", |b| {
        b.iter(|| chain::check(l, Feedback::Gain(black_box(gain).as_ref()), &lag).unwrap());
    });
    g.bench_function("chain_safe_search", |b| {
        b.iter(|| {
            chain::chain_safe(l, black_box(gain).as_ref(), &lag, &designed, required, open).unwrap()
        });
    });
    // Issue 37: the same search on the target (20 kHz, one sample of
    // delay), beside today's chain-safe search in the same run.
    let plant = SampledPlant::new(l, &lag, 20_000.0).unwrap();
    let on_target = target::check(&plant, OnTarget::Gain(gain.as_ref()), 1).unwrap();
    g.bench_function("target_safe_search", |b| {
        b.iter(|| {
            target::target_safe(&plant, black_box(gain).as_ref(), 1, &on_target, required).unwrap()
        });
    });
    g.finish();
}

/// Issue 37: one design checked on the target (the whole model and the
/// paper's chain under the zero-order hold at 20 kHz, one sample of
/// delay, the discrete controller's sections: stability, margins, norm) at
/// 20 and 120 elements (goal: under 5 ms at 120), for Table III's static
/// gain and dynamic controller; the reference in the same run is the
/// continuous check of the same controller through the chain.
fn target_check(c: &mut Criterion, cases: &[DesignCase]) {
    let lag = Lag::of(&SensorChain::paper()).unwrap();
    let fs = 20_000.0;
    let mut g = c.benchmark_group("target_check");
    g.sample_size(10);
    for case in cases.iter().filter(|c| c.elements != 60) {
        let (l, e) = (&case.loop_, case.elements);
        let (gain, _) = case.static_design().unwrap();
        let k = case.dynamic_design().unwrap();
        let wc = discrete::prewarp_frequency(l, &k, &lag).unwrap();
        let kd = discrete::tustin(&k, fs, wc).unwrap();
        g.bench_function(format!("{e}_elements_sampled_plant"), |b| {
            b.iter(|| SampledPlant::new(black_box(l), &lag, fs).unwrap());
        });
        let plant = SampledPlant::new(l, &lag, fs).unwrap();
        g.bench_function(format!("{e}_elements_static_gain"), |b| {
            b.iter(|| target::check(&plant, OnTarget::Gain(black_box(&gain).as_ref()), 1).unwrap());
        });
        g.bench_function(format!("{e}_elements_dynamic_controller"), |b| {
            b.iter(|| target::check(&plant, OnTarget::Controller(black_box(&kd)), 1).unwrap());
        });
        g.bench_function(format!("{e}_elements_continuous_chain_check"), |b| {
            b.iter(|| chain::check(l, Feedback::Controller(black_box(&k)), &lag).unwrap());
        });
    }
    g.finish();
}

criterion_group!(group, benches);
criterion_main!(group);
