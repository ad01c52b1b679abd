//! World v2 geometry: per-trunk morphology (lean, bends, forks, uni- or bilateral cordons, spurs)
//! on a shared bark texture, posts of three kinds (wood, metal, concrete), and month objects seeded
//! per month (a canopy that hangs low in June and September, suckers, weeds under the vines).
//!
//! Takes the world's config and random streams; gives meshes added to the [`World`]. Classed
//! geometry is built from the world seed only, so it is identical in every month.

use ksi_core::Class;
use rand::Rng;
use rand_chacha::ChaCha8Rng;

use crate::mesh::{Material, Mesh, V3};
use crate::month::Month;
use crate::scene::{CORDON_WIRE_Z, Lod, Object, PostKind, Vine, Wire, World, leaf, rng_for};

/// Wind amplitude of the foliage, metres.
pub const LEAF_SWAY: f32 = 0.012;

impl World {
    /// One vine row in the v2 look: pipe, posts of mixed kinds, wires, trunks.
    pub(crate) fn add_row_v2(&mut self, row: usize, rng: &mut ChaCha8Rng) {
        let x = self.row_x(row);
        let len = self.config.row_length as f32;
        let [smin, smax] = [self.config.vine_spacing[0] as f32, self.config.vine_spacing[1] as f32];
        let mut ys = Vec::new();
        let mut y = 1.0f32;
        while y < len - 0.8 {
            ys.push(y);
            y += rng.random_range(smin..=smax);
        }
        let mut post_ys = vec![0.0f32];
        for k in (self.config.post_every..ys.len()).step_by(self.config.post_every) {
            post_ys.push(0.5 * (ys[k - 1] + ys[k]));
        }
        post_ys.push(len);
        let mut spine = Vec::new();
        let mut yy = 0.0f32;
        while yy <= len + 1e-3 {
            let i = post_ys.partition_point(|p| *p <= yy).clamp(1, post_ys.len() - 1);
            let (p0, p1) = (post_ys[i - 1], post_ys[i]);
            let f = ((yy - p0) / (p1 - p0).max(1e-3)).clamp(0.0, 1.0);
            spine.push(V3::new(x + 0.05, yy, 0.45 - 0.035 * (std::f32::consts::PI * f).sin()));
            yy += 0.5;
        }
        let radii = vec![0.009f32; spine.len()];
        let pipe = Mesh::tube(&spine, &radii, 6, Material::Pipe, V3::zeros(), false);
        self.push(Class::Pipe, pipe, Some(row), None, (x + 0.05, len * 0.5), 0.45);
        // Each row was built with one kind of post; repairs brought in the others.
        let main = [PostKind::Wood, PostKind::Concrete, PostKind::Metal][rng.random_range(0..3usize)];
        for (k, &py) in post_ys.iter().enumerate() {
            let end = k == 0 || k + 1 == post_ys.len();
            let kind = if end {
                if main == PostKind::Metal { PostKind::Wood } else { main }
            } else if rng.random::<f32>() < 0.3 {
                [PostKind::Wood, PostKind::Concrete, PostKind::Metal][rng.random_range(0..3usize)]
            } else {
                main
            };
            let (h, half, mat, sides) = match kind {
                PostKind::Wood if end => (2.1f32, 0.065f32, Material::Wood, 4usize),
                PostKind::Wood => (rng.random_range(1.8..1.95), rng.random_range(0.038..0.05), Material::Wood, 4),
                PostKind::Concrete if end => (2.1, 0.05, Material::Concrete, 4),
                PostKind::Concrete => (rng.random_range(1.75..1.9), rng.random_range(0.032..0.038), Material::Concrete, 4),
                PostKind::Metal => (rng.random_range(1.8..1.95), rng.random_range(0.018..0.024), Material::Galvanised, 6),
            };
            let lean = if end { if k == 0 { -0.25 } else { 0.25 } } else { rng.random_range(-0.04..0.04) };
            let lean_x = rng.random_range(-0.04f32..0.04);
            let base = V3::new(x, py, -0.05);
            let top = V3::new(x + lean_x, py + lean, h);
            let r = if sides == 4 { half * std::f32::consts::SQRT_2 } else { half };
            let mesh = Mesh::tube(&[base, top], &[r, r], sides, mat, V3::zeros(), true);
            let id = self.push(Class::Pole, mesh, Some(row), Some(k), (x, py), h);
            if let Some(info) = self.infos.iter_mut().rev().find(|i| i.track_id == id) {
                info.kind = Some(kind);
            }
        }
        for z in [CORDON_WIRE_Z, 1.3, 1.75] {
            self.wires.push(Wire { a: V3::new(x, 0.0, z), b: V3::new(x, len, z) });
        }
        for (k, &vy) in ys.iter().enumerate() {
            let prev = if k > 0 { ys[k - 1] } else { vy - 1.1 };
            let next = if k + 1 < ys.len() { ys[k + 1] } else { vy + 1.1 };
            let half_gap = 0.5 * (next - prev) * 0.5;
            let (mesh, height, arms) = trunk_mesh_v2(V3::new(x, vy, 0.0), half_gap, rng);
            let id = self.push(Class::Trunk, mesh, Some(row), Some(k), (x, vy), height);
            self.vines.push(Vine { track_id: id, row, base: V3::new(x, vy, 0.0), height, half_gap, arms });
        }
    }

