//! Genomes: one bit per particle.

use crate::error::Error;
use crate::scene::Scene;
use rand::Rng;

/// One bit per particle; `bits[i]` selects particle i's material.
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct Genome {
    /// The bits, 0 or 1.
    pub bits: Vec<u8>,
}

impl Genome {
    /// Parse a string of '0' and '1' of the scene's length, obeying its
    /// rules; the error names the genome and what is wrong with it.
    pub fn parse(s: &str, scene: &Scene) -> Result<Genome, Error> {
        Genome::problems(s, scene).map_err(|message| Error::Genome { genome: s.to_string(), message })
    }

    /// [`Genome::parse`], with the error's message alone.
    pub(crate) fn problems(s: &str, scene: &Scene) -> Result<Genome, String> {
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
        let g = Genome { bits };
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

    /// A uniformly random genome obeying the scene's rules.
    pub fn random<R: Rng>(scene: &Scene, rng: &mut R) -> Genome {
        let n = scene.particles();
        match scene.genome.zeros {
            None => Genome { bits: (0..n).map(|_| rng.random_range(0..2u8)).collect() },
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
                Genome { bits }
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
        Genome { bits: (0..n).map(|i| u8::from(i >= z)).collect() }
    }
}

impl std::fmt::Display for Genome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for &b in &self.bits {
            f.write_str(if b == 0 { "0" } else { "1" })?;
        }
        Ok(())
    }
}
