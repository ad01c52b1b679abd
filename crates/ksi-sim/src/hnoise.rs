//! Gradient noise on an unbounded hashed lattice, for world v2.
//!
//! The `noise` crate's Perlin permutes 256 lattice cells, so a texture at `k` cycles per metre
//! repeats every `256 / k` metres (the v1 soil clods: 11.6 m). Here every lattice corner's gradient
//! is a 64-bit hash of its full integer coordinates and a seed, so no period exists within the
//! range of `i64` cells. Takes a seed; gives values in about `-1..1` with Perlin-like spectra.

/// Seeded gradient noise without a lattice period.
#[derive(Debug, Clone, Copy)]
pub struct HNoise {
    seed: u64,
}

#[inline]
fn mix(mut x: u64) -> u64 {
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    x ^ (x >> 33)
}

#[inline]
fn fade(t: f32) -> f32 {
    t * t * t * (t * (t * 6.0 - 15.0) + 10.0)
}

#[inline]
fn lerp(a: f32, b: f32, t: f32) -> f32 {
    a + (b - a) * t
}

// The 12 edge directions of a cube (Perlin's improved noise) and 4 more to make 16.
const G3: [[f32; 3]; 16] = [
    [1.0, 1.0, 0.0],
    [-1.0, 1.0, 0.0],
    [1.0, -1.0, 0.0],
    [-1.0, -1.0, 0.0],
    [1.0, 0.0, 1.0],
    [-1.0, 0.0, 1.0],
    [1.0, 0.0, -1.0],
    [-1.0, 0.0, -1.0],
    [0.0, 1.0, 1.0],
    [0.0, -1.0, 1.0],
    [0.0, 1.0, -1.0],
    [0.0, -1.0, -1.0],
    [1.0, 1.0, 0.0],
    [-1.0, 1.0, 0.0],
    [0.0, -1.0, 1.0],
    [0.0, -1.0, -1.0],
];

impl HNoise {
    /// Noise with its own seed.
    pub fn new(seed: u64) -> Self {
        Self { seed: mix(seed ^ 0x6a09_e667_f3bc_c908) }
    }

    #[inline]
    fn h2(&self, ix: i64, iy: i64) -> u64 {
        mix((ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ self.seed)
    }

    #[inline]
    fn h3(&self, ix: i64, iy: i64, iz: i64) -> u64 {
        mix((ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ (iz as u64).wrapping_mul(0x1656_67B1_9E37_79F9)
            ^ self.seed)
    }

    /// 2D gradient noise at (x, y), about `-1..1`.
    #[inline]
    pub fn get2(&self, x: f32, y: f32) -> f32 {
        let (fx, fy) = (x.floor(), y.floor());
        let (ix, iy) = (fx as i64, fy as i64);
        let (dx, dy) = (x - fx, y - fy);
        let g = |cx: i64, cy: i64, ox: f32, oy: f32| {
            let h = self.h2(ix + cx, iy + cy);
            // 16 unit gradient directions.
            let a = (h & 15) as f32 * (std::f32::consts::TAU / 16.0);
            let (s, c) = a.sin_cos();
            c * ox + s * oy
        };
        let n00 = g(0, 0, dx, dy);
        let n10 = g(1, 0, dx - 1.0, dy);
        let n01 = g(0, 1, dx, dy - 1.0);
        let n11 = g(1, 1, dx - 1.0, dy - 1.0);
        let (u, v) = (fade(dx), fade(dy));
        lerp(lerp(n00, n10, u), lerp(n01, n11, u), v) * 1.41
    }

    /// 3D gradient noise at (x, y, z), about `-1..1`.
    #[inline]
    pub fn get3(&self, x: f32, y: f32, z: f32) -> f32 {
        let (fx, fy, fz) = (x.floor(), y.floor(), z.floor());
        let (ix, iy, iz) = (fx as i64, fy as i64, fz as i64);
        let (dx, dy, dz) = (x - fx, y - fy, z - fz);
        let g = |cx: i64, cy: i64, cz: i64| {
            let v = G3[(self.h3(ix + cx, iy + cy, iz + cz) & 15) as usize];
            v[0] * (dx - cx as f32) + v[1] * (dy - cy as f32) + v[2] * (dz - cz as f32)
        };
        let (u, v, w) = (fade(dx), fade(dy), fade(dz));
        let x00 = lerp(g(0, 0, 0), g(1, 0, 0), u);
        let x10 = lerp(g(0, 1, 0), g(1, 1, 0), u);
        let x01 = lerp(g(0, 0, 1), g(1, 0, 1), u);
        let x11 = lerp(g(0, 1, 1), g(1, 1, 1), u);
        lerp(lerp(x00, x10, v), lerp(x01, x11, v), w)
    }

    /// Fractal sum of `oct` octaves of 2D noise (lacunarity 2.03, gain 0.5).
    pub fn fbm2(&self, x: f32, y: f32, oct: u32) -> f32 {
        let (mut a, mut f, mut s) = (0.5f32, 1.0f32, 0.0f32);
        for k in 0..oct {
            // Each octave is offset so their lattices do not line up at the origin.
            let o = k as f32 * 17.31;
            s += a * self.get2(x * f + o, y * f - o);
            a *= 0.5;
            f *= 2.03;
        }
        s
    }

    /// Fractal sum of `oct` octaves of 3D noise.
    pub fn fbm3(&self, x: f32, y: f32, z: f32, oct: u32) -> f32 {
        let (mut a, mut f, mut s) = (0.5f32, 1.0f32, 0.0f32);
        for k in 0..oct {
            let o = k as f32 * 17.31;
            s += a * self.get3(x * f + o, y * f - o, z * f + o);
            a *= 0.5;
            f *= 2.03;
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounded_deterministic_and_without_the_perlin_period() {
        let n = HNoise::new(3);
        let mut lo = f32::INFINITY;
        let mut hi = f32::NEG_INFINITY;
        for k in 0..20000 {
            let (x, y) = (k as f32 * 0.137, (k as f32 * 0.071).sin() * 40.0);
            let v = n.get2(x, y);
            lo = lo.min(v);
            hi = hi.max(v);
            assert_eq!(v, HNoise::new(3).get2(x, y));
        }
        assert!(lo > -1.2 && hi < 1.2 && hi - lo > 1.0, "{lo}..{hi}");
        // Perlin with a 256-cell table would repeat after 256 cells: this must not.
        let diff: f32 = (0..500).map(|k| (n.get2(k as f32 * 0.3 + 0.1, 5.5) - n.get2(k as f32 * 0.3 + 256.1, 5.5)).abs()).sum();
        assert!(diff / 500.0 > 0.1, "mean difference {} at a 256-cell shift", diff / 500.0);
    }
}