    /// Month objects of world v2, seeded by the world and the month.
    pub(crate) fn month_objects_v2(&self, month: Month) -> Vec<Object> {
        let look = month.look_v2();
        let mut out = Vec::new();
        let mut rng = rng_for(self.config.seed ^ 0x2545_f491_4f6c_dd1d, 300 + month.number() as u64);
        let growing = matches!(month, Month::May | Month::June | Month::July | Month::August | Month::September);
        for vine in &self.vines {
            let cz = vine.base.z + vine.height;
            let anchor = vine.base + V3::new(0.0, 0.0, cz);
            if look.leaves_per_vine > 0 {
                let mut leaves = Mesh::default();
                let z0 = CORDON_WIRE_Z.min(cz) + look.canopy_bottom;
                let z1 = CORDON_WIRE_Z.max(cz) + look.canopy_top;
                let zc = CORDON_WIRE_Z.min(cz);
                let n = (look.leaves_per_vine as f32 * rng.random_range(0.8..1.2)) as usize;
                for _ in 0..n {
                    let zf: f32 = rng.random::<f32>();
                    let z = z0 + (z1 - z0) * zf;
                    // Upright shoots above the cordon; below it a curtain of hanging shoots on
                    // both faces of the row, thinner towards its bottom edge.
                    let (xo, spread) = if z < zc {
                        let side = if rng.random::<bool>() { 1.0 } else { -1.0 };
                        (side * rng.random_range(0.06..0.2), 0.05)
                    } else {
                        (0.0, 0.1 + 0.2 * ((z - zc) / (z1 - zc).max(0.1)).min(1.0))
                    };
                    if z < zc && rng.random::<f32>() < 0.35 * (zc - z) / (zc - z0).max(0.05) {
                        continue;
                    }
                    let c = V3::new(
                        vine.base.x + xo + rng.random_range(-spread..spread),
                        vine.base.y + rng.random_range(-vine.half_gap - 0.12..vine.half_gap + 0.12),
                        z,
                    );
                    let size = look.leaf_size * rng.random_range(0.6..1.4);
                    leaves.append(&leaf(c, size, &mut rng));
                }
                let mut near = Object::new(None, 0, leaves, Lod::Near(20.0));
                near.anchor = anchor;
                near.sway = LEAF_SWAY;
                out.push(near);
                let half = V3::new(0.28, vine.half_gap + 0.05, 0.5 * (z1 - z0));
                let centre = V3::new(vine.base.x, vine.base.y, 0.5 * (z0 + z1));
                let hedge = Mesh::oriented_box(centre, half, 0.0, Material::Hedge, centre);
                let mut far = Object::new(None, 0, hedge, Lod::Far(20.0));
                far.anchor = anchor;
                out.push(far);
            }
            let mut low = Mesh::default();
            if growing {
                // Suckers: a few shoots from the trunk's foot.
                for _ in 0..rng.random_range(0..4usize) {
                    let a = rng.random_range(0.0..std::f32::consts::TAU);
                    let p0 = vine.base + V3::new(0.03 * a.cos(), 0.03 * a.sin(), rng.random_range(0.02..0.25));
                    let hgt = rng.random_range(0.1..0.35);
                    let p1 = p0 + V3::new(0.08 * a.cos(), 0.08 * a.sin(), hgt);
                    low.append(&Mesh::tube(&[p0, p1], &[0.004, 0.003], 4, Material::Bud, V3::zeros(), false));
                    for k in 0..rng.random_range(2..6usize) {
                        let t = (k as f32 + 0.5) / 5.0;
                        let c = p0 + (p1 - p0) * t + V3::new(rng.random_range(-0.03..0.03), rng.random_range(-0.03..0.03), 0.0);
                        low.append(&leaf(c, look.leaf_size.max(0.05) * rng.random_range(0.5..1.0), &mut rng));
                    }
                }
            }
            // Weeds under the vines: more as the season goes on, none in a tilled March.
            let weeds = match month {
                Month::March => 0,
                Month::April => 2,
                Month::May => 5,
                _ => 8,
            };
            for _ in 0..rng.random_range(0..=weeds) {
                let c = V3::new(
                    vine.base.x + rng.random_range(-0.3..0.3),
                    vine.base.y + rng.random_range(-vine.half_gap..vine.half_gap),
                    rng.random_range(0.02..0.12),
                );
                low.append(&leaf(c, rng.random_range(0.04..0.09), &mut rng));
            }
            if !low.tris.is_empty() {
                let mut o = Object::new(None, 0, low, Lod::Near(14.0));
                o.anchor = vine.base;
                o.sway = LEAF_SWAY * 0.5;
                out.push(o);
            }
            if look.buds {
                let mut buds = Mesh::default();
                for arm in &vine.arms {
                    for w in arm.windows(2) {
                        for t in [0.3f32, 0.8] {
                            let p = w[0] + (w[1] - w[0]) * t + V3::new(rng.random_range(-0.01..0.01), 0.0, 0.02);
                            buds.append(&Mesh::blob(p, rng.random_range(0.006..0.012), Material::Bud, p * 10.0));
                        }
                    }
                }
                out.push(Object::new(None, 0, buds, Lod::Near(25.0)));
            }
            if look.grapes {
                let mut grapes = Mesh::default();
                for _ in 0..rng.random_range(3..7) {
                    let top = V3::new(
                        vine.base.x + rng.random_range(-0.12..0.12),
                        vine.base.y + rng.random_range(-vine.half_gap..vine.half_gap),
                        CORDON_WIRE_Z.min(cz) - rng.random_range(0.03..0.15),
                    );
                    for b in 0..10 {
                        let depth = b as f32 / 10.0;
                        let spread = 0.04 * (1.0 - depth);
                        let p = top + V3::new(rng.random_range(-spread..=spread), rng.random_range(-spread..=spread), -0.14 * depth);
                        grapes.append(&Mesh::blob(p, 0.011, Material::Grape, p * 20.0));
                    }
                }
                let mut o = Object::new(None, 0, grapes, Lod::Near(18.0));
                o.anchor = anchor;
                out.push(o);
            }
        }
        self.vehicles(month, &mut out);
        out
    }
}

