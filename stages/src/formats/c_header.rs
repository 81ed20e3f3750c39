//! The C99 header a real-time target compiles (`results/export/
//! controllers.h`): every design as `static const double` arrays, no
//! code. Static gains `G[i][j]` (`u = −G y`) and, per dynamic controller,
//! its feedthrough `D[i][j]` and each channel's parallel second-order
//! sections `[b0, b1, b2, 1, a1, a2]` (`u = K_d(z) y`). Every number is
//! written with 17 significant digits, so a double read back is the same
//! double. The tests compile it with the system's C compiler
//! (`tests/c_header.rs`).

use crate::output::number::Number;
use faer::Mat;

/// What the header holds.
pub struct Header<'a> {
    /// Opens the header's comment.
    pub about: &'a str,
    pub sample_rate_hz: f64,
    pub pairs: usize,
    /// Each static gain, named.
    pub gains: Vec<(&'a str, &'a Mat<f64>)>,
    pub controllers: Vec<Controller<'a>>,
}

/// A discrete controller as parallel second-order sections.
pub struct Controller<'a> {
    pub name: &'a str,
    /// Where Tustin's rule was prewarped, Hz (said in the comment).
    pub prewarp_hz: f64,
    pub pairs: usize,
    /// `D[i][j]`.
    pub feedthrough: &'a [Vec<f64>],
    /// `sections[i][j]`: channel `(i, j)`'s sections.
    pub sections: &'a [Vec<Vec<[f64; 6]>>],
}

/// The header's text.
pub fn write(header: &Header<'_>) -> String {
    let (about, pairs) = (header.about, header.pairs);
    let mut h = format!(
        "/* {about}\n * y: sensor volts through the differentiator, u: drive volts, one per pair.\n \
         * Sections are [b0, b1, b2, 1, a1, a2] of (b0 + b1 z^-1 + b2 z^-2)/(1 + a1 z^-1 + a2 z^-2),\n \
         * in parallel: u_i = sum_j (D[i][j] y_j + sum of channel (i, j)'s sections applied to y_j). */\n\
         #ifndef BEAM_HINF_CONTROLLERS_H\n#define BEAM_HINF_CONTROLLERS_H\n\n\
         #define BEAM_HINF_SAMPLE_RATE_HZ {}\n#define BEAM_HINF_PAIRS {pairs}\n",
        c_number(header.sample_rate_hz)
    );
    for (i, (name, g)) in header.gains.iter().enumerate() {
        let rows: Vec<String> = (0..g.nrows())
            .map(|r| c_row((0..g.ncols()).map(|c| g[(r, c)])))
            .collect();
        h += &format!(
            "\n/* {name}: u = -G y */\nstatic const double {}[{pairs}][{pairs}] = {{{}}};\n",
            ident("static", i),
            rows.join(", ")
        );
    }
    for (i, k) in header.controllers.iter().enumerate() {
        h += &controller(&ident("dynamic", i), k);
    }
    h + "\n#endif\n"
}

/// A C identifier from a design's place in the header: `beam_hinf_static_2`.
fn ident(prefix: &str, i: usize) -> String {
    format!("beam_hinf_{prefix}_{i}")
}

fn c_number(v: f64) -> String {
    // 17 significant digits: a double read back is the same double.
    Number::scientific(16).format(v)
}

fn c_row(values: impl Iterator<Item = f64>) -> String {
    let v: Vec<String> = values.map(c_number).collect();
    format!("{{{}}}", v.join(", "))
}

/// One controller's arrays: its feedthrough, then each channel's
/// sections with their count (an empty channel holds one zero section,
/// as C has no empty arrays).
fn controller(id: &str, k: &Controller) -> String {
    let p = k.pairs;
    let rows: Vec<String> = k
        .feedthrough
        .iter()
        .map(|r| c_row(r.iter().copied()))
        .collect();
    let mut h = format!(
        "\n/* {}: u = K(z) y, Tustin per section (each prewarped at its pole or at the {:.3} Hz crossover) */\nstatic const double {id}_d[{p}][{p}] = {{{}}};\n",
        k.name,
        k.prewarp_hz,
        rows.join(", ")
    );
    for (i, row) in k.sections.iter().enumerate() {
        for (j, channel) in row.iter().enumerate() {
            let mut sos: Vec<String> = channel.iter().map(|s| c_row(s.iter().copied())).collect();
            if sos.is_empty() {
                sos.push(c_row([0.0; 6].into_iter()));
            }
            h += &format!(
                "#define {}_SECTIONS_{i}_{j} {}\nstatic const double {id}_sos_{i}_{j}[{}][6] = {{\n  {}\n}};\n",
                id.to_uppercase(),
                channel.len(),
                sos.len(),
                sos.join(",\n  ")
            );
        }
    }
    h
}
