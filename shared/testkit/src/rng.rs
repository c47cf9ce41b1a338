//! A deterministic random source for tests (no dependency): xorshift64* with Box–Muller
//! normals. The same seed gives the same sequence on every machine.

/// xorshift64* state; the seed must not be 0.
pub struct Rng(pub u64);

impl Rng {
    /// Uniform in (0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        let r = self.0.wrapping_mul(0x2545_F491_4F6C_DD1D);
        ((r >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }

    /// Standard normal.
    pub fn normal(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }

    /// Three independent normals of standard deviation `sigma`, as any 3-vector type.
    pub fn normal3<V: From<[f64; 3]>>(&mut self, sigma: f64) -> V {
        let (x, y, z) = (self.normal(), self.normal(), self.normal());
        V::from([x * sigma, y * sigma, z * sigma])
    }
}

#[cfg(test)]
mod tests {
    use super::Rng;

    #[test]
    fn normals_have_unit_variance_and_the_sequence_is_deterministic() {
        let mut a = Rng(7);
        let n = 20_000;
        let xs: Vec<f64> = (0..n).map(|_| a.normal()).collect();
        let mean = xs.iter().sum::<f64>() / n as f64;
        let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64;
        assert!(
            mean.abs() < 0.03 && (var - 1.0).abs() < 0.05,
            "{mean} {var}"
        );
        let mut b = Rng(7);
        assert_eq!(b.normal(), xs[0]);
    }
}
