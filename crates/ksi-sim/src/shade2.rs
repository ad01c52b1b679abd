//! World v2 materials and lighting: shared low-contrast fine bark, dark trunks under the canopy,
//! a ground seeded per month with no lattice period (soil, clods, stones, grass, tracks), posts
//! of wood, metal and concrete, darker leaves, and cast shadows from the month's shadow map.
//!
//! Takes a [`Surface`] and its distance; gives linear RGB before the camera (exposure, blur,
//! noise and gamma are applied by [`crate::camera`]).

use crate::hnoise::HNoise;
use crate::mesh::{Material, V3};
use crate::month::Month;
use crate::shade::{Shader, Surface, cell_hash, hash01, lerp3, scale, smoothstep};
use crate::shadow::ShadowMap;

/// What a v2 shader adds to the v1 one.
pub struct V2State {
    /// World-seeded noises (stable across months: soil colour, bark, wood).
    w: [HNoise; 4],
    /// Month-seeded noises (tillage, grass, stones, dapples).
    m: [HNoise; 4],
    /// Salt of the month's stones.
    stone_salt: u64,
    /// Ground shadows cast by the sun.
    pub shadow: ShadowMap,
    /// Bark wetness (darker), 0..1.
    wet: f32,
    /// Soil relief (clods and crumbs lit by the sun): 1 = freshly tilled.
    rough: f32,
}

impl V2State {
    /// State for one month of one world.
    pub fn new(world_seed: u64, month: Month, shadow: ShadowMap) -> Self {
        let ms = world_seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (month.number() as u64).wrapping_mul(0xD6E8_FEB8_6659_FD93);
        Self {
            w: std::array::from_fn(|k| HNoise::new(world_seed.wrapping_add(1000 + k as u64))),
            m: std::array::from_fn(|k| HNoise::new(ms.wrapping_add(2000 + k as u64))),
            stone_salt: ms ^ 0x5757,
            shadow,
            wet: match month {
                Month::March | Month::April => 0.6,
                Month::May => 0.3,
                _ => 0.0,
            },
            rough: match month {
                Month::March => 1.0,
                Month::April => 0.8,
                Month::May => 0.6,
                _ => 0.5,
            },
        }
    }
}

impl Shader {
    fn st(&self) -> &V2State {
        // Only called on v2 shaders (Shader::shade_linear_v2 checks).
        self.v2.as_ref().expect("v2 state")
    }

    /// Share of sunlight reaching a point above the ground through the canopy (v2).
    fn canopy_vis(&self, p: &V3) -> f32 {
        if self.canopy <= 0.0 || p.y < -0.5 || p.y > self.row_len + 0.5 {
            return 1.0;
        }
        let st = self.st();
        let mut vis = 1.0f32;
        for zc in [0.7f32, 1.1, 1.5] {
            if p.z >= zc {
                continue;
            }
            let t = (zc - p.z) / self.sun.z.max(0.2);
            let q = p + self.sun * t;
            let r = self.nearest_row(q.x);
            if (q.x - r).abs() < 0.3 {
                let holes = st.m[1].get3(q.x * 7.0, q.y * 7.0, zc * 7.0);
                vis *= 1.0 - self.canopy * smoothstep(-0.45, 0.0, holes) * 0.92;
            }
        }
        vis
    }

    fn light_v2(&self, albedo: [f32; 3], n: &V3, sun_vis: f32, ao: f32) -> [f32; 3] {
        let diffuse = n.dot(&self.sun).max(0.0) * sun_vis;
        let sky_amb = 0.3 + 0.15 * n.z;
        let k = scale(self.look.sun, diffuse * 1.15);
        let amb = scale(self.look.sky, sky_amb * ao * 1.2);
        [albedo[0] * (k[0] + amb[0]), albedo[1] * (k[1] + amb[1]), albedo[2] * (k[2] + amb[2])]
    }

