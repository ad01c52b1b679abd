//! Procedural materials and lighting: bark, wood, brick, corrugated metal, soil, grass, leaves,
//! sky. Textures are functions of object-local (or ground) coordinates, so they stay fixed to the
//! object in every view; structure at several scales gives detectors corners and blobs.
//!
//! Noise comes from the `noise` crate (Perlin); lighting is Lambert with a sky ambient term,
//! dappled canopy shadows, aerial haze, vignetting and per-pixel sensor noise.

use noise::{NoiseFn, Perlin};

use crate::mesh::{Material, V3};
use crate::month::Look;

/// What the shader is asked to colour.
#[derive(Debug, Clone, Copy)]
pub enum Surface {
    /// Sky in world direction `dir` (unit).
    Sky {
        /// View direction.
        dir: V3,
    },
    /// Ground plane at world point `p`.
    Ground {
        /// World point.
        p: V3,
    },
    /// A trellis wire.
    Wire,
    /// A mesh surface.
    Mesh {
        /// Material.
        mat: Material,
        /// World point.
        p: V3,
        /// Unit normal facing the camera.
        n: V3,
        /// Object-local texture coordinates.
        local: V3,
        /// Unit view direction (camera to point).
        view: V3,
    },
}

/// Shading parameters of one month in one world.
pub struct Shader {
    pub(crate) look: Look,
    pub(crate) sun: V3,
    pub(crate) rows: Vec<f32>,
    pub(crate) row_len: f32,
    pub(crate) row_spacing: f32,
    pub(crate) canopy: f32,
    pub(crate) noise_sigma: f32,
    // Static textures: seeded by the world only.
    p0: Perlin,
    p1: Perlin,
    p2: Perlin,
    // Month-dependent textures (grass, dapples, clouds).
    m0: Perlin,
    m1: Perlin,
    /// World v2 state (None in v1).
    pub(crate) v2: Option<crate::shade2::V2State>,
}

