//! The names the stages' files are published under, in one place: the
//! stages write files by these names and the report finds the stages'
//! figures by them, so the two cannot drift apart.

use super::number::{Number, Trim};

/// The stem under which the results of the lab file `file` are published:
/// its path with every character but ASCII letters, digits and `-` folded
/// to `_`, extension included, so `hammer/tip impact.csv` becomes
/// `hammer_tip_impact_csv` and `tip_impact.mcap` stays apart from
/// `tip_impact.csv`. Folding is not injective (`a b.csv`, `a_b.csv`): the
/// config's validation refuses an inventory where two entries meet.
pub fn output_stem(file: &str) -> String {
    file.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// `modal`: Figure 2-4.
pub const MODE_SHAPES: &str = "mode_shapes";
/// `placement`: Figure 4-1.
pub const GRAMIAN_TRACE: &str = "gramian_trace";
/// `closed_loop`: the norm through the chain against the gain, the first
/// (or only) gain direction's; the others get a number.
pub fn trade_off(index: usize) -> String {
    match index {
        0 => "chain_trade_off".to_owned(),
        i => format!("chain_trade_off_{}", i + 1),
    }
}
/// `dynamic`: the same for the dynamic controllers.
pub const DYNAMIC_TRADE_OFF: &str = "dynamic_chain_trade_off";
/// The `uncertainty` stage's distribution of each design's norm.
pub const UNCERTAINTY: &str = "uncertainty";
/// `placement`: every trace measure side by side.
pub const PLACEMENT_MEASURES: &str = "placement_measures";
/// `damping`: Figure 7-1, magnitude over phase.
pub const FIT_MAGNITUDE: &str = "fit_magnitude";
/// `damping`: each mode's damping ratio.
pub const DAMPING_RATIOS: &str = "damping_ratios";
/// `closed_loop`: every design beside the open loop.
pub const CLOSED_LOOPS: &str = "closed_loops";
/// `dynamic`: Figure 8-4.
pub const DYNAMIC_COMPARISON: &str = "dynamic_comparison";
/// `identification`: the stabilisation diagram over the FRFs' sum.
pub const STABILISATION: &str = "stabilisation";
/// `identification`: the synthesised FRFs over the measured ones.
pub const SYNTHESIS: &str = "synthesis";

/// A file-name-safe label of `γ`: `0.1` → `0p1`, `1.4239e-6` →
/// `1p4239e-6`. Six decimals, or seven significant figures below 1e-3,
/// where six decimals would give a loop in the model's own units (γ of
/// order 1e-6) one label for every design, and from 1e7 up.
pub fn gamma_label(gamma: f64) -> String {
    // Scientific outside 1e-3..1e7, so that a label (a file name) stays
    // short at any γ the config accepts: 1e308 is `1e308`, not 309 digits.
    const GAMMA: Number = Number::decimals(6).plain_in(1e-3, 1e7, 6).trim(Trim::Both);
    GAMMA.format(gamma).replace('.', "p")
}

/// `frf`: a measurement point's table, UFF file and figure.
pub fn frf(point: &str) -> String {
    format!("frf_{}", output_stem(point))
}

/// `closed_loop`: one design's figure (Figures 8-1..8-3).
pub fn closed_loop(gamma: f64) -> String {
    format!("closed_loop_gamma_{}", gamma_label(gamma))
}

/// `damping`: the fit against one measurement, as a table.
pub fn fit(file: &str) -> String {
    format!("fit_{}", output_stem(file))
}

/// `correlation`: the MAC matrix of the identified modes against the model's.
pub const MAC: &str = "mac";

/// `validate`: one measurement against the prediction (Figures 9-7, 9-8).
pub fn validation(file: &str) -> String {
    format!("validation_{}", output_stem(file))
}

/// `duhamel`: a hammer record's histories, as a table and a recording.
pub fn simulation(file: &str) -> String {
    format!("sim_{}", output_stem(file))
}

/// `duhamel`: a record's modal contributions, as a table and a figure.
pub fn modal_contributions(file: &str) -> String {
    format!("modes_{}", output_stem(file))
}

/// `duhamel`: a record's force, raw and windowed (Figure 5-2).
pub fn force(file: &str) -> String {
    format!("force_{}", output_stem(file))
}

/// `duhamel`: a record's tip response (Figure 5-3).
pub fn tip(file: &str) -> String {
    format!("tip_{}", output_stem(file))
}

/// `duhamel`: a recorded response column against the simulation.
pub fn recorded_response(column: &str, file: &str) -> String {
    format!("response_{}_{}", output_stem(column), output_stem(file))
}

/// What a gain rescaled through the real chain is called.
pub const CHAIN_SAFE: &str = "chain-safe";
/// What a gain rescaled on the real-time target is called.
pub const TARGET_SAFE: &str = "target-safe";

/// A rescaled gain's name in the export and the report:
/// `chain-safe, for γ = 1; γ = 2`.
pub fn safe_gain_name(kind: &str, labels: &[String]) -> String {
    format!("{kind}, for {}", labels.join("; "))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gamma_labels_are_short_distinct_file_names() {
        assert_eq!(gamma_label(0.1), "0p1");
        assert_eq!(gamma_label(10.0), "10");
        assert_eq!(gamma_label(0.0), "0");
        assert_eq!(gamma_label(1.4239e-6), "1p4239e-6");
        // A γ far above any open-loop norm still names a short file.
        assert_eq!(gamma_label(1e308), "1e308");
        assert_eq!(gamma_label(2.5e7), "2p5e7");
        assert_eq!(gamma_label(1e6), "1000000");
        assert_ne!(gamma_label(1.4239e-6), gamma_label(1.1391e-6));
    }

    #[test]
    fn output_stems_keep_the_extension() {
        assert_eq!(
            output_stem("hammer/tip impact.csv"),
            "hammer_tip_impact_csv"
        );
        assert_ne!(output_stem("a/x.csv"), output_stem("a/x.mcap"));
        assert_eq!(closed_loop(0.5), "closed_loop_gamma_0p5");
    }
}
