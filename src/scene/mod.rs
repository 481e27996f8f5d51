//! Scenes: everything one evaluation needs, read from TOML.
//!
//! Every struct here derives `Default`, and `Default` is the only place a
//! default value lives. Every field is documented with its meaning, its unit
//! and its default. Unknown keys are rejected. Units are those of `docs/model.md`: lengths
//! in units where the lattice spacing is 0.1, masses in units of the light
//! mass, time in the units these imply.

pub mod genome;
pub mod objective;

use crate::error::Error;
use serde::de::{DeserializeOwned, IntoDeserializer};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A complete scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Scene {
    /// Short name shown in results. Default: "custom".
    pub name: String,
    /// One line for people. Default: empty.
    pub description: String,
    /// The lattice the disks start on.
    pub lattice: Lattice,
    /// The box and its boundaries.
    pub boundary: Boundary,
    /// Which property the genome switches, and its two values.
    pub material: Material,
    /// The physical effects present in the scene.
    pub effects: Effects,
    /// Input and output particles.
    pub ports: Ports,
    /// The prescribed drive of the inputs.
    pub drive: Drive,
    /// Input cases to simulate. Default: empty, meaning exactly the cases the
    /// fitness reads. Listing a case here simulates it even when the fitness
    /// does not read it (for example to record it).
    pub cases: Vec<Case>,
    /// Time integration of the driven dynamics.
    pub integration: Integration,
    /// Relaxation to a statically stable packing before probing.
    pub relaxation: Relaxation,
    /// How gains are measured from the output signal.
    pub measurement: Measurement,
    /// What a genome is scored by.
    pub fitness: Fitness,
    /// Rules a genome must obey, and an example genome.
    pub genome: GenomeRules,
    /// Search settings (evolution and random search).
    pub search: Search,
}

impl Default for Scene {
    fn default() -> Self {
        Scene {
            name: "custom".into(),
            description: String::new(),
            lattice: Lattice::default(),
            boundary: Boundary::default(),
            material: Material::default(),
            effects: Effects::default(),
            ports: Ports::default(),
            drive: Drive::default(),
            cases: Vec::new(),
            integration: Integration::default(),
            relaxation: Relaxation::default(),
            measurement: Measurement::default(),
            fitness: Fitness::default(),
            genome: GenomeRules::default(),
            search: Search::default(),
        }
    }
}

/// Upper bounds on the counts a scene or a flag may ask for: far above what
/// a study needs, and below what would exhaust the memory or run for ever.
pub mod limits {
    /// Disks in a lattice.
    pub const PARTICLES: usize = 4096;
    /// Time steps of one case (its signals and drive table are kept whole:
    /// 8 bytes a step each).
    pub const STEPS: usize = 1 << 25;
    /// Steps of a relaxation.
    pub const RELAXATION_STEPS: usize = 100_000_000;
    /// Members of a population.
    pub const POPULATION: usize = 100_000;
    /// Generations of an evolution.
    pub const GENERATIONS: usize = 1_000_000;
    /// Replicates of an evolution.
    pub const REPLICATES: usize = 10_000;
    /// Genomes of one random search (a larger search is split into shards).
    pub const SAMPLES: usize = 10_000_000;
    /// Objectives of a multi-objective search.
    pub const OBJECTIVES: usize = 16;
    /// Bytes of one objective's expression.
    pub const EXPRESSION_BYTES: usize = 4096;

    /// `name = v` within `max`, or a message naming both.
    pub fn at_most(name: &str, v: usize, max: usize) -> Result<(), String> {
        if v <= max {
            Ok(())
        } else {
            Err(format!("`{name}` = {v} is above the largest supported, {max}"))
        }
    }
}

/// A scene value that is out of range or inconsistent with the others.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}")]
pub struct InvalidValue {
    /// The key at fault, dotted as in the TOML (`integration.steps`).
    pub key: String,
    /// What is wrong, naming the key and the value.
    pub message: String,
}

impl InvalidValue {
    /// `key` is at fault: `message`.
    pub fn new(key: &str, message: String) -> InvalidValue {
        InvalidValue { key: key.to_string(), message }
    }
}

/// A closed set of values named in scene files and results: an enum of
/// unit variants whose names are their serde names, so that each name is
/// written once, in the enum's `#[serde(rename...)]`.
pub trait Named: Serialize + DeserializeOwned + Copy {
    /// The name, as scene files and results write it.
    fn name(self) -> String {
        match serde_json::to_value(self) {
            Ok(serde_json::Value::String(s)) => s,
            other => unreachable!("a unit variant serialises as its name, not {other:?}"),
        }
    }

    /// The value of a name, if it is one.
    fn from_name(name: &str) -> Option<Self> {
        Self::deserialize(IntoDeserializer::<serde::de::value::Error>::into_deserializer(name)).ok()
    }
}

/// The hexagonal lattice the packing is built on (`docs/model.md` §1).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Lattice {
    /// Number of rows (row 0 at the bottom). Default: 5.
    pub rows: usize,
    /// Number of columns; odd rows are shifted by half a spacing. Default: 6.
    pub columns: usize,
    /// Lattice spacing `d0` (length). Default: 0.1.
    pub spacing: f64,
    /// Packing-fraction excess `dphi` that sets the disk diameter
    /// `D = d0*sqrt(1 + dphi/phi0)` (dimensionless). Default: 0.1.
    pub compression: f64,
}

impl Default for Lattice {
    fn default() -> Self {
        Lattice { rows: 5, columns: 6, spacing: 0.1, compression: 0.1 }
    }
}

/// Box boundaries. The box is `columns*d0` wide and
/// `(rows-1)*sqrt(3)/2*d0 + d0` high.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Boundary {
    /// Periodic in x with the minimum-image convention. Default: true.
    pub periodic_x: bool,
}

impl Default for Boundary {
    fn default() -> Self {
        Boundary { periodic_x: true }
    }
}

/// The property a genome bit switches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Contrast {
    /// Bit 0/1 selects the disk's mass; all stiffnesses are 1.
    Mass,
    /// Bit 0/1 selects the disk's stiffness; all masses are 1.
    Stiffness,
}

/// How two disks' stiffnesses combine into the stiffness of their contact.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PairRule {
    /// Springs in series: `k1*k2/(k1+k2)` for unlike disks, the common value
    /// for like disks (as the published code does).
    Series,
    /// Arithmetic mean `(k1+k2)/2`.
    Mean,
}

impl PairRule {
    /// The contact stiffness of two disks with stiffnesses `a` and `b`.
    pub fn combine(self, a: f64, b: f64) -> f64 {
        if a == b {
            return a;
        }
        match self {
            PairRule::Series => a * b / (a + b),
            PairRule::Mean => 0.5 * (a + b),
        }
    }
}

/// The material contrast.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Material {
    /// Which property the genome switches. Default: "mass".
    pub contrast: Contrast,
    /// The property's value for bit 0 and bit 1 (mass or stiffness units).
    /// Default: [1.0, 10.0].
    pub values: [f64; 2],
    /// Pair rule for contact stiffness. Default: "series".
    pub pair_rule: PairRule,
}

impl Default for Material {
    fn default() -> Self {
        Material { contrast: Contrast::Mass, values: [1.0, 10.0], pair_rule: PairRule::Series }
    }
}

/// A tether tying each disk to its relaxed position.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Tether {
    /// Tether stiffness `kt` in `V = kt/2 (|p - p0|/R)^2` (energy). Default: 1.0.
    pub k: f64,
}

impl Default for Tether {
    fn default() -> Self {
        Tether { k: 1.0 }
    }
}

/// Viscous damping on every disk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Damping {
    /// Damping coefficient `B` in `F = -B v` (mass/time). Default: 1.0.
    pub b: f64,
}

impl Default for Damping {
    fn default() -> Self {
        Damping { b: 1.0 }
    }
}

/// A physical effect. Each is defined once, in `physics::effects`; a
/// scene says which it uses ([`Effects`]), and only those are computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Effect {
    /// Disk-disk contacts (conservative).
    Contact,
    /// Disk-wall contacts (conservative).
    Walls,
    /// Tethers to the relaxed positions (conservative).
    Tether,
    /// Viscous damping (dissipative: it enters the dynamics, not the
    /// energy, the relaxation or the modes).
    Damping,
}