    /// Normal of the soil surface at `p`: a height field of clods (about 11 cm across, 1.2 cm
    /// high) and crumbs (3 cm, 2.5 mm), scaled by the month's roughness. Lit by a low sun, its
    /// relief gives the tilled ground the texture real soil has at the camera's scale.
    fn soil_normal(&self, p: &V3) -> V3 {
        let st = self.st();
        let hgt = |x: f32, y: f32| 0.012 * st.m[0].get2(x * 9.0 + 3.3, y * 9.0 - 1.7) + 0.0025 * st.m[2].get2(x * 30.0 + 0.7, y * 30.0);
        const E: f32 = 0.004;
        let h0 = hgt(p.x, p.y);
        let (hx, hy) = (hgt(p.x + E, p.y), hgt(p.x, p.y + E));
        V3::new(-(hx - h0) / E * st.rough, -(hy - h0) / E * st.rough, 1.0).normalize()
    }

    pub(crate) fn ground_v2(&self, p: &V3) -> [f32; 3] {
        let st = self.st();
        let (x, y) = (p.x, p.y);
        let r = self.nearest_row(x);
        let dr = (x - r).abs();
        let in_rows = y > -0.5 && y < self.row_len + 0.5;
        let big = st.w[0].fbm2(x * 0.9, y * 0.9, 3);
        let clods = st.m[0].fbm2(x * 7.0, y * 7.0, 3);
        let fine = st.m[1].get2(x * 31.0, y * 31.0);
        let crumbs = st.m[2].get2(x * 83.0, y * 83.0);
        let lum = 0.78 + 0.3 * big + 0.42 * clods + 0.16 * fine + 0.1 * crumbs;
        let mut c = scale(lerp3([0.2, 0.15, 0.105], [0.25, 0.2, 0.15], smoothstep(-0.3, 0.3, big)), lum.max(0.1));
        // Stones: sparse, placed by a hash of the full cell index and the month (tillage moves them).
        let (gx, gy) = ((x / 0.25).floor() as i64, (y / 0.25).floor() as i64);
        let hsh = cell_hash(gx, gy, st.stone_salt);
        if hash01(hsh) < 0.22 {
            let sx = (gx as f32 + 0.2 + 0.6 * hash01(hsh ^ 1)) * 0.25;
            let sy = (gy as f32 + 0.2 + 0.6 * hash01(hsh ^ 2)) * 0.25;
            let rr = 0.012 + 0.03 * hash01(hsh ^ 3);
            let d = ((x - sx).powi(2) + (y - sy).powi(2)).sqrt();
            if d < rr * 1.25 && d >= rr {
                c = scale(c, 0.7);
            } else if d < rr {
                let shade = 0.8 + 0.3 * (1.0 - d / rr);
                c = scale([0.36, 0.34, 0.31], shade * (0.75 + 0.4 * hash01(hsh ^ 4)));
            }
        }
        let alley_c = r + if x > r { self.row_spacing * 0.5 } else { -self.row_spacing * 0.5 };
        let dt = ((x - alley_c).abs() - 0.55).abs();
        let track = in_rows && dt < 0.17;
        if track {
            c = scale(c, 0.82 + 0.1 * st.m[3].get2(x * 4.0, y * 1.0));
        }
        let cover = self.look.grass_cover;
        if cover > 0.0 {
            let strip = in_rows && dr < 0.3;
            let g = st.m[3].fbm2(x * 0.8, y * 0.8, 3) + 0.5 + if track { -0.3 } else { 0.0 } + if strip { -0.25 } else { 0.0 };
            let amount = smoothstep(1.0 - cover - 0.1, 1.0 - cover + 0.1, g);
            if amount > 0.0 {
                let blades = st.m[1].get2(x * 95.0, y * 37.0);
                let clumps = st.m[2].get2(x * 14.0, y * 14.0);
                let dry = (self.look.grass_dry + 0.25 * clumps).clamp(0.0, 1.0);
                let green = lerp3([0.07, 0.15, 0.03], [0.34, 0.27, 0.12], dry);
                let gc = scale(green, 0.7 + 0.45 * blades + 0.25 * clumps);
                c = lerp3(c, gc, amount);
            }
        }
        c
    }

