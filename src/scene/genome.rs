//! Genomes: one bit per particle, where the scene asks for it one size
//! bit per particle (`genome.sizes`), and, where the scene makes the ports
//! genes (`genome.ports`), where the inputs and the output are.

use crate::error::Error;
use crate::scene::{PortGenes, Scene};
use rand::Rng;

/// One bit per particle; `bits[i]` selects particle i's material. Written
/// as the bits (`0101...`), then, where it carries sizes, `/` and the size
/// bits, then, where it carries ports, `:I1,I2:OUT`.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Genome {
    /// The bits, 0 or 1.
    pub bits: Vec<u8>,
    /// Each disk's size bit (only where the scene's `genome.sizes` lets
    /// it); none: every disk of the first size.
    pub sizes: Option<Vec<u8>>,
    /// The ports it places (only where the scene's `genome.ports` lets it);
    /// none: the scene's `[ports]`.
    pub ports: Option<PortChoice>,
}

/// The ports a genome places: its inputs, in order, and its output.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct PortChoice {
    /// The input disks.
    pub inputs: Vec<usize>,
    /// The output disk.
    pub output: usize,
}

/// The longest genome text read (a 40 x 40 lattice's bits and its ports
/// fit many times over).
const MAX_TEXT: usize = 1 << 16;

impl Genome {
    /// Parse a string of '0' and '1' of the scene's length, then its sizes
    /// (`/SIZES`) and ports (`:I1,I2:OUT`) where the scene lets a genome
    /// choose them, obeying its rules; the error names the genome and what
    /// is wrong with it.
    pub fn parse(s: &str, scene: &Scene) -> Result<Genome, Error> {
        Genome::problems(s, scene).map_err(|message| Error::Genome { genome: s.to_string(), message })
    }

    /// [`Genome::parse`], with the error's message alone.
    pub(crate) fn problems(s: &str, scene: &Scene) -> Result<Genome, String> {
        if s.len() > MAX_TEXT {
            return Err(format!("is {} bytes long, more than any scene's genome ({MAX_TEXT})", s.len()));
        }
        let (s, ports) = match s.split_once(':') {
            None => (s, None),
            Some((bits, ports)) => (bits, Some(PortChoice::parse(ports, scene)?)),
        };
        let (s, sizes) = match s.split_once('/') {
            None => (s, None),
            Some((bits, sizes)) => (bits, Some(size_bits(sizes, scene)?)),
        };
        let n = scene.particles();
        let count = s.chars().count();
        if count != n {
            return Err(format!("has {count} characters; the scene has {n} particles, one 0/1 each"));
        }
        let mut bits = Vec::with_capacity(n);
        for (i, c) in s.chars().enumerate() {
            match c {
                '0' => bits.push(0),
                '1' => bits.push(1),
                other => return Err(format!("character {i} is {other:?}; only '0' and '1' are allowed")),
            }
        }
        let g = Genome { bits, sizes, ports };
        g.rules(scene)?;
        Ok(g)
    }

    /// Check the scene's rules (length and number of zeros).
    pub fn check(&self, scene: &Scene) -> Result<(), Error> {
        self.rules(scene).map_err(|message| Error::Genome { genome: self.to_string(), message })
    }

    fn rules(&self, scene: &Scene) -> Result<(), String> {
        if self.bits.len() != scene.particles() {
            return Err(format!("has {} bits; the scene has {} particles", self.bits.len(), scene.particles()));
        }
        if let Some(p) = &self.ports {
            p.check(scene)?;
        }
        if let Some(s) = &self.sizes {
            if scene.genome.sizes.is_none() || s.len() != scene.particles() {
                return Err(format!("has {} size bits; the scene has {} particles", s.len(), scene.particles()));
            }
        }
        if let Some(z) = scene.genome.zeros {
            let zeros = self.zeros();
            if zeros != z {
                return Err(format!("has {zeros} zeros; the scene requires exactly {z} (`genome.zeros`)"));
            }
        }
        Ok(())
    }

    /// Number of 0 bits.
    pub fn zeros(&self) -> usize {
        self.bits.iter().filter(|&&b| b == 0).count()
    }

    /// A uniformly random genome obeying the scene's rules, with random
    /// sizes and ports where they are genes.
    pub fn random<R: Rng>(scene: &Scene, rng: &mut R) -> Genome {
        let mut g = Genome::random_bits(scene, rng);
        if scene.genome.sizes.is_some() {
            g.sizes = Some((0..scene.particles()).map(|_| rng.random_range(0..2u8)).collect());
        }
        if !scene.genome.ports.is_fixed() {
            g.ports = Some(PortChoice::random(scene, rng));
        }
        g
    }

    fn random_bits<R: Rng>(scene: &Scene, rng: &mut R) -> Genome {
        let n = scene.particles();
        match scene.genome.zeros {
            None => Genome { bits: (0..n).map(|_| rng.random_range(0..2u8)).collect(), sizes: None, ports: None },
            Some(z) => {
                // A uniform choice of z positions for the zeros (partial Fisher-Yates).
                let mut idx: Vec<usize> = (0..n).collect();
                for k in 0..z {
                    let j = rng.random_range(k..n);
                    idx.swap(k, j);
                }
                let mut bits = vec![1u8; n];
                for &i in &idx[..z] {
                    bits[i] = 0;
                }
                Genome { bits, sizes: None, ports: None }
            }
        }
    }