impl Effect {
    /// Every effect, in the order sets of them are listed.
    pub const ALL: [Effect; 4] = [Effect::Contact, Effect::Walls, Effect::Tether, Effect::Damping];

    /// Whether the effect has an energy (and so a force and a Hessian).
    pub fn conservative(self) -> bool {
        self != Effect::Damping
    }
}

/// A set of effects: those a system uses, or those an energy, its forces or
/// its Hessian are summed over.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash)]
pub struct EffectSet(u8);

impl EffectSet {
    /// No effect.
    pub const NONE: EffectSet = EffectSet(0);
    /// Every conservative effect.
    pub const CONSERVATIVE: EffectSet = EffectSet(0b0111);

    fn bit(e: Effect) -> u8 {
        1 << (e as u8)
    }

    /// The set of `effects`.
    pub fn of(effects: &[Effect]) -> EffectSet {
        effects.iter().fold(EffectSet::NONE, |s, &e| s.with(e))
    }

    /// This set and `e`.
    pub fn with(self, e: Effect) -> EffectSet {
        EffectSet(self.0 | EffectSet::bit(e))
    }

    /// This set without `e`.
    pub fn without(self, e: Effect) -> EffectSet {
        EffectSet(self.0 & !EffectSet::bit(e))
    }

    /// Whether `e` is in the set.
    pub fn contains(self, e: Effect) -> bool {
        self.0 & EffectSet::bit(e) != 0
    }

    /// The conservative effects of the set.
    pub fn conservative(self) -> EffectSet {
        EffectSet(self.0 & EffectSet::CONSERVATIVE.0)
    }

    /// The effects in the set, in the order of [`Effect::ALL`].
    pub fn iter(self) -> impl Iterator<Item = Effect> {
        Effect::ALL.into_iter().filter(move |&e| self.contains(e))
    }
}

/// The effects a scene uses; only these are computed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Effects {
    /// One-sided harmonic disk-disk contacts. Default: true.
    pub contact: bool,
    /// Flat walls at `y = 0` and `y = Ly` acting on disks. Default: true.
    pub walls: bool,
    /// Tethers; absent means no tether. Default: none.
    pub tether: Option<Tether>,
    /// Viscous damping. Default: B = 1 (as in both published scene
    /// families); `b = 0` turns it off.
    pub damping: Option<Damping>,
    /// Which conservative effects build the Hessian for the modes. Default:
    /// empty, meaning every conservative effect the scene uses.
    pub modes_from: Vec<Effect>,
}

impl Default for Effects {
    fn default() -> Self {
        Effects { contact: true, walls: true, tether: None, damping: Some(Damping::default()), modes_from: Vec::new() }
    }
}

/// The direction the inputs are driven in and the output is read in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Direction {
    /// Along x (parallel to the walls).
    X,
    /// Along y (normal to the walls).
    Y,
}

/// Input and output particles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawPorts", into = "RawPorts")]
pub struct Ports {
    /// Indices of the input particles, 2 to 4 of them, each driven in the
    /// cases whose digit for it is 1. Default: [2, 4].
    pub inputs: Vec<usize>,
    /// Indices of bias particles, driven in every case (at most 2), so that
    /// the case with no input driven ("00") is a case too, as a NAND gate
    /// needs. A gain divides the output by the amplitudes of every driven
    /// particle, bias included. Default: none.
    pub bias: Vec<usize>,
    /// Index of the output particle, the one the gains `G11`, `G10`, ...
    /// and the built-in fitnesses read (with several outputs, the first).
    /// Default: 27.
    pub output: usize,
    /// The outputs after the first (at most [`MAX_OUTPUTS`] in all), each
    /// read like the first: a gate objective names the one it reads
    /// (`xor@10.5:25`). In a scene file all of them are written as one
    /// list, `output = [27, 25]`.
    pub more_outputs: Vec<usize>,
    /// Drive and read-out direction. Default: "x".
    pub direction: Direction,
}

impl Default for Ports {
    fn default() -> Self {
        Ports { inputs: vec![2, 4], bias: Vec::new(), output: 27, more_outputs: Vec::new(), direction: Direction::X }
    }
}

/// The most output particles a scene may read.
pub const MAX_OUTPUTS: usize = 4;

/// `[ports]` as written: `output` one particle or a list of them.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
struct RawPorts {
    inputs: Vec<usize>,
    #[serde(skip_serializing_if = "Vec::is_empty")]
    bias: Vec<usize>,
    output: OneOrMany,
    direction: Direction,
}

/// One particle, or a list of them.
#[derive(Debug, Clone, Serialize)]
#[serde(untagged)]
enum OneOrMany {
    One(usize),
    Many(Vec<usize>),
}

impl<'de> Deserialize<'de> for OneOrMany {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<OneOrMany, D::Error> {
        struct V;
        impl<'de> serde::de::Visitor<'de> for V {
            type Value = OneOrMany;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a particle's index or a list of them")
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<OneOrMany, E> {
                usize::try_from(v).map(OneOrMany::One).map_err(|_| E::custom(format!("{v} is not a particle")))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<OneOrMany, E> {
                u64::try_from(v)
                    .map_err(|_| E::invalid_value(serde::de::Unexpected::Signed(v), &self))
                    .and_then(|v| self.visit_u64(v))
            }
            fn visit_seq<A: serde::de::SeqAccess<'de>>(self, seq: A) -> Result<OneOrMany, A::Error> {
                Vec::<usize>::deserialize(serde::de::value::SeqAccessDeserializer::new(seq)).map(OneOrMany::Many)
            }
        }
        d.deserialize_any(V)
    }
}

impl Default for RawPorts {
    fn default() -> Self {
        Ports::default().into()
    }
}

impl TryFrom<RawPorts> for Ports {
    type Error = String;
    fn try_from(r: RawPorts) -> Result<Ports, String> {
        let (output, more_outputs) = match r.output {
            OneOrMany::One(o) => (o, Vec::new()),
            OneOrMany::Many(list) => match list.split_first() {
                Some((first, rest)) => (*first, rest.to_vec()),
                None => return Err("`ports.output` = [] lists no particle: name one at least".into()),
            },
        };
        Ok(Ports { inputs: r.inputs, bias: r.bias, output, more_outputs, direction: r.direction })
    }
}

impl From<Ports> for RawPorts {
    fn from(p: Ports) -> RawPorts {
        let output = if p.more_outputs.is_empty() { OneOrMany::One(p.output) } else { OneOrMany::Many(p.outputs()) };
        RawPorts { inputs: p.inputs, bias: p.bias, output, direction: p.direction }
    }
}

impl Ports {
    /// The output particles, the first first.
    pub fn outputs(&self) -> Vec<usize> {
        std::iter::once(self.output).chain(self.more_outputs.iter().copied()).collect()
    }

    /// The driven particles: the inputs, then the bias ports.
    pub fn driven(&self) -> Vec<usize> {
        self.inputs.iter().chain(&self.bias).copied().collect()
    }

    /// The cases these ports have.
    pub fn case_set(&self) -> CaseSet {
        CaseSet { inputs: self.inputs.len(), bias: !self.bias.is_empty() }
    }

    /// Each driven particle's amplitude in `case` (inputs, then bias ports;
    /// 0 where not driven), padded with zeros to [`MAX_DRIVEN`].
    pub fn amplitudes(&self, case: Case, amplitude: f64) -> [f64; MAX_DRIVEN] {
        let mut a = [0.0; MAX_DRIVEN];
        for (k, v) in a.iter_mut().enumerate().take(self.inputs.len() + self.bias.len()) {
            let on = if k < self.inputs.len() { case.driven(k) } else { true };
            *v = if on { amplitude } else { 0.0 };
        }
        a
    }
}

/// The prescribed displacement of an active input: one sinusoid, or the
/// sum of several (`components`), each read at its own frequency.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "RawDrive", into = "RawDrive")]
pub struct Drive {
    /// Amplitude `A` of an input whose bit is 1 (length); with several
    /// components, the first one's. Default: 0.01.
    pub amplitude: f64,
    /// Angular frequency `omega` (1/time); with several components, the
    /// first one's. Default: 7.0.
    pub omega: f64,
    /// The components after the first, superposed on it (none: a single
    /// sinusoid). In a scene file the drive is then written as
    /// `components = [{ omega = 7.0, amplitude = 0.01 }, ...]`, the first
    /// entry standing for `omega` and `amplitude`.
    pub more: Vec<Component>,
}