    fn bark_v2(&self, l: &V3, p: &V3) -> [f32; 3] {
        let st = self.st();
        // Fine furrows stretched along the trunk, low contrast; the same for every trunk.
        let furrow = st.w[1].get3(l.x * 110.0, l.y * 110.0, l.z * 16.0);
        let grain = st.w[2].get3(l.x * 45.0, l.y * 45.0, l.z * 45.0);
        // Lichen and dirt in world coordinates: no two trunks carry the same pattern, but at
        // low contrast and fine scale it is no fingerprint either.
        let dirt = st.w[3].get3(p.x * 20.0, p.y * 20.0, p.z * 20.0);
        let v = 0.86 + 0.12 * furrow + 0.07 * grain + 0.05 * dirt;
        let base = lerp3([0.2, 0.165, 0.13], [0.13, 0.11, 0.09], st.wet);
        scale(base, v)
    }

    fn wood_v2(&self, l: &V3, p: &V3) -> [f32; 3] {
        let st = self.st();
        let grain = st.w[1].get3(l.x * 8.0, l.y * 8.0, l.z * 50.0);
        let weather = st.w[2].get3(p.x * 6.0, p.y * 6.0, p.z * 6.0);
        scale([0.3, 0.26, 0.2], 0.85 + 0.15 * grain + 0.1 * weather)
    }

    fn concrete(&self, p: &V3) -> [f32; 3] {
        let st = self.st();
        let pits = st.w[0].get3(p.x * 70.0, p.y * 70.0, p.z * 70.0);
        let stain = st.w[3].get3(p.x * 5.0, p.y * 5.0, p.z * 3.0);
        scale([0.46, 0.45, 0.42], 0.88 + 0.08 * pits + 0.12 * stain - 0.15 * (1.0 - p.z.min(0.5) * 2.0))
    }

    fn leaf_v2(&self, l: &V3, p: &V3) -> [f32; 3] {
        let st = self.st();
        let (u, v, tint) = (l.x, l.y, l.z);
        let vein = ((v - 0.5).abs() < 0.04 || ((u * 4.0).fract() < 0.08 && (v - 0.5).abs() < 0.35)) as u8 as f32;
        let spot = st.m[2].get3(p.x * 40.0, p.y * 40.0, p.z * 40.0);
        let mut c = scale(self.look.leaf_tint, (0.6 + 0.8 * tint) * (1.0 + 0.2 * vein) * (0.9 + 0.2 * spot));
        if self.look.grapes && tint > 0.88 {
            c = lerp3(c, [0.35, 0.27, 0.07], 0.6);
        }
        c
    }

