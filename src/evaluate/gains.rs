//! Gains: what a case's output does with its inputs, keyed by the case.

use crate::error::Error;
use crate::evaluate::fitness::safe_ratio;
use crate::scene::{Case, MAX_INPUTS};
use serde::de::{MapAccess, Visitor};
use serde::ser::SerializeMap;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// The gain of a case: the output's amplitude over the sum of the driven
/// inputs' amplitudes (an undriven input adds nothing). The one definition
/// used by live evaluations, the analyser and the accuracy study.
pub fn gain(output: f64, driven_inputs: impl IntoIterator<Item = f64>) -> f64 {
    safe_ratio(output, driven_inputs.into_iter().sum())
}

/// The gains of the cases that were simulated (or recorded), keyed by case.
///
/// Serialised as a map from the gain's key (`G11`, `G10`, `G01`) to its
/// value, holding the cases present, in the keys' sorted order (`G01`,
/// `G10`, `G11`), which is also the order of [`Gains::iter`].
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Gains {
    /// By [`Case::slot`], of cases of `inputs` inputs.
    values: [Option<f64>; 1 << MAX_INPUTS],
    /// The number of inputs of the cases measured (0 before the first).
    inputs: u8,
}

impl Gains {
    /// No gains.
    pub fn new() -> Gains {
        Gains::default()
    }

    /// Set the gain of `case`. Gains hold the cases of one number of
    /// inputs: a case of another replaces every gain measured before.
    pub fn insert(&mut self, case: Case, gain: f64) {
        if case.inputs() != self.inputs as usize {
            *self = Gains { inputs: case.inputs() as u8, ..Gains::default() };
        }
        self.values[case.slot()] = Some(gain);
    }

    /// The gain of `case`, if it was measured.
    pub fn get(&self, case: Case) -> Option<f64> {
        if case.inputs() == self.inputs as usize {
            self.values[case.slot()]
        } else {
            None
        }
    }

    /// The number of inputs of the cases measured (0 if none was).
    pub fn inputs(&self) -> usize {
        self.inputs as usize
    }

    /// The gain of `case`, or an error saying it was not measured.
    pub fn require(&self, case: Case) -> Result<f64, Error> {
        self.get(case).ok_or_else(|| {
            Error::Invalid(format!(
                "no gain {} (case {} was not simulated or recorded; measured: {})",
                case.gain_key(),
                case.label(),
                self.keys()
            ))
        })
    }

    /// Whether no gain was measured.
    pub fn is_empty(&self) -> bool {
        self.values.iter().all(Option::is_none)
    }

    /// How many gains were measured.
    pub fn len(&self) -> usize {
        self.values.iter().flatten().count()
    }

    /// The measured gains, in the order of their keys (G01, G10, G11).
    pub fn iter(&self) -> impl Iterator<Item = (Case, f64)> + '_ {
        let n = self.inputs();
        self.values.iter().enumerate().filter_map(move |(b, g)| Some((Case::of(n, b)?, (*g)?)))
    }

    /// The measured gains' values, in the order of [`Gains::iter`].
    pub fn values(&self) -> impl Iterator<Item = f64> + '_ {
        self.iter().map(|(_, g)| g)
    }

    fn keys(&self) -> String {
        let keys: Vec<&str> = self.iter().map(|(c, _)| c.gain_key()).collect();
        if keys.is_empty() {
            "none".into()
        } else {
            keys.join(", ")
        }
    }
}

/// The gains read at one frequency of the drive (and, in a scene with
/// several outputs, at one of them).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct AtFrequency {
    /// The component's angular frequency.
    pub omega: f64,
    /// The output particle read, in a scene with several (absent with one).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub output: Option<usize>,
    /// Each case's output amplitude at `omega` over its driven inputs'.
    pub gains: Gains,
}