impl Default for Drive {
    fn default() -> Self {
        Drive { amplitude: 0.01, omega: 7.0, more: Vec::new() }
    }
}

/// One sinusoidal component of a drive: `amplitude sin(omega t)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Component {
    /// Angular frequency (1/time).
    pub omega: f64,
    /// Amplitude (length).
    pub amplitude: f64,
}

/// The most components a drive may have.
pub const MAX_COMPONENTS: usize = 4;
/// The most periods of the first component a drive's common period may
/// hold.
pub const MAX_COMMON_PERIODS: usize = 32;
/// The highest harmonic of the common period a component may be.
const MAX_HARMONIC: usize = 256;

/// `[drive]` as written: `omega` and `amplitude`, or `components`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDrive {
    #[serde(skip_serializing_if = "Option::is_none")]
    amplitude: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    omega: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    components: Option<Vec<Component>>,
}

impl TryFrom<RawDrive> for Drive {
    type Error = String;
    fn try_from(r: RawDrive) -> Result<Drive, String> {
        let d = Drive::default();
        let Some(list) = r.components else {
            return Ok(Drive {
                amplitude: r.amplitude.unwrap_or(d.amplitude),
                omega: r.omega.unwrap_or(d.omega),
                more: Vec::new(),
            });
        };
        let Some(first) = list.first().copied() else {
            return Err(
                "`drive.components` is empty: list one component at least, or give `omega` and `amplitude`".into()
            );
        };
        if list.len() > MAX_COMPONENTS {
            return Err(format!(
                "`drive.components` lists {} components; at most {MAX_COMPONENTS} are allowed",
                list.len()
            ));
        }
        for (key, given, first) in [("omega", r.omega, first.omega), ("amplitude", r.amplitude, first.amplitude)] {
            if let Some(v) = given.filter(|v| v.to_bits() != first.to_bits()) {
                return Err(format!(
                    "`drive.{key}` = {v} disagrees with `drive.components[0].{key}` = {first}: give the components alone"
                ));
            }
        }
        Ok(Drive { amplitude: first.amplitude, omega: first.omega, more: list[1..].to_vec() })
    }
}

impl From<Drive> for RawDrive {
    fn from(d: Drive) -> RawDrive {
        if d.more.is_empty() {
            return RawDrive { amplitude: Some(d.amplitude), omega: Some(d.omega), components: None };
        }
        RawDrive { amplitude: None, omega: None, components: Some(d.components()) }
    }
}

impl Drive {
    /// Every component, the first (`omega`, `amplitude`) first.
    pub fn components(&self) -> Vec<Component> {
        let mut all = vec![Component { omega: self.omega, amplitude: self.amplitude }];
        all.extend(self.more.iter().copied());
        all
    }

    /// The drive's waveform for the dynamics: each component's frequency
    /// and its amplitude relative to the first's (an input's amplitude in
    /// a case scales the whole waveform).
    pub fn waveform(&self) -> crate::physics::dynamics::Waveform {
        crate::physics::dynamics::Waveform::new(
            self.components().iter().map(|c| (c.omega, c.amplitude / self.amplitude)).collect(),
        )
    }

    /// The common period of the components as the angular frequency
    /// `omega_0 = 2 pi / T` of which each component is a whole harmonic,
    /// with those harmonics (`omega_j = m_j omega_0`, to 1e-9 relative):
    /// `(omega, [1])` for one component. `None` when the frequencies have
    /// no common period of at most [`MAX_COMMON_PERIODS`] periods of the
    /// first.
    pub fn common_period(&self) -> Option<(f64, Vec<usize>)> {
        let all = self.components();
        (1..=MAX_COMMON_PERIODS).find_map(|q| {
            let base = self.omega / q as f64;
            let harmonics: Option<Vec<usize>> = all
                .iter()
                .map(|c| {
                    let r = c.omega / base;
                    let m = r.round();
                    (m >= 1.0 && m <= MAX_HARMONIC as f64 && (r - m).abs() <= 1e-9 * r).then_some(m as usize)
                })
                .collect();
            harmonics.map(|h| (base, h))
        })
    }

    /// The component whose frequency is `omega` (to 1e-9 relative), by index.
    pub fn component_at(&self, omega: f64) -> Option<usize> {
        self.components().iter().position(|c| (c.omega - omega).abs() <= 1e-9 * c.omega.abs())
    }
}

/// The most input ports a scene may have (each case is one pattern of
/// them, so there are at most `2^4 = 16` cases).
pub const MAX_INPUTS: usize = 4;

/// The most bias ports (driven in every case) a scene may have.
pub const MAX_BIAS: usize = 2;

/// The most driven particles: the inputs and the bias ports.
pub const MAX_DRIVEN: usize = MAX_INPUTS + MAX_BIAS;

/// Every case's label by the number of inputs and the case's bits.
const LABELS: [&[&str]; MAX_INPUTS] = [
    &["0", "1"],
    &["00", "01", "10", "11"],
    &["000", "001", "010", "011", "100", "101", "110", "111"],
    &[
        "0000", "0001", "0010", "0011", "0100", "0101", "0110", "0111", "1000", "1001", "1010", "1011", "1100", "1101",
        "1110", "1111",
    ],
];

/// Every case's gain key, as [`LABELS`].
const GAIN_KEYS: [&[&str]; MAX_INPUTS] = [
    &["G0", "G1"],
    &["G00", "G01", "G10", "G11"],
    &["G000", "G001", "G010", "G011", "G100", "G101", "G110", "G111"],
    &[
        "G0000", "G0001", "G0010", "G0011", "G0100", "G0101", "G0110", "G0111", "G1000", "G1001", "G1010", "G1011",
        "G1100", "G1101", "G1110", "G1111",
    ],
];

/// An input case: which inputs are driven, written as one digit per input
/// in the order of `ports.inputs` ("10": the first driven, the second
/// not). Bias ports are driven in every case, so with one the case with
/// no input driven ("00") is a case too.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct Case {
    /// The number of inputs (1..=[`MAX_INPUTS`]).
    inputs: u8,
    /// The label read as a binary number: the first input is the highest bit.
    bits: u8,
}

impl Case {
    /// Both of two inputs driven.
    pub const C11: Case = Case { inputs: 2, bits: 0b11 };
    /// Only the first of two inputs driven.
    pub const C10: Case = Case { inputs: 2, bits: 0b10 };
    /// Only the second of two inputs driven.
    pub const C01: Case = Case { inputs: 2, bits: 0b01 };
    /// Neither of two inputs driven (a case only with a bias port).
    pub const C00: Case = Case { inputs: 2, bits: 0 };

    /// The paper's cases (two inputs, no bias) in their canonical order.
    pub const ALL: [Case; 3] = [Case::C11, Case::C10, Case::C01];

    /// The case of `inputs` inputs whose label, read as a binary number, is
    /// `bits`, if there is one.
    pub fn of(inputs: usize, bits: usize) -> Option<Case> {
        ((1..=MAX_INPUTS).contains(&inputs) && bits < 1 << inputs)
            .then_some(Case { inputs: inputs as u8, bits: bits as u8 })
    }

    /// The label used in output keys, e.g. "11".
    pub fn label(self) -> &'static str {
        LABELS[self.inputs as usize - 1][self.bits as usize]
    }

    /// The gain's key, e.g. "G11".
    pub fn gain_key(self) -> &'static str {
        GAIN_KEYS[self.inputs as usize - 1][self.bits as usize]
    }

    /// The number of inputs of the scene the case belongs to.
    pub fn inputs(self) -> usize {
        self.inputs as usize
    }

    /// Whether input `k` (0-based, in the order of `ports.inputs`) is driven.
    pub fn driven(self, k: usize) -> bool {
        k < self.inputs() && self.bits >> (self.inputs() - 1 - k) & 1 == 1
    }

    /// How many inputs are driven.
    pub fn ones(self) -> usize {
        self.bits.count_ones() as usize
    }

    /// Parse a label, one digit 0 or 1 per input ("11", "010").
    pub fn from_label(s: &str) -> Option<Case> {
        let n = s.len();
        if !(1..=MAX_INPUTS).contains(&n) || !s.bytes().all(|b| matches!(b, b'0' | b'1')) {
            return None;
        }
        let bits = u8::from_str_radix(s, 2).ok()?;
        Some(Case { inputs: n as u8, bits })
    }

    /// Parse a gain's key, "G" and a label ("G11", "G010").
    pub fn from_gain_key(s: &str) -> Option<Case> {
        s.strip_prefix('G').and_then(Case::from_label)
    }

    /// The case's slot among all cases of its number of inputs (its bits).
    pub fn slot(self) -> usize {
        self.bits as usize
    }
}