#[inline]
pub(crate) fn lerp3(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [a[0] + (b[0] - a[0]) * t, a[1] + (b[1] - a[1]) * t, a[2] + (b[2] - a[2]) * t]
}
#[inline]
pub(crate) fn scale(a: [f32; 3], s: f32) -> [f32; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
#[inline]
pub(crate) fn smoothstep(e0: f32, e1: f32, x: f32) -> f32 {
    let t = ((x - e0) / (e1 - e0)).clamp(0.0, 1.0);
    t * t * (3.0 - 2.0 * t)
}
#[inline]
pub(crate) fn hash(mut x: u64) -> u64 {
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51_afd7_ed55_8ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    x ^ (x >> 33)
}
#[inline]
pub(crate) fn hash01(x: u64) -> f32 {
    (hash(x) >> 40) as f32 / (1u64 << 24) as f32
}
#[inline]
pub(crate) fn cell_hash(ix: i64, iy: i64, salt: u64) -> u64 {
    hash((ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F) ^ salt)
}

impl Shader {
    /// A shader for one month: `rows` are the x positions of the vine rows.
    pub fn new(look: Look, world_seed: u64, month_seed: u64, rows: Vec<f32>, row_len: f32, row_spacing: f32, noise_sigma: f32) -> Self {
        let el = look.sun_elevation_deg.to_radians();
        let az = look.sun_azimuth_deg.to_radians();
        let sun = V3::new(az.sin() * el.cos(), az.cos() * el.cos(), el.sin());
        let canopy = (look.leaves_per_vine as f32 / 380.0).clamp(0.0, 1.0);
        let s = world_seed as u32;
        let m = (month_seed as u32).wrapping_mul(2654435761);
        Self {
            look,
            sun,
            rows,
            row_len,
            row_spacing,
            canopy,
            noise_sigma,
            p0: Perlin::new(s),
            p1: Perlin::new(s.wrapping_add(1)),
            p2: Perlin::new(s.wrapping_add(2)),
            m0: Perlin::new(m.wrapping_add(11)),
            m1: Perlin::new(m.wrapping_add(12)),
            v2: None,
        }
    }

    #[inline]
    fn n(p: &Perlin, x: f32, y: f32, z: f32) -> f32 {
        p.get([x as f64, y as f64, z as f64]) as f32
    }

    fn fbm(p: &Perlin, x: f32, y: f32, z: f32, oct: u32) -> f32 {
        let (mut a, mut f, mut s) = (0.5f32, 1.0f32, 0.0f32);
        for _ in 0..oct {
            s += a * Self::n(p, x * f, y * f, z * f);
            a *= 0.5;
            f *= 2.03;
        }
        s
    }

    pub(crate) fn nearest_row(&self, x: f32) -> f32 {
        self.rows.iter().copied().min_by(|a, b| (a - x).abs().total_cmp(&(b - x).abs())).unwrap_or(0.0)
    }

    /// Fraction of sunlight reaching world point `p` through the canopy hedges.
    fn sun_visibility(&self, p: &V3) -> f32 {
        if self.canopy <= 0.0 || p.y < -0.5 || p.y > self.row_len + 0.5 {
            return 1.0;
        }
        // Walk towards the sun up to the canopy band and test whether the hedge is there.
        let mut vis = 1.0f32;
        for zc in [1.1f32, 1.5] {
            if p.z >= zc {
                continue;
            }
            let t = (zc - p.z) / self.sun.z.max(0.2);
            let q = p + self.sun * t;
            let r = self.nearest_row(q.x);
            if (q.x - r).abs() < 0.32 {
                let holes = Self::n(&self.m1, q.x * 6.0, q.y * 6.0, zc * 6.0);
                vis *= 1.0 - self.canopy * smoothstep(-0.35, 0.05, holes) * 0.9;
            }
        }
        vis
    }

    fn light(&self, albedo: [f32; 3], n: &V3, p: &V3, ao: f32) -> [f32; 3] {
        let diffuse = n.dot(&self.sun).max(0.0) * self.sun_visibility(p);
        let sky_amb = 0.35 + 0.15 * n.z;
        let k = scale(self.look.sun, diffuse * 1.1);
        let amb = scale(self.look.sky, sky_amb * ao * 1.3);
        [albedo[0] * (k[0] + amb[0]), albedo[1] * (k[1] + amb[1]), albedo[2] * (k[2] + amb[2])]
    }

    pub(crate) fn sky(&self, d: &V3) -> [f32; 3] {
        let el = d.z.max(0.0);
        let horizon = [0.78, 0.8, 0.82];
        let mut c = lerp3(horizon, self.look.sky, el.powf(0.45));
        if d.z > 0.01 {
            let (u, v) = (d.x / d.z, d.y / d.z);
            let cl = Self::fbm(&self.m0, u * 0.6, v * 0.6, 3.0, 4);
            let cover = smoothstep(0.45 - self.look.clouds, 0.8 - self.look.clouds, cl + 0.3);
            c = lerp3(c, [0.88, 0.88, 0.9], cover * smoothstep(0.0, 0.15, d.z));
        }
        let sd = d.dot(&self.sun).max(0.0);
        let glow = sd.powi(300) * 4.0 + sd.powi(8) * 0.25;
        c = [c[0] + glow * self.look.sun[0], c[1] + glow * self.look.sun[1], c[2] + glow * self.look.sun[2]];
        // A distant treeline and hills close the horizon (infinitely far: no depth).
        let az = d.y.atan2(d.x);
        let tree = 0.012 + 0.018 * (Self::fbm(&self.p2, az * 6.0, 0.0, 1.0, 4) + 0.5).max(0.0);
        if d.z < tree {
            let tint = self.look.leaf_tint;
            let base = if tint[1] > 0.0 { lerp3([0.1, 0.14, 0.08], tint, 0.4) } else { [0.16, 0.15, 0.13] };
            let v = 0.75 + 0.5 * Self::n(&self.p2, az * 80.0, d.z * 300.0, 2.0);
            c = lerp3(scale(base, v * 1.3), c, smoothstep(0.0, 0.9, d.z / tree) * 0.4);
        }
        c
    }

    fn ground(&self, p: &V3) -> [f32; 3] {
        let (x, y) = (p.x, p.y);
        let r = self.nearest_row(x);
        let dr = (x - r).abs();
        let in_rows = y > -0.5 && y < self.row_len + 0.5;
        let soil_n = Self::fbm(&self.p0, x * 1.3, y * 1.3, 0.5, 3);
        let fine = Self::n(&self.p1, x * 9.0, y * 9.0, 1.5);
        let clods = Self::n(&self.p2, x * 22.0, y * 22.0, 4.5);
        let clod = smoothstep(0.1, 0.3, clods) * 0.41 - smoothstep(-0.15, -0.35, clods) * 0.32;
        let mut c = scale([0.23, 0.17, 0.12], 0.8 + 0.4 * soil_n + 0.28 * fine + clod);
        // Stones: sparse blobs on a 0.3 m grid.
        let (gx, gy) = ((x / 0.3).floor() as i64, (y / 0.3).floor() as i64);
        let hsh = cell_hash(gx, gy, 77);
        if hash01(hsh) < 0.27 {
            let sx = (gx as f32 + 0.2 + 0.6 * hash01(hsh ^ 1)) * 0.3;
            let sy = (gy as f32 + 0.2 + 0.6 * hash01(hsh ^ 2)) * 0.3;
            let rr = 0.02 + 0.035 * hash01(hsh ^ 3);
            let d = ((x - sx).powi(2) + (y - sy).powi(2)).sqrt();
            if d < rr * 1.3 && d >= rr {
                c = scale(c, 0.55); // the stone's shadow ring
            } else if d < rr {
                let shade = 0.85 + 0.3 * (1.0 - d / rr);
                c = scale([0.42, 0.4, 0.37], shade * (0.8 + 0.4 * hash01(hsh ^ 4)));
            }
        }
        // Wheel tracks in the alleys: compacted, darker, no grass.
        let alley_c = r + if x > r { self.row_spacing * 0.5 } else { -self.row_spacing * 0.5 };
        let dt = ((x - alley_c).abs() - 0.55).abs();
        let track = in_rows && dt < 0.16;
        if track {
            c = scale(c, 0.85);
        }
        // Grass: patches whose extent grows with the month; none on the under-vine strip.
        let cover = self.look.grass_cover;
        if cover > 0.0 && !(in_rows && dr < 0.3) && !track {
            let g = Self::fbm(&self.m0, x * 0.8, y * 0.8, 7.0, 3) + 0.5;
            let amount = smoothstep(1.0 - cover - 0.08, 1.0 - cover + 0.08, g);
            if amount > 0.0 {
                let blades = Self::n(&self.m1, x * 40.0, y * 40.0, 0.3);
                let green = lerp3([0.1, 0.22, 0.04], [0.4, 0.34, 0.15], self.look.grass_dry);
                let gc = scale(green, 0.8 + 0.45 * blades);
                c = lerp3(c, gc, amount);
            }
        }
        c
    }

    fn bark(&self, l: &V3) -> [f32; 3] {
        // Vertical furrows (stretched along the arc length) and plates; all trunks share these
        // statistics, so their local appearance repeats.
        let f = Self::n(&self.p0, l.x * 30.0, l.y * 30.0, l.z * 5.0);
        let ridge = 1.0 - f.abs() * 2.2;
        let plates = Self::fbm(&self.p1, l.x * 14.0, l.y * 14.0, l.z * 9.0, 3);
        let knot = Self::n(&self.p2, l.x * 7.0, l.y * 7.0, l.z * 7.0);
        let v = (0.35 + 0.65 * ridge.clamp(0.0, 1.0)) * (0.75 + 0.55 * plates) * if knot > 0.45 { 0.45 } else { 1.0 };
        let base = lerp3([0.2, 0.15, 0.11], [0.26, 0.25, 0.22], smoothstep(0.2, 0.5, plates + 0.3));
        scale(base, v.max(0.05) * 1.2)
    }

    pub(crate) fn brick(&self, l: &V3) -> [f32; 3] {
        let (u, v, wid) = (l.x, l.y, l.z);
        let wall = (wid.round() as i64).rem_euclid(10);
        // Door on the front wall, windows on the sides.
        if wall == 0 && (1.0..2.2).contains(&(u % 6.0)) && v < 2.1 {
            let plank = ((u * 8.0).fract() < 0.08) as u8 as f32;
            return scale([0.1, 0.2, 0.13], 1.0 - 0.5 * plank);
        }
        if wall != 0 && (1.1..1.95).contains(&v) {
            let um = u % 3.0;
            if (1.0..2.0).contains(&um) {
                let frame = !(1.06..=1.94).contains(&um) || !(1.16..=1.89).contains(&v) || (um - 1.5).abs() < 0.025;
                return if frame { [0.7, 0.7, 0.68] } else { [0.03, 0.04, 0.05] };
            }
        }
        let course = (v / 0.075).floor();
        let offset = if (course as i64) % 2 == 0 { 0.0 } else { 0.115 };
        let bu = (u + offset) / 0.23;
        let (bi, fu, fv) = (bu.floor(), bu.fract(), (v / 0.075).fract());
        if fu < 0.05 || fv < 0.16 {
            return [0.5, 0.48, 0.44];
        }
        let hsh = cell_hash(bi as i64, course as i64, wid as u64);
        let dirt = Self::fbm(&self.p1, u * 2.0, v * 2.0, wid, 2);
        scale([0.42, 0.15, 0.08], (0.7 + 0.5 * hash01(hsh)) * (0.85 + 0.3 * dirt))
    }

    pub(crate) fn metal(&self, l: &V3, roof: bool) -> [f32; 3] {
        let (u, v) = (l.x, l.y);
        let rib = (std::f32::consts::TAU * if roof { v } else { u } / 0.076).cos();
        let seam = ((u / 0.9).fract() < 0.015) as u8 as f32;
        let rust = Self::fbm(&self.p2, u * 1.5, v * 1.5, l.z, 4);
        let streak = Self::n(&self.p1, u * 12.0, v * 0.8, l.z);
        let base = if roof { [0.26, 0.27, 0.29] } else { [0.5, 0.53, 0.56] };
        let rusty = lerp3(base, [0.36, 0.18, 0.08], smoothstep(0.1, 0.4, rust + 0.15 * streak));
        let wall = (l.z.round() as i64).rem_euclid(10);
        if !roof && wall == 0 && (1.0..3.4).contains(&(u % 8.0)) && v < 2.4 {
            let slat = (std::f32::consts::TAU * v / 0.1).cos();
            return scale([0.3, 0.34, 0.42], 0.8 + 0.15 * slat - 0.2 * ((v > 2.3) as u8 as f32));
        }
        let rivet = ((u / 0.3).fract() < 0.04 && (v / 0.9).fract() < 0.03) as u8 as f32;
        scale(rusty, (0.7 + 0.3 * rib) * (1.0 - 0.6 * seam) * (1.0 - 0.6 * rivet))
    }

    fn shrub(&self, l: &V3, p: &V3) -> [f32; 3] {
        // Hedge: bare brown twigs in winter, greener with the season; clumps, holes and lit
        // patches give blobs and corners at the scales a camera 10-30 m away resolves.
        let tint = self.look.leaf_tint;
        let base = if tint[1] > 0.0 { lerp3([0.1, 0.16, 0.06], tint, 0.5) } else { [0.2, 0.17, 0.12] };
        let clumps = Self::fbm(&self.p2, p.x * 1.6 + l.x * 0.01, p.y * 1.6, p.z * 1.6, 3);
        let twigs = Self::n(&self.p1, p.x * 5.0, p.y * 5.0, p.z * 5.0);
        let hole = smoothstep(-0.15, -0.35, clumps);
        let lit = smoothstep(0.2, 0.35, clumps);
        scale(base, (0.55 + 0.9 * lit + 0.45 * twigs) * (1.0 - 0.8 * hole))
    }

    fn leaf(&self, l: &V3, p: &V3) -> [f32; 3] {
        let (u, v, tint) = (l.x, l.y, l.z);
        let vein = ((v - 0.5).abs() < 0.03 || ((u * 4.0).fract() < 0.06 && (v - 0.5).abs() < 0.35)) as u8 as f32;
        let spot = Self::n(&self.m1, p.x * 30.0, p.y * 30.0, p.z * 30.0);
        let mut c = scale(self.look.leaf_tint, (0.75 + 0.5 * tint) * (1.0 + 0.25 * vein) * (0.9 + 0.2 * spot));
        if self.look.grapes && tint > 0.9 {
            c = lerp3(c, [0.45, 0.32, 0.08], 0.7);
        }
        c
    }

    /// Albedo of the ground at world point `p` (no light, no shadows), v1 or v2 as configured;
    /// the repeat test scans it along a row.
    pub fn ground_albedo(&self, p: &V3) -> [f32; 3] {
        if self.v2.is_some() { self.ground_v2(p) } else { self.ground(p) }
    }

    /// Colour of one pixel in sRGB8. `dist` is the z-depth, `pixel` the pixel index (noise seed),
    /// `uv` the normalised image position (vignetting).
    pub fn shade(&self, s: &Surface, dist: f32, frame_seed: u64, pixel: u64, uv: (f32, f32)) -> [u8; 3] {
        let lin = match s {
            Surface::Sky { dir } => self.sky(dir),
            Surface::Ground { p } => {
                let n = V3::z();
                let ao = 1.0 - 0.35 * self.canopy * smoothstep(0.6, 0.0, (p.x - self.nearest_row(p.x)).abs());
                self.light(self.ground(p), &n, p, ao)
            }
            Surface::Wire => [0.22, 0.22, 0.23],
            Surface::Mesh { mat, p, n, local, view } => {
                let (albedo, spec) = match mat {
                    Material::Bark => (self.bark(local), 0.0),
                    Material::Wood => {
                        let grain = Self::n(&self.p1, local.x * 3.0 + local.y * 3.0, local.x * 40.0, local.z * 3.0);
                        let crack = Self::n(&self.p0, local.x * 60.0, local.y * 60.0, local.z * 4.0).abs() < 0.04;
                        (scale([0.32, 0.26, 0.18], (0.8 + 0.35 * grain) * if crack { 0.4 } else { 1.0 }), 0.0)
                    }
                    Material::Pipe => ([0.025, 0.025, 0.025], 0.5),
                    Material::Brick => (self.brick(local), 0.0),
                    Material::Metal => (self.metal(local, false), 0.15),
                    Material::Roof => (self.metal(local, true), 0.1),
                    Material::Paint(k) => {
                        let base = match k {
                            0 => [0.45, 0.06, 0.03],
                            1 => [0.06, 0.06, 0.07],
                            _ => [0.7, 0.7, 0.68],
                        };
                        let dirt = Self::fbm(&self.p2, p.x * 3.0, p.y * 3.0, p.z * 3.0, 3);
                        (lerp3(base, [0.25, 0.2, 0.14], smoothstep(0.15, 0.5, dirt) * (1.0 - p.z / 3.0).max(0.0)), 0.3)
                    }
                    Material::Tyre => {
                        let lug = (local.z * 25.0 + (local.x * 40.0).sin()).fract() < 0.5;
                        (if lug { [0.05, 0.05, 0.05] } else { [0.02, 0.02, 0.02] }, 0.05)
                    }
                    Material::Glass => ([0.02, 0.03, 0.035], 0.8),
                    Material::Leaf => (self.leaf(local, p), 0.05),
                    Material::Hedge => {
                        let b = Self::fbm(&self.m1, local.x * 8.0 + p.x * 8.0, p.y * 8.0, p.z * 8.0, 3);
                        (scale(self.look.leaf_tint, 0.5 + 0.7 * (b + 0.5).clamp(0.0, 1.0)), 0.0)
                    }
                    Material::Grape => ([0.07, 0.02, 0.09], 0.6),
                    Material::Bud => ([0.3, 0.45, 0.1], 0.0),
                    Material::Shrub => (self.shrub(local, p), 0.0),
                    Material::Galvanised => ([0.5, 0.52, 0.55], 0.3),
                    Material::Concrete => ([0.5, 0.49, 0.46], 0.0),
                };
                let mut c = self.light(albedo, n, p, 1.0);
                if spec > 0.0 {
                    let r = view - n * (2.0 * view.dot(n));
                    let sp = r.dot(&self.sun).max(0.0).powi(24) * spec * self.sun_visibility(p);
                    c = [c[0] + sp, c[1] + sp, c[2] + sp];
                }
                c
            }
        };
        // Aerial haze, exposure, vignetting, gamma, sensor noise.
        let haze = if dist.is_finite() { 1.0 - (-dist / 220.0).exp() } else { 0.0 };
        let c = lerp3(lin, [0.7, 0.74, 0.8], haze * 0.6);
        let (du, dv) = (uv.0 - 0.5, uv.1 - 0.5);
        let vig = 1.0 - 0.35 * (du * du + dv * dv);
        let e = self.look.exposure * vig;
        let mut out = [0u8; 3];
        for k in 0..3 {
            let v = (c[k] * e).max(0.0);
            let v = v / (1.0 + 0.25 * v); // soft shoulder
            let srgb = v.powf(1.0 / 2.2) * 255.0;
            let nz = if self.noise_sigma > 0.0 {
                let h = hash(frame_seed.wrapping_mul(0x1000193) ^ pixel.wrapping_mul(3).wrapping_add(k as u64));
                // Sum of two uniforms: a cheap, bounded approximation of Gaussian noise.
                let a = (h & 0xffff) as f32 / 65535.0 + ((h >> 16) & 0xffff) as f32 / 65535.0 - 1.0;
                a * self.noise_sigma * 1.73
            } else {
                0.0
            };
            out[k] = (srgb + nz).round().clamp(0.0, 255.0) as u8;
        }
        out
    }
}