/// The readings of a scene's evaluation, no gain in them yet: each
/// output's (the first first), each at every component of the drive (the
/// first first). The first reading is the one the built-in fitnesses and
/// the names `G11`, `G10`, ... read.
pub fn empty_spectrum(ports: &crate::scene::Ports, drive: &crate::scene::Drive) -> Vec<AtFrequency> {
    let several = !ports.more_outputs.is_empty();
    ports
        .outputs()
        .into_iter()
        .flat_map(|o| {
            drive.components().into_iter().map(move |c| AtFrequency {
                omega: c.omega,
                output: several.then_some(o),
                gains: Gains::new(),
            })
        })
        .collect()
}

/// The gains at `omega` (to 1e-9 relative) of output particle `output`
/// (`None`: the first output; of a scene with one output, whichever it is).
pub fn at_output(spectrum: &[AtFrequency], omega: f64, output: Option<usize>) -> Option<&Gains> {
    spectrum
        .iter()
        .filter(|a| match (output, a.output) {
            (Some(want), Some(o)) => want == o,
            _ => true,
        })
        .find(|a| (a.omega - omega).abs() <= 1e-9 * a.omega.abs())
        .map(|a| &a.gains)
}

/// `gains[case]`, for a case known to be measured; panics otherwise, as a
/// map's index does ([`Gains::get`] and [`Gains::require`] do not).
impl std::ops::Index<Case> for Gains {
    type Output = f64;
    fn index(&self, case: Case) -> &f64 {
        match self.values.get(case.slot()).filter(|_| case.inputs() == self.inputs()) {
            Some(Some(g)) => g,
            _ => panic!("no gain {} was measured", case.gain_key()),
        }
    }
}

impl FromIterator<(Case, f64)> for Gains {
    fn from_iter<I: IntoIterator<Item = (Case, f64)>>(iter: I) -> Gains {
        let mut g = Gains::new();
        for (c, v) in iter {
            g.insert(c, v);
        }
        g
    }
}

impl Serialize for Gains {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut m = s.serialize_map(Some(self.len()))?;
        for (c, g) in self.iter() {
            m.serialize_entry(c.gain_key(), &g)?;
        }
        m.end()
    }
}

impl<'de> Deserialize<'de> for Gains {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Gains, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Gains;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a map from gain keys such as G11, G10 or G01 to gains")
            }
            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<Gains, A::Error> {
                let mut g = Gains::new();
                while let Some(key) = map.next_key::<String>()? {
                    let case = Case::from_gain_key(&key).ok_or_else(|| {
                        serde::de::Error::custom(format!(
                            "unknown gain {key:?} (expected G and a case, one digit per input: G11, G10, G01)"
                        ))
                    })?;
                    if g.inputs() != 0 && case.inputs() != g.inputs() {
                        return Err(serde::de::Error::custom(format!(
                            "the gain {key:?} is of {} inputs, the others of {}",
                            case.inputs(),
                            g.inputs()
                        )));
                    }
                    g.insert(case, map.next_value()?);
                }
                Ok(g)
            }
        }
        d.deserialize_map(V)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn serialises_as_the_keyed_map_in_key_order_and_reads_back() {
        let g: Gains = [(Case::C11, 0.5), (Case::C01, 0.25)].into_iter().collect();
        let json = serde_json::to_string(&g).unwrap();
        assert_eq!(json, r#"{"G01":0.25,"G11":0.5}"#);
        assert_eq!(serde_json::from_str::<Gains>(&json).unwrap(), g);
        assert!(serde_json::from_str::<Gains>(r#"{"G12":1.0}"#).is_err());
    }

    #[test]
    fn a_missing_gain_is_an_error_naming_it() {
        let g: Gains = [(Case::C11, 1.0)].into_iter().collect();
        assert_eq!(g.require(Case::C11).unwrap(), 1.0);
        let e = g.require(Case::C10).unwrap_err().to_string();
        assert!(e.contains("G10") && e.contains("G11"), "{e}");
    }

    #[test]
    fn the_gain_sums_only_the_driven_inputs() {
        assert_eq!(gain(1.0, [0.25, 0.25]), 2.0);
        assert_eq!(gain(1.0, []), 1e300);
        assert_eq!(gain(0.0, []), 0.0);
    }
}