/// Canonical order: by the number of inputs, then the labels read as
/// binary numbers from the largest down ("11" before "10" before "01").
impl Ord for Case {
    fn cmp(&self, other: &Case) -> std::cmp::Ordering {
        (self.inputs, other.bits).cmp(&(other.inputs, self.bits))
    }
}

impl PartialOrd for Case {
    fn partial_cmp(&self, other: &Case) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}

impl Serialize for Case {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.label())
    }
}

impl<'de> Deserialize<'de> for Case {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Case, D::Error> {
        let s = String::deserialize(d)?;
        Case::from_label(&s).ok_or_else(|| {
            serde::de::Error::custom(format!("{s:?} is not a case: one digit 0 or 1 per input, as \"10\""))
        })
    }
}

/// The cases of a port layout: every pattern of its inputs, the one with
/// none driven only when a bias port drives the packing then.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CaseSet {
    /// The number of inputs.
    pub inputs: usize,
    /// Whether there is a bias port.
    pub bias: bool,
}

impl CaseSet {
    /// The paper's: two inputs, no bias.
    pub const PAIR: CaseSet = CaseSet { inputs: 2, bias: false };

    /// Its cases in canonical order: the labels read as binary numbers,
    /// from the largest down ("11", "10", "01", then "00" with a bias).
    pub fn all(self) -> Vec<Case> {
        let n = self.inputs.clamp(1, MAX_INPUTS);
        let low = if self.bias { 0 } else { 1 };
        (low..1usize << n).rev().map(|b| Case { inputs: n as u8, bits: b as u8 }).collect()
    }

    /// Whether `case` is one of them.
    pub fn contains(self, case: Case) -> bool {
        case.inputs() == self.inputs && (self.bias || case.bits != 0)
    }

    /// The labels of its cases, for messages ("11, 10, 01").
    pub fn labels(self) -> String {
        self.all().iter().map(|c| c.label()).collect::<Vec<_>>().join(", ")
    }
}

/// The time step: a multiple of the disk diameter, or chosen automatically.
/// In a scene file: a number (the multiple of D) or the string "auto".
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TimeStep {
    /// `dt = value * D` (time, in units where D is a length and the contact
    /// stiffness and light mass are 1).
    Fraction(f64),
    /// From the largest eigenfrequency, `dt = safety * 2 / w_max`.
    Auto,
}

impl Serialize for TimeStep {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            TimeStep::Fraction(f) => s.serialize_f64(*f),
            TimeStep::Auto => s.serialize_str("auto"),
        }
    }
}

impl<'de> Deserialize<'de> for TimeStep {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = TimeStep;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a number (the time step as a multiple of D) or \"auto\"")
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<TimeStep, E> {
                Ok(TimeStep::Fraction(v))
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<TimeStep, E> {
                Ok(TimeStep::Fraction(v as f64))
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<TimeStep, E> {
                Ok(TimeStep::Fraction(v as f64))
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<TimeStep, E> {
                if v == "auto" {
                    Ok(TimeStep::Auto)
                } else {
                    Err(E::invalid_value(serde::de::Unexpected::Str(v), &self))
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// The integration scheme of the driven dynamics.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Scheme {
    /// Velocity Verlet with damping from the previous step's velocity, exactly
    /// as the published code (`docs/model.md` §5); first order in dt.
    Paper,
    /// Velocity Verlet with trapezoidal (implicit) damping; second order.
    SecondOrder,
}

/// How disk-disk contacts are found during dynamics and relaxation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum NeighborList {
    /// A Verlet list rebuilt at half its skin: never misses a contact.
    Exact,
    /// The published code's list (cut-off 1.2 D, rebuilt only after a move of
    /// 0.2 D), which can miss contacts (`docs/model.md` §5, §10).
    Published,
}

/// Integration of the driven dynamics.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Integration {
    /// Time step as a multiple of the diameter D, or "auto". Default: 0.025
    /// (D/40, the published value).
    pub dt: TimeStep,
    /// Safety factor of the automatic step, a fraction of the Verlet
    /// stability limit `2/w_max` (dimensionless). Default: 0.1.
    pub auto_safety: f64,
    /// Number of time steps per case. Default: 10000.
    pub steps: usize,
    /// Integration scheme. Default: "paper".
    pub scheme: Scheme,
    /// Contact search. Default: "exact".
    pub neighbor_list: NeighborList,
    /// Adaptive mode: if set, the time step is "auto" (whatever `dt` says) and the run is doubled
    /// until the lock-in gains change by less than this (relative) between
    /// a run and one half as long; the gains come with that error estimate.
    /// Default: none.
    pub tolerance: Option<f64>,
    /// Adaptive mode: the longest run (steps per case). Default: 4194304.
    pub max_steps: usize,
}

impl Default for Integration {
    fn default() -> Self {
        Integration {
            dt: TimeStep::Fraction(0.025),
            auto_safety: 0.1,
            steps: 10_000,
            scheme: Scheme::Paper,
            neighbor_list: NeighborList::Exact,
            tolerance: None,
            max_steps: 1 << 22,
        }
    }
}

/// The relaxation method.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RelaxMethod {
    /// Steepest descent `p += step * D * F` with unit masses.
    SteepestDescent,
    /// FIRE with unit masses (Bitzek et al. 2006, as the published code).
    Fire,
}

/// Relaxation to a force-balanced packing.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Relaxation {
    /// Method. Default: "steepest-descent".
    pub method: RelaxMethod,
    /// Stop when `sum_i (|Fx_i| + |Fy_i|)` is below this (force). Default: 1e-11.
    pub tolerance: f64,
    /// Step cap. Default: 100000.
    pub max_steps: usize,
    /// Steepest-descent step per unit force, in units of D (the published
    /// code's `0.1 * dt` with `dt = D/40`). Default: 0.0025.
    pub sd_step: f64,
    /// FIRE initial step as a multiple of `D*sqrt(k_min)`, with `k_min` the
    /// smallest contact stiffness the material can have. Default: 0.01.
    pub fire_dt0: f64,
    /// FIRE: steps of downhill motion before the step may grow. Default: 20.
    pub fire_n_delay: usize,
    /// FIRE: stop after this many consecutive uphill steps. Default: 2000.
    pub fire_max_uphill: usize,
    /// FIRE: step growth factor. Default: 1.1.
    pub fire_f_inc: f64,
    /// FIRE: step shrink factor. Default: 0.5.
    pub fire_f_dec: f64,
    /// FIRE: initial mixing parameter. Default: 0.15.
    pub fire_alpha_start: f64,
    /// FIRE: mixing decay factor. Default: 0.99.
    pub fire_f_alpha: f64,
    /// FIRE: largest step, a multiple of the initial step. Default: 10.
    pub fire_dt_max: f64,
    /// FIRE: smallest step, a multiple of the initial step. Default: 0.05.
    pub fire_dt_min: f64,
}

impl Default for Relaxation {
    fn default() -> Self {
        Relaxation {
            method: RelaxMethod::SteepestDescent,
            tolerance: 1e-11,
            max_steps: 100_000,
            sd_step: 0.0025,
            fire_dt0: 0.01,
            fire_n_delay: 20,
            fire_max_uphill: 2000,
            fire_f_inc: 1.1,
            fire_f_dec: 0.5,
            fire_alpha_start: 0.15,
            fire_f_alpha: 0.99,
            fire_dt_max: 10.0,
            fire_dt_min: 0.05,
        }
    }
}