/// A v2 trunk: thin, with its own lean, bends, an optional fork, a uni- or bilateral cordon with
/// drooping or rising arms and spurs. The bark texture is shared (no per-trunk offset): trunks
/// differ by shape, not by a texture fingerprint.
fn trunk_mesh_v2(base: V3, half_gap: f32, rng: &mut ChaCha8Rng) -> (Mesh, f32, Vec<Vec<V3>>) {
    use std::f32::consts::{PI, TAU};
    let h: f32 = rng.random_range(0.55..0.95);
    let r0: f32 = rng.random_range(0.022..0.042);
    let lean_dir: f32 = rng.random_range(0.0..TAU);
    let lean: f32 = rng.random_range(0.0f32..12.0).to_radians().tan();
    let bends = [
        (rng.random_range(0.01..0.06f32), rng.random_range(0.6..1.6f32), rng.random_range(0.0..TAU)),
        (rng.random_range(0.005..0.03f32), rng.random_range(1.5..3.5f32), rng.random_range(0.0..TAU)),
    ];
    let bend_dir: f32 = rng.random_range(0.0..TAU);
    let n = 10;
    let mut spine = Vec::new();
    let mut radius = Vec::new();
    for k in 0..=n {
        let t = k as f32 / n as f32;
        let z = h * t;
        let mut off = V3::new(lean_dir.cos(), lean_dir.sin(), 0.0) * (lean * z);
        for (i, (amp, freq, ph)) in bends.iter().enumerate() {
            let d = bend_dir + i as f32 * 1.7;
            off += V3::new(d.cos(), d.sin(), 0.0) * (amp * (PI * freq * t + ph).sin());
        }
        spine.push(base + off + V3::new(0.0, 0.0, z - if k == 0 { 0.03 } else { 0.0 }));
        let flare = if t < 0.08 { 1.0 + 2.5 * (0.08 - t) / 0.08 * 0.3 } else { 1.0 };
        let head = if t > 0.85 { 1.0 + 2.0 * (t - 0.85) } else { 1.0 };
        radius.push(r0 * (1.0 - 0.2 * t) * flare * head * (1.0 + 0.1 * (t * 13.0 + lean_dir).sin()));
    }
    let top = *spine.last().unwrap_or(&base);
    let r_top = *radius.last().unwrap_or(&r0);
    let mut mesh = Mesh::tube(&spine, &radius, 10, Material::Bark, V3::zeros(), true);
    // A fork: a second, thinner stem leaving the trunk and rejoining the head.
    if rng.random::<f32>() < 0.25 {
        let kf = rng.random_range(3..7usize);
        let side = rng.random_range(0.0..TAU);
        let p0 = spine[kf];
        let mid = (p0 + top) * 0.5 + V3::new(side.cos(), side.sin(), 0.0) * rng.random_range(0.04..0.09);
        let stem = [p0, (p0 + mid) * 0.5 + V3::new(side.cos(), side.sin(), 0.0) * 0.015, mid, (mid + top) * 0.5, top];
        let rs: Vec<f32> = (0..stem.len()).map(|i| radius[kf] * (0.55 - 0.05 * i as f32)).collect();
        mesh.append(&Mesh::tube(&stem, &rs, 8, Material::Bark, V3::zeros(), true));
    }
    let mut arms = Vec::new();
    let bilateral = rng.random::<f32>() < 0.7;
    let first = if rng.random::<bool>() { 1.0f32 } else { -1.0 };
    let dirs: Vec<f32> = if bilateral { vec![-1.0, 1.0] } else { vec![first] };
    for dir in dirs {
        let reach = if bilateral { half_gap - 0.05 } else { 2.0 * half_gap - 0.1 };
        let len = reach.max(0.2) * rng.random_range(0.75..1.0);
        let droop = rng.random_range(-0.05..0.06f32);
        let wave = rng.random_range(0.005..0.03f32);
        let wph = rng.random_range(0.0..TAU);
        let mut arm = Vec::new();
        let mut rr = Vec::new();
        for k in 0..=8 {
            let t = k as f32 / 8.0;
            let z = top.z + (CORDON_WIRE_Z - top.z) * t.powf(0.6) + droop * (PI * t).sin();
            let xo = wave * (5.0 * t + wph).sin();
            arm.push(V3::new(top.x + (base.x - top.x) * t + xo, top.y + dir * len * t, z));
            rr.push(r_top * (0.7 - 0.4 * t));
        }
        mesh.append(&Mesh::tube(&arm, &rr, 6, Material::Bark, V3::zeros(), true));
        // Spurs: short pruned stubs pointing up.
        for _ in 0..rng.random_range(2..5usize) {
            let k = rng.random_range(1..8usize);
            let p = arm[k];
            let tip = p + V3::new(rng.random_range(-0.02..0.02), rng.random_range(-0.02..0.02), rng.random_range(0.03..0.07));
            mesh.append(&Mesh::tube(&[p, tip], &[rr[k] * 0.6, rr[k] * 0.4], 5, Material::Bark, V3::zeros(), true));
        }
        arms.push(arm);
    }
    (mesh, h, arms)
}
