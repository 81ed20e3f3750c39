//! The units a hammer record's channels may be declared in, and their
//! factors to the SI units every stage computes in (N for the force, V,
//! m, m/s and m/s² for the responses).
//!
//! A lab's acquisition software records in whatever the channel was set
//! up in: a force in lbf, an accelerometer in g, a displacement in mm. A
//! unit that is not one of the channel's quantity is an error naming the
//! ones accepted, never a silent factor of 1. A force channel recorded in
//! a unit that is not a force (V, mV, or g where a hammer was set up as an
//! accelerometer) needs the hammer's sensitivity, N per recorded unit.
//! Factors: the exact definitions (1 in = 0.0254 m, g = 9.80665 m/s², and
//! 1 lbf = 0.45359237 kg × g = 4.4482216152605 N; NIST SP 811, App. B).

use crate::error::{Error, Result};
use crate::formats::hammer::Measures;

/// Standard gravity, m/s² (exact by definition).
const G: f64 = 9.80665;
/// One inch, m (exact by definition).
const INCH: f64 = 0.0254;

/// The force units, with their factors to N (`Newtons` as NI's DAQmx
/// and LabVIEW label a force channel).
const FORCE: &[(&str, f64)] = &[
    ("N", 1.0),
    ("Newtons", 1.0),
    ("kN", 1e3),
    ("mN", 1e-3),
    ("lbf", 0.453_592_37 * G),
];

/// Units a force channel may be recorded in that are not forces: they
/// need the hammer's sensitivity.
const NOT_FORCE: &[&str] = &["V", "Volts", "mV", "g", "m/s^2"];

/// The units of each measured quantity, with their factors to its SI unit
/// (the first, factor 1).
/// The SI unit of what a response column `measures` (`V` for the sensor,
/// `m/s^2` for an acceleration): the unit `pipeline add` writes when it is
/// told none.
pub fn si_unit(measures: Measures) -> &'static str {
    units_of(measures)[0].0
}

fn units_of(measures: Measures) -> &'static [(&'static str, f64)] {
    match measures {
        // `Volts` is LabVIEW's default label of a voltage channel.
        Measures::Sensor | Measures::SensorRate => &[("V", 1.0), ("Volts", 1.0), ("mV", 1e-3)],
        Measures::TipDisplacement | Measures::Displacement => &[
            ("m", 1.0),
            ("mm", 1e-3),
            ("um", 1e-6),
            ("µm", 1e-6),
            ("in", INCH),
        ],
        Measures::TipVelocity | Measures::Velocity => {
            &[("m/s", 1.0), ("mm/s", 1e-3), ("um/s", 1e-6), ("in/s", INCH)]
        }
        Measures::Acceleration => &[
            ("m/s^2", 1.0),
            ("m/s²", 1.0),
            ("m/s2", 1.0),
            ("mm/s^2", 1e-3),
            ("g", G),
            ("in/s^2", INCH),
        ],
    }
}

fn names(units: &[(&str, f64)]) -> String {
    units.iter().map(|u| u.0).collect::<Vec<_>>().join(", ")
}

/// The factor from a force channel's `unit` to N; `n_per_unit`, the
/// hammer's sensitivity, for a channel recorded in a unit that is not a
/// force. `key` names the entry in errors (`hammer[0]`).
pub fn force_factor(unit: &str, n_per_unit: Option<f64>, key: &str) -> Result<f64> {
    let force = FORCE.iter().find(|u| u.0 == unit).map(|u| u.1);
    let not_force = NOT_FORCE.contains(&unit);
    match (force, not_force, n_per_unit) {
        (Some(f), _, None) => Ok(f),
        (Some(_), _, Some(s)) => Err(Error::invalid(
            &format!("{key}.force_n_per_unit"),
            s,
            format!("no sensitivity: the force is recorded in {unit}, a force unit"),
        )),
        (None, true, Some(s)) if s.is_finite() && s != 0.0 => Ok(s),
        (None, true, Some(s)) => Err(Error::invalid(
            &format!("{key}.force_n_per_unit"),
            s,
            "the hammer's sensitivity, N per recorded unit: finite and non-zero",
        )),
        (None, true, None) => Err(Error::invalid(
            &format!("{key}.force_n_per_unit"),
            format!("absent for a force recorded in {unit}"),
            format!("the hammer's sensitivity, N per {unit} (its calibration sheet)"),
        )),
        (None, false, _) => Err(Error::invalid(
            &format!("{key}.force_unit"),
            format!("{unit:?}"),
            format!(
                "a force unit ({}), or one of {} with force_n_per_unit",
                names(FORCE),
                NOT_FORCE.join(", ")
            ),
        )),
    }
}

/// The factor from a response column's `unit` to the SI unit of what it
/// `measures`, and that unit's name; `key` names the column in errors.
pub fn response_factor(unit: &str, measures: Measures, key: &str) -> Result<(f64, &'static str)> {
    let units = units_of(measures);
    match units.iter().find(|u| u.0 == unit) {
        Some(u) => Ok((u.1, units[0].0)),
        None => Err(Error::invalid(
            &format!("{key}.unit"),
            format!("{unit:?}"),
            format!("a unit of {measures:?}: one of {}", names(units)),
        )),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn forces_convert_and_other_units_need_a_sensitivity() {
        assert_eq!(force_factor("N", None, "h").unwrap(), 1.0);
        crate::assert_close!(
            force_factor("lbf", None, "h").unwrap(),
            4.448_221_615_260_5,
            rel = 1e-15
        );
        assert_eq!(force_factor("g", Some(-22.5), "h").unwrap(), -22.5);
        let e = force_factor("g", None, "hammer[1]")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("hammer[1].force_n_per_unit") && e.contains("N per g"),
            "{e}"
        );
        let e = force_factor("N", Some(2.0), "h").unwrap_err().to_string();
        assert!(
            e.contains("force_n_per_unit") && e.contains("a force unit"),
            "{e}"
        );
        let e = force_factor("Newton", None, "h").unwrap_err().to_string();
        assert!(e.contains("h.force_unit") && e.contains("lbf"), "{e}");
        assert!(force_factor("V", Some(0.0), "h").is_err());
    }

    #[test]
    fn responses_convert_to_the_si_unit_of_what_they_measure() {
        let (f, si) = response_factor("g", Measures::Acceleration, "c").unwrap();
        assert_eq!((f, si), (G, "m/s^2"));
        assert_eq!(
            response_factor("mm", Measures::Displacement, "c").unwrap(),
            (1e-3, "m")
        );
        assert_eq!(
            response_factor("V", Measures::Sensor, "c").unwrap(),
            (1.0, "V")
        );
        assert_eq!(
            response_factor("Volts", Measures::Sensor, "c").unwrap(),
            (1.0, "V")
        );
        assert_eq!(force_factor("Newtons", None, "h").unwrap(), 1.0);
        let e = response_factor("g", Measures::Velocity, "hammer[0].responses[1]")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("hammer[0].responses[1].unit") && e.contains("mm/s"),
            "{e}"
        );
    }
}