/// How a gain is read from a signal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Estimator {
    /// The published code's FFT interpolation over the last part of the run
    /// (`docs/model.md` §6).
    Paper,
    /// Least-squares lock-in at the exact drive frequency over whole periods
    /// after the settling time.
    LockIn,
    /// The steady state itself: the periodic orbit of the driven packing,
    /// found by Newton shooting, read by the exact Fourier coefficient at
    /// the drive frequency over one period (`docs/model.md` §6).
    Steady,
}

/// Measurement of gains.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Measurement {
    /// Estimator. Default: "paper".
    pub estimator: Estimator,
    /// Paper estimator: the fraction of the run, at its end, that is
    /// transformed (dimensionless). Default: 0.5 (the second half).
    pub window: f64,
    /// Lock-in: simulated time to wait before measuring (time). Default:
    /// none, meaning half the run.
    pub settle: Option<f64>,
}

impl Default for Measurement {
    fn default() -> Self {
        Measurement { estimator: Estimator::Paper, window: 0.5, settle: None }
    }
}

/// The built-in fitness functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FitnessKind {
    /// `G11 / ((G10 + G01)/2)`.
    AndNess,
    /// `((G10 + G01)/2) / G11`.
    XorNess,
    /// Width of the widest gap between consecutive eigenfrequencies.
    BandGap,
    /// The gain of case 11 alone (reads one case).
    G11,
}

impl FitnessKind {
    /// The cases the fitness reads, of those of `set`: for AND-ness and
    /// XOR-ness every case with an input driven (the paper's 11, 10, 01 for
    /// two inputs), for `g11` the one with every input driven.
    pub fn cases_read(self, set: CaseSet) -> Vec<Case> {
        let driven = set.all().into_iter().filter(|c| c.ones() > 0);
        match self {
            FitnessKind::AndNess | FitnessKind::XorNess => driven.collect(),
            FitnessKind::G11 => driven.take(1).collect(),
            FitnessKind::BandGap => Vec::new(),
        }
    }

    /// Whether the fitness reads the modes.
    pub fn reads_modes(self) -> bool {
        self == FitnessKind::BandGap
    }
}

/// The fitness a genome is scored by (higher is better).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Fitness {
    /// Which fitness. Default: "and-ness".
    pub kind: FitnessKind,
    /// The objectives of a multi-objective search (`evolve --algorithm
    /// nsga2`), each maximised: a built-in fitness by name ("and-ness",
    /// "xor-ness", "band-gap", "g11"), a gate at one of the drive's
    /// frequencies as its truth table (`"and@7"`, `"xor@10.5"`, or the
    /// outputs wanted in the cases 11, 10, 01 as three bits, `"010@7"`), or
    /// an expression over G11, G10, G01, band_gap, gap_low, gap_high,
    /// `gain(case, omega)` and, in steady state, periodic (the number of
    /// cases that settle on a periodic orbit), in the language of
    /// `rescore`, as `["and-ness", "G11"]`. The built-in names and G11,
    /// G10, G01 read the drive's first frequency. The cases and modes they
    /// read are simulated. Default: empty, meaning `kind` alone.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub objectives: Vec<String>,
}

impl Default for Fitness {
    fn default() -> Self {
        Fitness { kind: FitnessKind::AndNess, objectives: Vec::new() }
    }
}

impl Fitness {
    /// The objectives, parsed for the cases of `set`: those listed, or
    /// `kind` alone. (Validation refuses a scene with an objective that
    /// does not parse; one built in code without validation loses it here.)
    pub fn objectives(&self, set: CaseSet) -> Vec<objective::Objective> {
        if self.objectives.is_empty() {
            return vec![objective::Objective::kind(self.kind)];
        }
        self.listed_objectives(set)
    }

    /// The objectives the scene lists (none when it lists none).
    pub fn listed_objectives(&self, set: CaseSet) -> Vec<objective::Objective> {
        self.named_objectives(set).into_iter().map(|(_, o)| o).collect()
    }

    /// [`Fitness::listed_objectives`], each with its text as the scene
    /// writes it.
    pub fn named_objectives(&self, set: CaseSet) -> Vec<(String, objective::Objective)> {
        self.objectives
            .iter()
            .filter_map(|t| objective::Objective::parse(t, set).ok().map(|o| (t.clone(), o)))
            .collect()
    }

    /// Whether the fitness or an objective reads the modes.
    pub fn reads_modes(&self, set: CaseSet) -> bool {
        self.kind.reads_modes() || self.objectives(set).iter().any(|o| o.reads_modes())
    }
}

/// Rules for genomes.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GenomeRules {
    /// If set, a genome must have exactly this many 0 bits. Default: none.
    pub zeros: Option<usize>,
    /// A genome to evaluate when none is given. Default: none (all zeros, or
    /// the first `zeros` particles light when `zeros` is set).
    pub example: Option<String>,
    /// Whether the ports are genes: "fixed" (those of `[ports]`), "rows"
    /// (each input anywhere on the bottom row, the output anywhere on the
    /// top row) or "anywhere" (any disks). A genome then ends with its
    /// ports, `BITS:I1,I2:OUT` (`010...1:1,4:26`); one without them has the
    /// ports of `[ports]`. Bias disks stay where `[ports]` puts them.
    /// Default: "fixed".
    #[serde(skip_serializing_if = "PortGenes::is_fixed")]
    pub ports: PortGenes,
    /// If set, a genome also chooses each disk's size: the diameters of
    /// size bit 0 and 1, relative to the lattice's common diameter `D`
    /// (each in [0.5, 1.5]), as `sizes = [0.9, 1.1]`. The sizes are a second
    /// string of one 0/1 per disk after the bits, `BITS/SIZES` (before any
    /// ports); without it every disk has the first size. The packing is
    /// relaxed for each genome. Default: none (every disk of diameter `D`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sizes: Option<[f64; 2]>,
}

/// Where a genome may put the ports ([`GenomeRules::ports`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PortGenes {
    /// The ports of `[ports]`.
    #[default]
    Fixed,
    /// Inputs on the bottom row, the output on the top row.
    Rows,
    /// Any disks.
    Anywhere,
}

impl PortGenes {
    /// Whether the ports are not genes.
    pub fn is_fixed(&self) -> bool {
        *self == PortGenes::Fixed
    }
}

/// Search settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Search {
    /// AFPO population size. Default: 50.
    pub population: usize,
    /// AFPO generations. Default: 200.
    pub generations: usize,
    /// Independent AFPO replicates. Default: 3.
    pub replicates: usize,
    /// Per-bit mutation probability (dimensionless). Default: 0.05.
    pub mutation_rate: f64,
    /// Random-search samples. Default: 5000.
    pub samples: usize,
}

impl Default for Search {
    fn default() -> Self {
        Search { population: 50, generations: 200, replicates: 3, mutation_rate: 0.05, samples: 5000 }
    }
}

/// The presets embedded in the binary: (name, TOML).
pub const PRESETS: [(&str, &str); 14] = [
    ("and-mass", include_str!("presets/and-mass.toml")),
    ("and-stiffness", include_str!("presets/and-stiffness.toml")),
    ("xor-mass", include_str!("presets/xor-mass.toml")),
    ("xor-stiffness", include_str!("presets/xor-stiffness.toml")),
    ("bandgap-mass", include_str!("presets/bandgap-mass.toml")),
    ("and-mass-steady", include_str!("presets/and-mass-steady.toml")),
    ("xor-mass-steady", include_str!("presets/xor-mass-steady.toml")),
    ("and-stiffness-steady", include_str!("presets/and-stiffness-steady.toml")),
    ("xor-stiffness-steady", include_str!("presets/xor-stiffness-steady.toml")),
    ("and-mass-steady-pareto", include_str!("presets/and-mass-steady-pareto.toml")),
    ("and-xor-mass-steady", include_str!("presets/and-xor-mass-steady.toml")),
    ("nand-nand-mass-steady", include_str!("presets/nand-nand-mass-steady.toml")),
    ("and-mass-steady-10x12", include_str!("presets/and-mass-steady-10x12.toml")),
    ("half-adder-mass-steady", include_str!("presets/half-adder-mass-steady.toml")),
];

/// The largest scene file read (a scene is a few kilobytes).
const MAX_SCENE_BYTES: u64 = 1 << 20;