    /// Linear colour of one sample before the camera; `dist` is the z-depth.
    pub fn shade_linear_v2(&self, s: &Surface, dist: f32) -> [f32; 3] {
        if self.v2.is_none() {
            return [0.0; 3];
        }
        let lin = match s {
            Surface::Sky { dir } => self.sky(dir),
            Surface::Ground { p } => {
                let st = self.st();
                let n = self.soil_normal(p);
                let near_row = smoothstep(0.7, 0.0, (p.x - self.nearest_row(p.x)).abs());
                let ao = 1.0 - 0.45 * self.canopy * near_row;
                let vis = 1.0 - st.shadow.blocked(p.x, p.y);
                self.light_v2(self.ground_v2(p), &n, vis, ao)
            }
            Surface::Wire => [0.12, 0.12, 0.13],
            Surface::Mesh { mat, p, n, local, view } => {
                let (albedo, spec) = match mat {
                    Material::Bark => (self.bark_v2(local, p), 0.0),
                    Material::Wood => (self.wood_v2(local, p), 0.0),
                    Material::Concrete => (self.concrete(p), 0.0),
                    Material::Galvanised => {
                        let st = self.st();
                        let zinc = st.w[2].get3(p.x * 25.0, p.y * 25.0, p.z * 6.0);
                        (scale([0.42, 0.44, 0.46], 0.9 + 0.1 * zinc), 0.35)
                    }
                    Material::Pipe => ([0.02, 0.02, 0.02], 0.4),
                    Material::Brick => (self.brick(local), 0.0),
                    Material::Metal => (self.metal(local, false), 0.15),
                    Material::Roof => (self.metal(local, true), 0.1),
                    Material::Paint(k) => {
                        let base = match k {
                            0 => [0.45, 0.06, 0.03],
                            1 => [0.06, 0.06, 0.07],
                            _ => [0.7, 0.7, 0.68],
                        };
                        (base, 0.3)
                    }
                    Material::Tyre => ([0.03, 0.03, 0.03], 0.05),
                    Material::Glass => ([0.02, 0.03, 0.035], 0.8),
                    Material::Leaf => (self.leaf_v2(local, p), 0.08),
                    Material::Hedge => {
                        let st = self.st();
                        let b = st.m[1].fbm3(p.x * 9.0, p.y * 9.0, p.z * 9.0, 3);
                        (scale(self.look.leaf_tint, 0.45 + 0.8 * (b + 0.5).clamp(0.0, 1.0)), 0.0)
                    }
                    Material::Grape => ([0.06, 0.02, 0.08], 0.6),
                    Material::Bud => ([0.2, 0.32, 0.07], 0.0),
                    Material::Shrub => {
                        let st = self.st();
                        let tint = self.look.leaf_tint;
                        let base = if tint[1] > 0.0 { lerp3([0.08, 0.12, 0.05], tint, 0.5) } else { [0.17, 0.15, 0.11] };
                        let clumps = st.w[3].fbm3(p.x * 1.6, p.y * 1.6, p.z * 1.6, 3);
                        let twigs = st.w[1].get3(p.x * 5.0, p.y * 5.0, p.z * 5.0);
                        (
                            scale(
                                base,
                                (0.55 + 0.9 * smoothstep(0.2, 0.35, clumps) + 0.4 * twigs) * (1.0 - 0.8 * smoothstep(-0.15, -0.35, clumps)),
                            ),
                            0.0,
                        )
                    }
                };
                // Under the canopy the trunks, posts and the low leaves get little sky and sun.
                let near_row = (p.x - self.nearest_row(p.x)).abs() < 0.4 && p.y > -0.5 && p.y < self.row_len + 0.5;
                let under = if near_row { smoothstep(1.3, 0.6, p.z) * self.canopy } else { 0.0 };
                let ao = 1.0 - 0.6 * under;
                let vis = self.canopy_vis(p) * (1.0 - 0.5 * under);
                let mut c = self.light_v2(albedo, n, vis, ao);
                if spec > 0.0 {
                    let r = view - n * (2.0 * view.dot(n));
                    let sp = r.dot(&self.sun).max(0.0).powi(24) * spec * vis;
                    c = [c[0] + sp, c[1] + sp, c[2] + sp];
                }
                c
            }
        };
        let haze = if dist.is_finite() { 1.0 - (-dist / 220.0).exp() } else { 0.0 };
        lerp3(lin, [0.7, 0.74, 0.8], haze * 0.6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{MonthScene, SimConfig, World};

    #[test]
    fn tilled_soil_relief_is_lit_by_the_sun() {
        let cfg = SimConfig { seed: 11, world_version: 2, row_length: 20.0, ..SimConfig::default() };
        let w = World::build(&cfg);
        let sc = MonthScene::new(&w, Month::March);
        let sh = &sc.shader;
        // Along the middle of alley 1 (no casters near), one point per 7 mm over 1.4 m.
        let (mut dots, mut lums) = (Vec::new(), Vec::new());
        for k in 0..200 {
            let p = V3::new(1.25, 5.0 + k as f32 * 0.007, 0.0);
            assert!(sh.st().shadow.blocked(p.x, p.y) < 1e-3, "cast shadow at {p:?}");
            let c = sh.shade_linear_v2(&Surface::Ground { p }, 3.0);
            let albedo = sh.ground_v2(&p);
            dots.push(sh.soil_normal(&p).dot(&sh.sun));
            // Light over albedo: what the relief changes.
            lums.push(c[1] / albedo[1]);
        }
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len() as f32;
        let (md, ml) = (mean(&dots), mean(&lums));
        let sd = (dots.iter().map(|d| (d - md).powi(2)).sum::<f32>() / dots.len() as f32).sqrt();
        let cov: f32 = dots.iter().zip(&lums).map(|(d, l)| (d - md) * (l - ml)).sum::<f32>();
        let sl = lums.iter().map(|l| (l - ml).powi(2)).sum::<f32>().sqrt();
        let r = cov / (sd * (dots.len() as f32).sqrt() * sl).max(1e-9);
        assert!(sd > 0.05, "the March soil is flat: sd of n.sun {sd}");
        assert!(r > 0.95, "shading does not follow the relief: r = {r}");
    }
}