    /// The scene's example genome, or a default one obeying its rules.
    pub fn example(scene: &Scene) -> Genome {
        if let Some(s) = &scene.genome.example {
            if let Ok(g) = Genome::parse(s, scene) {
                return g;
            }
        }
        let n = scene.particles();
        let z = scene.genome.zeros.unwrap_or(n);
        Genome { bits: (0..n).map(|i| u8::from(i >= z)).collect(), sizes: None, ports: None }
    }
}

/// One size bit per disk, where the scene's `genome.sizes` asks for them.
fn size_bits(s: &str, scene: &Scene) -> Result<Vec<u8>, String> {
    if scene.genome.sizes.is_none() {
        return Err(format!(
            "gives sizes ({} characters after `/`), but the scene's disks have one size (set `genome.sizes`)",
            s.chars().count()
        ));
    }
    let n = scene.particles();
    let count = s.chars().count();
    if count != n {
        return Err(format!("has {count} size characters; the scene has {n} particles, one 0/1 each"));
    }
    s.chars()
        .enumerate()
        .map(|(i, c)| match c {
            '0' => Ok(0),
            '1' => Ok(1),
            other => Err(format!("size character {i} is {other:?}; only '0' and '1' are allowed")),
        })
        .collect()
}

impl PortChoice {
    /// Parse `I1,I2:OUT`, checked against the scene.
    fn parse(s: &str, scene: &Scene) -> Result<PortChoice, String> {
        if scene.genome.ports.is_fixed() {
            return Err(format!(
                "places ports ({s:?}), but the scene's ports are fixed (set `genome.ports` to \"rows\" or \"anywhere\")"
            ));
        }
        let (inputs, output) = s
            .split_once(':')
            .ok_or_else(|| format!("has ports {s:?}; they are written `:I1,I2:OUT`, the inputs then the output"))?;
        let disk = |t: &str| -> Result<usize, String> {
            t.trim().parse::<usize>().map_err(|_| format!("has a port {t:?} that is not a disk's index"))
        };
        let inputs = inputs.split(',').map(disk).collect::<Result<Vec<_>, _>>()?;
        let p = PortChoice { inputs, output: disk(output)? };
        p.check(scene)?;
        Ok(p)
    }

    /// The ports are as many inputs as `[ports]` has, each where
    /// `genome.ports` allows, all distinct.
    fn check(&self, scene: &Scene) -> Result<(), String> {
        let want = scene.ports.inputs.len();
        if self.inputs.len() != want {
            return Err(format!("places {} inputs; the scene has {want}", self.inputs.len()));
        }
        let (ins, outs) = scene.port_sites();
        let rule = match scene.genome.ports {
            PortGenes::Rows => "the bottom row",
            _ => "a disk that is not a bias disk",
        };
        for (k, &i) in self.inputs.iter().enumerate() {
            if !ins.contains(&i) {
                return Err(format!("puts input {k} on disk {i}, not on {rule} (`genome.ports`)"));
            }
            if self.inputs[..k].contains(&i) {
                return Err(format!("puts two inputs on disk {i}"));
            }
        }
        let rule = if scene.genome.ports == PortGenes::Rows { "the top row" } else { rule };
        if !outs.contains(&self.output) {
            return Err(format!("puts the output on disk {}, not on {rule} (`genome.ports`)", self.output));
        }
        if self.inputs.contains(&self.output) {
            return Err(format!("puts the output on disk {}, an input", self.output));
        }
        Ok(())
    }

    /// Uniformly random ports where the scene allows them.
    pub fn random<R: Rng>(scene: &Scene, rng: &mut R) -> PortChoice {
        let (mut ins, outs) = scene.port_sites();
        let mut inputs = Vec::new();
        for _ in 0..scene.ports.inputs.len() {
            inputs.push(ins.swap_remove(rng.random_range(0..ins.len())));
        }
        let outs: Vec<usize> = outs.into_iter().filter(|o| !inputs.contains(o)).collect();
        PortChoice { inputs, output: outs[rng.random_range(0..outs.len())] }
    }

    /// Move each port, with probability `rate`, to a random free site.
    pub fn mutate<R: Rng>(&mut self, scene: &Scene, rate: f64, rng: &mut R) {
        let (ins, outs) = scene.port_sites();
        for k in 0..self.inputs.len() {
            if rng.random::<f64>() < rate {
                let free: Vec<usize> =
                    ins.iter().copied().filter(|i| !self.inputs.contains(i) && *i != self.output).collect();
                if !free.is_empty() {
                    self.inputs[k] = free[rng.random_range(0..free.len())];
                }
            }
        }
        if rng.random::<f64>() < rate {
            let free: Vec<usize> =
                outs.iter().copied().filter(|o| !self.inputs.contains(o) && *o != self.output).collect();
            if !free.is_empty() {
                self.output = free[rng.random_range(0..free.len())];
            }
        }
    }
}

impl std::fmt::Display for Genome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for &b in &self.bits {
            f.write_str(if b == 0 { "0" } else { "1" })?;
        }
        if let Some(s) = &self.sizes {
            f.write_str("/")?;
            for &b in s {
                f.write_str(if b == 0 { "0" } else { "1" })?;
            }
        }
        if let Some(p) = &self.ports {
            let inputs: Vec<String> = p.inputs.iter().map(usize::to_string).collect();
            write!(f, ":{}:{}", inputs.join(","), p.output)?;
        }
        Ok(())
    }
}