/// The preset `cargo run --release` uses.
pub const DEFAULT_PRESET: &str = "and-mass";

/// A scene together with where it came from.
#[derive(Debug, Clone)]
pub struct LoadedScene {
    /// The parsed, validated scene.
    pub scene: Scene,
    /// The TOML text as given.
    pub source: String,
    /// The preset name, if it came from one.
    pub preset: Option<String>,
    /// Where it came from, for messages: a file path or "preset NAME".
    pub origin: String,
}

impl Scene {
    /// Parse and validate a TOML scene; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Scene, Error> {
        let scene: Scene = toml::from_str(text).map_err(|e| Error::Scene {
            origin: origin.to_string(),
            key: None,
            message: e.to_string(),
        })?;
        scene.validate().map_err(|e| Error::Scene {
            origin: origin.to_string(),
            key: Some(e.key),
            message: e.message,
        })?;
        Ok(scene)
    }

    /// The scene as TOML text; parsing it back gives an identical scene.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a scene always serializes")
    }

    /// Load a preset by name or a scene file by path.
    pub fn load(name_or_path: &str) -> Result<LoadedScene, Error> {
        if let Some((name, text)) = PRESETS.iter().find(|(n, _)| *n == name_or_path) {
            let origin = format!("preset {name}");
            let scene = Scene::from_toml(text, &origin)?;
            return Ok(LoadedScene { scene, source: text.to_string(), preset: Some(name.to_string()), origin });
        }
        let path = Path::new(name_or_path);
        if !path.exists() {
            let names: Vec<&str> = PRESETS.iter().map(|(n, _)| *n).collect();
            return Err(Error::Scene {
                origin: name_or_path.to_string(),
                key: None,
                message: format!("no such file, and not a preset name (presets: {})", names.join(", ")),
            });
        }
        // A FIFO or a device would block the read or never end: only a
        // regular file of a sane size is a scene.
        let meta = std::fs::metadata(path).map_err(|e| Error::Io { path: name_or_path.to_string(), source: e })?;
        if !meta.is_file() || meta.len() > MAX_SCENE_BYTES {
            return Err(Error::Scene {
                origin: name_or_path.to_string(),
                key: None,
                message: format!(
                    "not a scene file (a regular file of at most {MAX_SCENE_BYTES} bytes; this is {})",
                    if meta.is_file() { format!("{} bytes", meta.len()) } else { "not a regular file".into() }
                ),
            });
        }
        let text =
            std::fs::read_to_string(path).map_err(|e| Error::Io { path: name_or_path.to_string(), source: e })?;
        let scene = Scene::from_toml(&text, name_or_path)?;
        Ok(LoadedScene { scene, source: text, preset: None, origin: name_or_path.to_string() })
    }

    /// Number of particles (saturating: validation refuses a lattice whose
    /// product overflows, or exceeds [`limits::PARTICLES`]).
    pub fn particles(&self) -> usize {
        self.lattice.rows.saturating_mul(self.lattice.columns)
    }

    /// The drive's further components: positive, finite, distinct, and
    /// with a common period (see [`Drive::common_period`]).
    fn validate_components(&self) -> Result<(), InvalidValue> {
        let d = &self.drive;
        if d.more.is_empty() {
            return Ok(());
        }
        let all = d.components();
        for (k, c) in all.iter().enumerate() {
            for (name, v) in [("omega", c.omega), ("amplitude", c.amplitude)] {
                if !(v.is_finite() && v > 0.0) {
                    let key = format!("drive.components[{k}].{name}");
                    return Err(InvalidValue::new(&key, format!("`{key}` must be a positive number, got {v}")));
                }
            }
            if let Some(j) = all[..k].iter().position(|o| (o.omega - c.omega).abs() <= 1e-9 * c.omega) {
                let key = format!("drive.components[{k}].omega");
                return Err(InvalidValue::new(
                    &key,
                    format!(
                        "`{key}` = {} repeats `drive.components[{j}].omega`: each component needs its own frequency",
                        c.omega
                    ),
                ));
            }
        }
        if d.common_period().is_none() {
            let list: Vec<String> = all.iter().map(|c| crate::io::number(c.omega)).collect();
            return Err(InvalidValue::new(
                "drive.components",
                format!(
                    "`drive.components`: the frequencies {} have no common period within {MAX_COMMON_PERIODS} periods of the first: \
                     choose frequencies in ratios of small whole numbers (such as 7 and 10.5)",
                    list.join(", ")
                ),
            ));
        }
        Ok(())
    }

    /// Check every value; the message names the key and the value.
    pub fn validate(&self) -> Result<(), InvalidValue> {
        fn positive(key: &str, v: f64) -> Result<(), InvalidValue> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(InvalidValue::new(key, format!("`{key}` must be a positive number, got {v}")))
            }
        }
        fn at_most(key: &str, v: usize, max: usize) -> Result<(), InvalidValue> {
            limits::at_most(key, v, max).map_err(|message| InvalidValue::new(key, message))
        }
        fn non_negative(key: &str, v: f64) -> Result<(), InvalidValue> {
            if v.is_finite() && v >= 0.0 {
                Ok(())
            } else {
                Err(InvalidValue::new(key, format!("`{key}` must be a non-negative number, got {v}")))
            }
        }
        let l = &self.lattice;
        if l.rows < 1 {
            return Err(InvalidValue::new(
                "lattice.rows",
                format!("`lattice.rows` must be at least 1, got {}", l.rows),
            ));
        }
        if l.columns < 2 {
            return Err(InvalidValue::new(
                "lattice.columns",
                format!("`lattice.columns` must be at least 2, got {}", l.columns),
            ));
        }
        match l.rows.checked_mul(l.columns) {
            Some(n) if n <= limits::PARTICLES => {}
            product => {
                let count = product.map_or_else(|| "more than can be counted".to_string(), |n| n.to_string());
                return Err(InvalidValue::new(
                    "lattice.rows",
                    format!(
                        "`lattice.rows` x `lattice.columns` = {} x {} = {count} particles; at most {} are supported",
                        l.rows,
                        l.columns,
                        limits::PARTICLES
                    ),
                ));
            }
        }
        positive("lattice.spacing", l.spacing)?;
        non_negative("lattice.compression", l.compression)?;
        positive("material.values[0]", self.material.values[0])?;
        positive("material.values[1]", self.material.values[1])?;
        if let Some(t) = &self.effects.tether {
            positive("effects.tether.k", t.k)?;
        }
        if let Some(d) = &self.effects.damping {
            non_negative("effects.damping.b", d.b)?;
        }
        for &e in &self.effects.modes_from {
            if !e.conservative() {
                return Err(InvalidValue::new(
                    "effects.modes_from",
                    format!(
                        "`effects.modes_from` names \"{}\", which has no energy and cannot build the modes",
                        e.name()
                    ),
                ));
            }
            if !self.effect_set().contains(e) {
                return Err(InvalidValue::new(
                    "effects.modes_from",
                    format!("`effects.modes_from` names {e:?}, which the scene's effects do not use"),
                ));
            }
        }
        let n = self.particles();
        self.validate_ports()?;
        if self.needs_dynamics() {
            // Gains divide by the inputs' amplitudes: a drive of zero would
            // make every gain a division by zero.
            positive("drive.amplitude", self.drive.amplitude)?;
        } else {
            non_negative("drive.amplitude", self.drive.amplitude)?;
        }
        positive("drive.omega", self.drive.omega)?;
        self.validate_components()?;
        match self.integration.dt {
            TimeStep::Fraction(f) => positive("integration.dt", f)?,
            TimeStep::Auto => {}
        }
        positive("integration.auto_safety", self.integration.auto_safety)?;
        if let Some(t) = self.integration.tolerance {
            positive("integration.tolerance", t)?;
        }
        if self.integration.auto_safety >= 1.0 {
            return Err(InvalidValue::new(
                "integration.auto_safety",
                format!(
                    "`integration.auto_safety` must be below 1 (a fraction of the stability limit), got {}",
                    self.integration.auto_safety
                ),
            ));
        }
        if self.needs_dynamics() && self.integration.steps < 16 {
            return Err(InvalidValue::new(
                "integration.steps",
                format!("`integration.steps` must be at least 16, got {}", self.integration.steps),
            ));
        }
        at_most("integration.steps", self.integration.steps, limits::STEPS)?;
        at_most("integration.max_steps", self.integration.max_steps, limits::STEPS)?;
        let r = &self.relaxation;
        at_most("relaxation.max_steps", r.max_steps, limits::RELAXATION_STEPS)?;
        positive("relaxation.tolerance", r.tolerance)?;
        positive("relaxation.sd_step", r.sd_step)?;
        positive("relaxation.fire_dt0", r.fire_dt0)?;
        positive("relaxation.fire_f_inc", r.fire_f_inc)?;
        positive("relaxation.fire_f_dec", r.fire_f_dec)?;
        positive("relaxation.fire_alpha_start", r.fire_alpha_start)?;
        positive("relaxation.fire_f_alpha", r.fire_f_alpha)?;
        positive("relaxation.fire_dt_max", r.fire_dt_max)?;
        positive("relaxation.fire_dt_min", r.fire_dt_min)?;
        let m = &self.measurement;
        if !(m.window > 0.0 && m.window <= 1.0) {
            return Err(InvalidValue::new(
                "measurement.window",
                format!("`measurement.window` must be in (0, 1], got {}", m.window),
            ));
        }
        if let Some(s) = m.settle {
            non_negative("measurement.settle", s)?;
        }
        if let Some(z) = self.genome.zeros {
            if z > n {
                return Err(InvalidValue::new(
                    "genome.zeros",
                    format!("`genome.zeros` = {z} exceeds the {n} particles"),
                ));
            }
        }
        if let Some(ex) = &self.genome.example {
            crate::scene::genome::Genome::problems(ex, self)
                .map_err(|e| InvalidValue::new("genome.example", format!("`genome.example`: {e}")))?;
        }
        if self.fitness.objectives.len() > limits::OBJECTIVES {
            return Err(InvalidValue::new(
                "fitness.objectives",
                format!(
                    "`fitness.objectives` lists {}; at most {} are supported",
                    self.fitness.objectives.len(),
                    limits::OBJECTIVES
                ),
            ));
        }
        for (k, text) in self.fitness.objectives.iter().enumerate() {
            if text.len() > limits::EXPRESSION_BYTES {
                return Err(InvalidValue::new(
                    "fitness.objectives",
                    format!(
                        "`fitness.objectives[{k}]` is {} bytes long; at most {} are read",
                        text.len(),
                        limits::EXPRESSION_BYTES
                    ),
                ));
            }
            let o = objective::Objective::parse(text, self.ports.case_set()).map_err(|e| {
                InvalidValue::new("fitness.objectives", format!("`fitness.objectives[{k}]` = {text:?}: {e}"))
            })?;
            if let Some(w) = o.gate_omega().filter(|&w| self.drive.component_at(w).is_none()) {
                let list: Vec<String> = self.drive.components().iter().map(|c| crate::io::number(c.omega)).collect();
                return Err(InvalidValue::new(
                    "fitness.objectives",
                    format!(
                        "`fitness.objectives[{k}]` = {text:?} reads omega = {}, which is not a frequency of the drive \
                         (its frequencies: {})",
                        crate::io::number(w),
                        list.join(", ")
                    ),
                ));
            }
            // `gain(case, omega)` must name a case and a frequency of the
            // drive: tried on gains of 1 at the drive's frequencies.
            if let Some(g) = o.foreign_gains(self.ports.case_set()).first() {
                return Err(InvalidValue::new(
                    "fitness.objectives",
                    format!(
                        "`fitness.objectives[{k}]` = {text:?} reads {g}, not a case of these ports (their cases: {})",
                        self.ports.case_set().labels()
                    ),
                ));
            }
            // Each output named, so that a call naming another is refused.
            if let Some(out) = o.gate_output().filter(|g| !self.ports.outputs().contains(g)) {
                return Err(InvalidValue::new(
                    "fitness.objectives",
                    format!(
                        "`fitness.objectives[{k}]` = {text:?} reads output {out}, not an output particle \
                         (`ports.output` = {:?})",
                        self.ports.outputs()
                    ),
                ));
            }
            let ones: crate::evaluate::Gains = self.ports.case_set().all().into_iter().map(|c| (c, 1.0)).collect();
            let mut trial = crate::evaluate::gains::empty_spectrum(&self.ports, &self.drive);
            for (a, o) in trial.iter_mut().zip(
                self.ports.outputs().into_iter().flat_map(|o| std::iter::repeat_n(o, self.drive.components().len())),
            ) {
                (a.output, a.gains) = (Some(o), ones);
            }
            let gap = crate::physics::modes::BandGap { width: 1.0, low: 1.0, high: 2.0 };
            if let Err(e) = o.value(&trial, Some(gap), Some(3)) {
                let m = e.to_string();
                if let Some(at) = m.find(crate::evaluate::fitness::GAIN_CALL_ERROR) {
                    let why = &m[at..];
                    return Err(InvalidValue::new(
                        "fitness.objectives",
                        format!("`fitness.objectives[{k}]` = {text:?}: {why}"),
                    ));
                }
            }
            if o.reads_periodic() && self.measurement.estimator != Estimator::Steady {
                return Err(InvalidValue::new(
                    "fitness.objectives",
                    format!(
                        "`fitness.objectives[{k}]` = {text:?} reads `periodic`, which only the estimator \"steady\" \
                         measures (this scene's is \"{}\")",
                        self.measurement.estimator.name()
                    ),
                ));
            }
        }
        if self.search.population < 2 {
            return Err(InvalidValue::new(
                "search.population",
                format!("`search.population` must be at least 2, got {}", self.search.population),
            ));
        }
        let sr = &self.search;
        at_most("search.population", sr.population, limits::POPULATION)?;
        at_most("search.generations", sr.generations, limits::GENERATIONS)?;
        at_most("search.replicates", sr.replicates, limits::REPLICATES)?;
        at_most("search.samples", sr.samples, limits::SAMPLES)?;
        if !(0.0..=1.0).contains(&self.search.mutation_rate) {
            return Err(InvalidValue::new(
                "search.mutation_rate",
                format!("`search.mutation_rate` must be in [0, 1], got {}", self.search.mutation_rate),
            ));
        }
        Ok(())
    }

    /// The ports name distinct particles, 2 to [`MAX_INPUTS`] inputs and at
    /// most [`MAX_BIAS`] bias ports.
    fn validate_ports(&self) -> Result<(), InvalidValue> {
        let n = self.particles();
        let p = &self.ports;
        if !(2..=MAX_INPUTS).contains(&p.inputs.len()) {
            return Err(InvalidValue::new(
                "ports.inputs",
                format!("`ports.inputs` lists {} particles; a gate has 2 to {MAX_INPUTS} inputs", p.inputs.len()),
            ));
        }
        if p.bias.len() > MAX_BIAS {
            return Err(InvalidValue::new(
                "ports.bias",
                format!("`ports.bias` lists {} particles; at most {MAX_BIAS} are supported", p.bias.len()),
            ));
        }
        let named = p.inputs.iter().map(|&i| ("inputs", i)).chain(p.bias.iter().map(|&i| ("bias", i)));
        let mut seen: Vec<(&str, usize)> = Vec::new();
        for (k, (key, i)) in named.enumerate() {
            let at = if key == "inputs" { k } else { k - p.inputs.len() };
            let field = format!("ports.{key}");
            if i >= n {
                return Err(InvalidValue::new(&field, format!("`ports.{key}[{at}]` = {i} is not a particle (0..{n})")));
            }
            if let Some((other, _)) = seen.iter().find(|s| s.1 == i) {
                return Err(InvalidValue::new(
                    &field,
                    format!("`ports.{key}[{at}]` = {i} names a particle `ports.{other}` already names"),
                ));
            }
            seen.push((key, i));
        }
        let outputs = p.outputs();
        if outputs.len() > MAX_OUTPUTS {
            return Err(InvalidValue::new(
                "ports.output",
                format!("`ports.output` lists {} particles; at most {MAX_OUTPUTS} are supported", outputs.len()),
            ));
        }
        for (k, &o) in outputs.iter().enumerate() {
            let name = if outputs.len() == 1 { "`ports.output`".to_string() } else { format!("`ports.output[{k}]`") };
            if o >= n {
                return Err(InvalidValue::new("ports.output", format!("{name} = {o} is not a particle (0..{n})")));
            }
            if let Some((key, _)) = seen.iter().find(|s| s.1 == o) {
                let what = match *key {
                    "inputs" => "an input",
                    "bias" => "a bias port",
                    _ => "an earlier output",
                };
                return Err(InvalidValue::new("ports.output", format!("{name} = {o} is also {what}")));
            }
            seen.push(("output", o));
        }
        if let Some(s) = self.genome.sizes {
            if !s.iter().all(|v| (0.5..=1.5).contains(v)) {
                return Err(InvalidValue::new(
                    "genome.sizes",
                    format!("`genome.sizes` = [{}, {}]: each relative diameter must be in [0.5, 1.5]", s[0], s[1]),
                ));
            }
        }
        if !self.genome.ports.is_fixed() {
            if !p.more_outputs.is_empty() {
                return Err(InvalidValue::new(
                    "genome.ports",
                    format!(
                        "`genome.ports` = {:?} places one output, but `ports.output` lists {}: \
                         fix the ports or read one output",
                        self.genome.ports,
                        p.more_outputs.len() + 1
                    ),
                ));
            }
            let (ins, outs) = self.port_sites();
            let n_in = p.inputs.len();
            if ins.len() < n_in || !(outs.len() > n_in || outs.iter().any(|o| !ins.contains(o))) {
                return Err(InvalidValue::new(
                    "genome.ports",
                    format!(
                        "`genome.ports` = {:?} leaves {} sites for {n_in} inputs and {} for the output: too few",
                        self.genome.ports,
                        ins.len(),
                        outs.len()
                    ),
                ));
            }
        }
        if let Some(c) = self.cases.iter().find(|c| !p.case_set().contains(**c)) {
            return Err(InvalidValue::new(
                "cases",
                format!(
                    "`cases` lists {:?}, not a case of these ports (their cases: {})",
                    c.label(),
                    p.case_set().labels()
                ),
            ));
        }
        Ok(())
    }

    /// Where a genome may put the inputs and the output (by
    /// `genome.ports`; none when the ports are fixed): the disks of the
    /// bottom row and of the top row, or every disk; never a bias disk.
    pub fn port_sites(&self) -> (Vec<usize>, Vec<usize>) {
        let (n, c) = (self.particles(), self.lattice.columns);
        let free = |i: &usize| !self.ports.bias.contains(i);
        match self.genome.ports {
            PortGenes::Fixed => (Vec::new(), Vec::new()),
            PortGenes::Rows => ((0..c.min(n)).filter(free).collect(), (n.saturating_sub(c)..n).filter(free).collect()),
            PortGenes::Anywhere => ((0..n).filter(free).collect(), (0..n).filter(free).collect()),
        }
    }

    /// The scene with the ports a genome carries, if it carries any.
    pub fn with_ports_of(&self, genome: &genome::Genome) -> std::borrow::Cow<'_, Scene> {
        match &genome.ports {
            Some(p) if p.inputs != self.ports.inputs || p.output != self.ports.output => {
                let mut s = self.clone();
                s.ports.inputs = p.inputs.clone();
                s.ports.output = p.output;
                std::borrow::Cow::Owned(s)
            }
            _ => std::borrow::Cow::Borrowed(self),
        }
    }

    /// The cases this scene simulates: those the fitness and the objectives
    /// read plus any the scene lists, in canonical order.
    pub fn simulated_cases(&self) -> Vec<Case> {
        let set = self.ports.case_set();
        let mut read = self.fitness.kind.cases_read(set);
        if !self.fitness.objectives.is_empty() {
            read.extend(self.fitness.objectives(set).iter().flat_map(|o| o.cases_read(set)));
        }
        set.all().into_iter().filter(|c| read.contains(c) || self.cases.contains(c)).collect()
    }

    /// Whether any driven dynamics is run.
    pub fn needs_dynamics(&self) -> bool {
        !self.simulated_cases().is_empty()
    }

    /// Whether the equilibrium can depend on the genome. With a mass contrast
    /// it cannot: forces do not depend on masses.
    pub fn genome_moves_equilibrium(&self) -> bool {
        let contacts = self.effects.contact || self.effects.walls;
        let sizes = self.genome.sizes.is_some_and(|s| s[0] != s[1]);
        contacts
            && (sizes
                || (self.material.contrast == Contrast::Stiffness
                    && self.material.values[0] != self.material.values[1]))
    }

    /// The effects the scene uses (damping only with `b > 0`).
    pub fn effect_set(&self) -> EffectSet {
        let e = &self.effects;
        let mut s = EffectSet::NONE;
        for (used, effect) in [
            (e.contact, Effect::Contact),
            (e.walls, Effect::Walls),
            (e.tether.is_some(), Effect::Tether),
            (e.damping.as_ref().is_some_and(|d| d.b > 0.0), Effect::Damping),
        ] {
            if used {
                s = s.with(effect);
            }
        }
        s
    }

    /// The effects that build the modes: `effects.modes_from`, or every
    /// conservative effect the scene uses.
    pub fn mode_effects(&self) -> EffectSet {
        if self.effects.modes_from.is_empty() {
            self.effect_set().conservative()
        } else {
            EffectSet::of(&self.effects.modes_from)
        }
    }
}

impl Named for Contrast {}
impl Named for PairRule {}
impl Named for Effect {}
impl Named for Direction {}
impl Named for Scheme {}
impl Named for NeighborList {}
impl Named for RelaxMethod {}
impl Named for Estimator {}
impl Named for FitnessKind {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_the_serde_names_both_ways() {
        assert_eq!(Estimator::LockIn.name(), "lock-in");
        assert_eq!(FitnessKind::from_name("and-ness"), Some(FitnessKind::AndNess));
        assert_eq!(RelaxMethod::SteepestDescent.name(), "steepest-descent");
        assert_eq!(Scheme::from_name("second_order"), None);
        for k in [FitnessKind::AndNess, FitnessKind::XorNess, FitnessKind::BandGap, FitnessKind::G11] {
            assert_eq!(FitnessKind::from_name(&k.name()), Some(k));
        }
    }
}

#[cfg(test)]
mod drive_tests {
    use super::*;

    fn drive(omegas: &[f64]) -> Drive {
        let more = omegas[1..].iter().map(|&omega| Component { omega, amplitude: 0.01 }).collect();
        Drive { omega: omegas[0], amplitude: 0.01, more }
    }

    #[test]
    fn the_common_period_is_the_smallest_one_holding_whole_periods_of_every_component() {
        assert_eq!(drive(&[7.0]).common_period(), Some((7.0, vec![1])));
        assert_eq!(drive(&[7.0, 10.5]).common_period(), Some((3.5, vec![2, 3])));
        assert_eq!(drive(&[7.0, 14.0]).common_period(), Some((7.0, vec![1, 2])));
        let (base, h) = drive(&[6.0, 4.0, 9.0]).common_period().unwrap();
        assert_eq!((base, h), (1.0, vec![6, 4, 9]));
        // A ratio of no small whole numbers has none.
        assert_eq!(drive(&[7.0, 7.0 * std::f64::consts::SQRT_2]).common_period(), None);
    }

    #[test]
    fn a_drive_of_several_components_reads_and_writes_as_its_list() {
        let text = "components = [{ omega = 7.0, amplitude = 0.01 }, { omega = 10.5, amplitude = 0.02 }]";
        let d: Drive = toml::from_str(text).unwrap();
        assert_eq!((d.omega, d.amplitude), (7.0, 0.01));
        assert_eq!(d.more, vec![Component { omega: 10.5, amplitude: 0.02 }]);
        assert_eq!(d.waveform().components(), &[(7.0, 1.0), (10.5, 2.0)]);
        let back: Drive = toml::from_str(&toml::to_string(&d).unwrap()).unwrap();
        assert_eq!(back, d);
        // One component is written as omega and amplitude, as always.
        let one: Drive = toml::from_str("omega = 5.0").unwrap();
        assert_eq!(toml::to_string(&one).unwrap(), "amplitude = 0.01\nomega = 5.0\n");
    }
}
