//! The vineyard: static geometry shared by all months (trunks, posts, pipes, wires, sheds) and the
//! month-dependent objects (foliage, buds, grapes, a tractor, another robot).
//!
//! Takes a [`SimConfig`] and a seed; gives meshes with class and track id per object, plus a
//! description of every instance (`world.json`) so later stages can say which row and trunk a
//! point belongs to. Geometry of classed objects is identical across months by construction: it
//! is generated from the world seed only, never from the month.

use ksi_core::Class;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::config::SimConfig;
use crate::mesh::{Material, Mesh, V3};
use crate::month::Month;

/// When an object is drawn, by distance from the camera to its anchor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Lod {
    /// Always.
    Always,
    /// Only when the camera is nearer than this (detailed foliage).
    Near(f32),
    /// Only when the camera is at least this far (coarse hedge).
    Far(f32),
}

/// One renderable object.
#[derive(Debug, Clone)]
pub struct Object {
    /// Semantic class, `None` for background objects (foliage).
    pub class: Option<Class>,
    /// Stable identity across frames and months (0 for background objects).
    pub track_id: u64,
    /// Geometry.
    pub mesh: Mesh,
    /// Bounds, min.
    pub lo: V3,
    /// Bounds, max.
    pub hi: V3,
    /// Level of detail rule.
    pub lod: Lod,
    /// Point the LOD distance is measured to.
    pub anchor: V3,
    /// Amplitude of the wind motion of its vertices between frames, metres (0 = rigid).
    pub sway: f32,
}

impl Object {
    /// An object with bounds and anchor from its mesh, rigid.
    pub fn new(class: Option<Class>, track_id: u64, mesh: Mesh, lod: Lod) -> Self {
        let (lo, hi) = mesh.bounds();
        Self { class, track_id, mesh, lo, hi, lod, anchor: (lo + hi) * 0.5, sway: 0.0 }
    }
}

/// Description of one classed object, written to `world.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ObjectInfo {
    /// Track id (also the instance's `track_id` in annotations).
    pub track_id: u64,
    /// Class.
    pub class: Class,
    /// Row index (0-based, x = row * row_spacing), if it belongs to a row.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub row: Option<usize>,
    /// Index along the row (vines and posts), from y = 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index: Option<usize>,
    /// Ground position (x, y), metres.
    pub position: [f64; 2],
    /// Height, metres.
    pub height: f64,
    /// Post material (world v2 posts only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub kind: Option<PostKind>,
    /// Months the object is present (`None` = always).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub months: Option<Vec<Month>>,
}

/// What a trellis post is made of (world v2 has all three; v1 only wood).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PostKind {
    /// Square wooden post.
    Wood,
    /// Galvanised steel profile.
    Metal,
    /// Pre-stressed concrete post.
    Concrete,
}

/// A vine: where its trunk is and how its cordon arms run (foliage grows from these).
#[derive(Debug, Clone)]
pub struct Vine {
    /// Track id of its trunk.
    pub track_id: u64,
    /// Row index.
    pub row: usize,
    /// Base position.
    pub base: V3,
    /// Cordon (trunk top) height.
    pub height: f32,
    /// Half the gap to the neighbours, metres (arm length budget).
    pub half_gap: f32,
    /// Spines of the two cordon arms.
    pub arms: Vec<Vec<V3>>,
}

/// A trellis wire segment (drawn as a 1-pixel line).
#[derive(Debug, Clone, Copy)]
pub struct Wire {
    /// Start.
    pub a: V3,
    /// End.
    pub b: V3,
}

/// Static geometry of the vineyard.
#[derive(Debug, Clone)]
pub struct World {
    /// Parameters it was built from.
    pub config: SimConfig,
    /// Classed, month-independent objects.
    pub objects: Vec<Object>,
    /// Trellis wires.
    pub wires: Vec<Wire>,
    /// Vines (for foliage).
    pub vines: Vec<Vine>,
    /// Description of every classed object, including month-dependent vehicles.
    pub infos: Vec<ObjectInfo>,
    pub(crate) next_id: u64,
}

/// Height of the cordon (fruiting) wire, metres.
pub const CORDON_WIRE_Z: f32 = 0.85;

pub(crate) fn rng_for(seed: u64, stream: u64) -> ChaCha8Rng {
    let mut r = ChaCha8Rng::seed_from_u64(seed);
    r.set_stream(stream);
    r
}

impl World {
    /// Builds the vineyard for `config` (deterministic in `config.seed`).
    pub fn build(config: &SimConfig) -> World {
        let mut w =
            World { config: config.clone(), objects: Vec::new(), wires: Vec::new(), vines: Vec::new(), infos: Vec::new(), next_id: 1 };
        let mut rng = rng_for(config.seed, 1);
        w.add_buildings();
        w.add_headland(&mut rng_for(config.seed, 2));
        for row in 0..config.rows {
            if config.v2() {
                w.add_row_v2(row, &mut rng);
            } else {
                w.add_row(row, &mut rng);
            }
        }
        // Vehicles are described here (ids stable across months); their meshes are per month.
        let (tractor_pos, robot_pos) = (w.tractor_spots(), w.robot_spot());
        for (m_list, class, pos, h) in [
            (config.tractor_months.clone(), Class::Vehicle, tractor_pos[0], 2.6),
            (config.robot_months.clone(), Class::Robot, robot_pos, 1.1),
        ] {
            let id = w.take_id();
            w.infos.push(ObjectInfo {
                track_id: id,
                class,
                row: None,
                index: None,
                position: [pos.0 as f64, pos.1 as f64],
                height: h,
                kind: None,
                months: Some(m_list),
            });
        }
        w
    }

    pub(crate) fn take_id(&mut self) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        id
    }

    pub(crate) fn row_x(&self, row: usize) -> f32 {
        (row as f64 * self.config.row_spacing) as f32
    }

    pub(crate) fn push(&mut self, class: Class, mesh: Mesh, row: Option<usize>, index: Option<usize>, pos: (f32, f32), height: f32) -> u64 {
        let id = self.take_id();
        self.objects.push(Object::new(Some(class), id, mesh, Lod::Always));
        self.infos.push(ObjectInfo {
            track_id: id,
            class,
            row,
            index,
            position: [pos.0 as f64, pos.1 as f64],
            height: height as f64,
            kind: None,
            months: None,
        });
        id
    }

    fn add_buildings(&mut self) {
        let len = self.config.row_length as f32;
        // (centre x, centre y, size x, size y, wall height front, wall height back, material, yaw)
        let sheds = [
            (-6.5f32, len + 6.5, 6.0f32, 4.5f32, 3.3f32, 2.7f32, Material::Brick, 0.0f32),
            (-6.0, -7.5, 5.0, 4.0, 2.9, 2.4, Material::Metal, 0.0),
            (-15.0, len + 16.0, 12.0, 8.0, 5.2, 4.4, Material::Metal, 0.35),
        ];
        for (k, (cx, cy, sx, sy, hf, hb, mat, yaw)) in sheds.into_iter().enumerate() {
            let mesh = shed_mesh(V3::new(cx, cy, 0.0), sx, sy, hf, hb, mat, yaw, k as f32);
            self.push(Class::Building, mesh, None, None, (cx, cy), hf);
        }
    }

    /// Hedges and trees that close the field beyond the headlands (background, no class): real
    /// 3D structure for the views during the headland turns.
    fn add_headland(&mut self, rng: &mut ChaCha8Rng) {
        let len = self.config.row_length as f32;
        let width = (self.config.rows as f64 * self.config.row_spacing) as f32;
        let (x0, x1) = (-28.0f32, width + 22.0);
        let mut hedge = Mesh::default();
        for (y, depth) in [(len + 24.0, 1.6f32), (-20.0, 1.4)] {
            let mut x = x0;
            while x < x1 {
                let l = rng.random_range(2.5..5.0f32);
                let h = rng.random_range(2.2..3.8f32);
                let c = V3::new(x + l * 0.5, y + rng.random_range(-0.4..0.4), h * 0.5);
                hedge.append(&Mesh::oriented_box(
                    c,
                    V3::new(l * 0.5 + 0.3, depth * 0.5, h * 0.5),
                    rng.random_range(-0.05..0.05),
                    Material::Shrub,
                    c,
                ));
                x += l;
            }
        }
        for (x, depth) in [(x0, 1.5f32), (x1, 1.5)] {
            let mut y = -20.0f32;
            while y < len + 24.0 {
                let l = rng.random_range(3.0..6.0f32);
                let h = rng.random_range(2.0..3.5f32);
                let c = V3::new(x, y + l * 0.5, h * 0.5);
                hedge.append(&Mesh::oriented_box(c, V3::new(depth * 0.5, l * 0.5 + 0.3, h * 0.5), 0.0, Material::Shrub, c));
                y += l;
            }
        }
        self.objects.push(Object::new(None, 0, hedge, Lod::Always));
        // A few trees behind the hedges.
        for k in 0..10 {
            let top = k % 2 == 0;
            let x = rng.random_range(x0..x1);
            let y = if top { len + 27.0 + rng.random_range(0.0..6.0) } else { -23.0 - rng.random_range(0.0..6.0) };
            let h = rng.random_range(3.0..5.0f32);
            let base = V3::new(x, y, -0.1);
            let mut tree = Mesh::tube(&[base, base + V3::new(0.0, 0.0, h)], &[0.22, 0.15], 8, Material::Wood, V3::new(x, y, 0.0), true);
            for _ in 0..6 {
                let c = base + V3::new(rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5), h + rng.random_range(0.0..2.5));
                tree.append(&Mesh::blob(c, rng.random_range(1.2..2.2), Material::Shrub, c));
            }
            self.objects.push(Object::new(None, 0, tree, Lod::Always));
        }
    }

    fn add_row(&mut self, row: usize, rng: &mut ChaCha8Rng) {
        let x = self.row_x(row);
        let len = self.config.row_length as f32;
        let [smin, smax] = [self.config.vine_spacing[0] as f32, self.config.vine_spacing[1] as f32];
        // Vine and post positions along the row.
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
        // Pipe: one object per row, sagging between posts.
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
        let pipe = Mesh::tube(&spine, &radii, 6, Material::Pipe, V3::new(0.0, 0.0, row as f32 * 100.0), false);
        self.push(Class::Pipe, pipe, Some(row), None, (x + 0.05, len * 0.5), 0.45);
        // Posts.
        for (k, &py) in post_ys.iter().enumerate() {
            let end = k == 0 || k + 1 == post_ys.len();
            let (h, half) = if end { (2.1f32, 0.065f32) } else { (rng.random_range(1.85..1.95), rng.random_range(0.04..0.05)) };
            let lean = if end { if k == 0 { -0.25 } else { 0.25 } } else { rng.random_range(-0.03..0.03) };
            let lean_x = rng.random_range(-0.03f32..0.03);
            let base = V3::new(x, py, -0.05);
            let top = V3::new(x + lean_x, py + lean, h);
            let spine = [base, top];
            let r = half * std::f32::consts::SQRT_2;
            let mesh = Mesh::tube(&spine, &[r, r], 4, Material::Wood, V3::new(rng.random_range(0.0..50.0), 0.0, 0.0), true);
            self.push(Class::Pole, mesh, Some(row), Some(k), (x, py), h);
        }
        // Wires between the end posts.
        for z in [CORDON_WIRE_Z, 1.3, 1.75] {
            self.wires.push(Wire { a: V3::new(x, 0.0, z), b: V3::new(x, len, z) });
        }
        // Trunks.
        for (k, &vy) in ys.iter().enumerate() {
            let prev = if k > 0 { ys[k - 1] } else { vy - 1.1 };
            let next = if k + 1 < ys.len() { ys[k + 1] } else { vy + 1.1 };
            let half_gap = 0.5 * (next - prev) * 0.5;
            let (mesh, height, arms) = trunk_mesh(V3::new(x, vy, 0.0), half_gap, rng);
            let id = self.push(Class::Trunk, mesh, Some(row), Some(k), (x, vy), height);
            self.vines.push(Vine { track_id: id, row, base: V3::new(x, vy, 0.0), height, half_gap, arms });
        }
    }

    /// Where the tractor stands: one spot per month index parity (headland ends).
    pub fn tractor_spots(&self) -> [(f32, f32); 2] {
        let len = self.config.row_length as f32;
        let sp = self.config.row_spacing as f32;
        [(sp * 1.6, len + 6.5), (sp * 0.5, -6.0)]
    }

    /// Where the other robot stands.
    pub fn robot_spot(&self) -> (f32, f32) {
        (self.config.row_spacing as f32 * 2.5, -3.0)
    }

    /// Month-dependent objects: foliage (detailed near, hedge far), buds, grapes, vehicles.
    pub fn month_objects(&self, month: Month) -> Vec<Object> {
        if self.config.v2() {
            return self.month_objects_v2(month);
        }
        let look = month.look();
        let mut out = Vec::new();
        let mut rng = rng_for(self.config.seed ^ 0x9e37_79b9_7f4a_7c15, 100 + month.number() as u64);
        for vine in &self.vines {
            let cz = vine.base.z + vine.height;
            if look.leaves_per_vine > 0 {
                let mut leaves = Mesh::default();
                let z0 = CORDON_WIRE_Z.min(cz) + look.canopy_bottom;
                let z1 = CORDON_WIRE_Z.max(cz) + look.canopy_top;
                for _ in 0..look.leaves_per_vine {
                    let zf: f32 = rng.random::<f32>().powf(0.8);
                    let z = z0 + (z1 - z0) * zf;
                    let width = 0.1 + 0.22 * zf;
                    let c = V3::new(
                        vine.base.x + rng.random_range(-width..width),
                        vine.base.y + rng.random_range(-vine.half_gap - 0.1..vine.half_gap + 0.1),
                        z,
                    );
                    let size = look.leaf_size * rng.random_range(0.7..1.3);
                    leaves.append(&leaf(c, size, &mut rng));
                }
                let mut near = Object::new(None, 0, leaves, Lod::Near(18.0));
                near.anchor = vine.base + V3::new(0.0, 0.0, cz);
                let anchor = near.anchor;
                out.push(near);
                let half = V3::new(0.3, vine.half_gap + 0.05, 0.5 * (z1 - z0));
                let centre = V3::new(vine.base.x, vine.base.y, 0.5 * (z0 + z1));
                let hedge = Mesh::oriented_box(centre, half, 0.0, Material::Hedge, centre);
                let mut far = Object::new(None, 0, hedge, Lod::Far(18.0));
                far.anchor = anchor;
                out.push(far);
            }
            if look.buds {
                let mut buds = Mesh::default();
                for arm in &vine.arms {
                    for w in arm.windows(2) {
                        for t in [0.3f32, 0.8] {
                            let p = w[0] + (w[1] - w[0]) * t + V3::new(rng.random_range(-0.01..0.01), 0.0, 0.02);
                            buds.append(&Mesh::blob(p, rng.random_range(0.008..0.014), Material::Bud, p * 10.0));
                        }
                    }
                }
                out.push(Object::new(None, 0, buds, Lod::Near(25.0)));
            }
            if look.grapes {
                let mut grapes = Mesh::default();
                let clusters = rng.random_range(3..6);
                for _ in 0..clusters {
                    let top = V3::new(
                        vine.base.x + rng.random_range(-0.12..0.12),
                        vine.base.y + rng.random_range(-vine.half_gap..vine.half_gap),
                        CORDON_WIRE_Z.min(cz) - rng.random_range(0.03..0.12),
                    );
                    for b in 0..10 {
                        let depth = b as f32 / 10.0;
                        let spread = 0.04 * (1.0 - depth);
                        let p = top + V3::new(rng.random_range(-spread..=spread), rng.random_range(-spread..=spread), -0.14 * depth);
                        grapes.append(&Mesh::blob(p, 0.012, Material::Grape, p * 20.0));
                    }
                }
                let mut o = Object::new(None, 0, grapes, Lod::Near(18.0));
                o.anchor = vine.base + V3::new(0.0, 0.0, cz);
                out.push(o);
            }
        }
        self.vehicles(month, &mut out);
        out
    }

    /// The month's tractor and robot meshes.
    pub(crate) fn vehicles(&self, month: Month, out: &mut Vec<Object>) {
        for info in &self.infos {
            let Some(months) = &info.months else { continue };
            if !months.contains(&month) {
                continue;
            }
            let idx = months.iter().position(|m| *m == month).unwrap_or(0);
            let mesh = match info.class {
                Class::Vehicle => {
                    let spot = self.tractor_spots()[idx % 2];
                    tractor_mesh(V3::new(spot.0, spot.1, 0.0), if idx % 2 == 0 { 0.2 } else { 1.9 })
                }
                _ => {
                    let s = self.robot_spot();
                    robot_mesh(V3::new(s.0, s.1, 0.0), 1.57)
                }
            };
            out.push(Object::new(Some(info.class), info.track_id, mesh, Lod::Always));
        }
    }
}

pub(crate) fn leaf(c: V3, size: f32, rng: &mut ChaCha8Rng) -> Mesh {
    // Leaves face mostly sideways (towards the alleys), tilted at random.
    let yaw: f32 = rng.random_range(-1.2..1.2) + if rng.random::<bool>() { 0.0 } else { std::f32::consts::PI };
    let pitch: f32 = rng.random_range(-0.7..0.7);
    let n = V3::new(yaw.cos() * pitch.cos(), yaw.sin() * pitch.cos(), pitch.sin());
    let helper = if n.z.abs() < 0.9 { V3::z() } else { V3::x() };
    let a = n.cross(&helper).normalize();
    let b = n.cross(&a);
    let roll: f32 = rng.random_range(0.0..std::f32::consts::TAU);
    let (a, b) = (a * roll.cos() + b * roll.sin(), b * roll.cos() - a * roll.sin());
    let tint = rng.random::<f32>();
    let h = size * 0.5;
    Mesh::quad(
        [c - a * h, c - b * h * 0.9, c + a * h, c + b * h * 0.9],
        [V3::new(0.0, 0.5, tint), V3::new(0.5, 0.0, tint), V3::new(1.0, 0.5, tint), V3::new(0.5, 1.0, tint)],
        Material::Leaf,
    )
}

/// A trunk with its own morphology (height, diameter, lean, bends) and two cordon arms.
fn trunk_mesh(base: V3, half_gap: f32, rng: &mut ChaCha8Rng) -> (Mesh, f32, Vec<Vec<V3>>) {
    let h: f32 = rng.random_range(0.6..1.0);
    let r0: f32 = rng.random_range(0.035..0.065);
    let lean_dir: f32 = rng.random_range(0.0..std::f32::consts::TAU);
    let lean: f32 = rng.random_range(0.0f32..8.0).to_radians().tan();
    let bends = [
        (rng.random_range(0.01..0.04f32), rng.random_range(0.6..1.6f32), rng.random_range(0.0..std::f32::consts::TAU)),
        (rng.random_range(0.005..0.02f32), rng.random_range(1.5..3.0f32), rng.random_range(0.0..std::f32::consts::TAU)),
    ];
    let bend_dir: f32 = rng.random_range(0.0..std::f32::consts::TAU);
    let n = 8;
    let mut spine = Vec::new();
    let mut radius = Vec::new();
    for k in 0..=n {
        let t = k as f32 / n as f32;
        let z = h * t;
        let mut off = V3::new(lean_dir.cos(), lean_dir.sin(), 0.0) * (lean * z);
        for (i, (amp, freq, ph)) in bends.iter().enumerate() {
            let d = bend_dir + i as f32 * 1.7;
            off += V3::new(d.cos(), d.sin(), 0.0) * (amp * (std::f32::consts::PI * freq * t + ph).sin());
        }
        spine.push(base + off + V3::new(0.0, 0.0, z - if k == 0 { 0.03 } else { 0.0 }));
        let flare = if t < 0.1 { 1.0 + 3.0 * (0.1 - t) } else { 1.0 };
        let head = if t > 0.85 { 1.0 + 1.5 * (t - 0.85) } else { 1.0 };
        radius.push(r0 * (1.0 - 0.25 * t) * flare * head * (1.0 + 0.08 * (t * 17.0 + lean_dir).sin()));
    }
    let top = *spine.last().unwrap_or(&base);
    let r_top = *radius.last().unwrap_or(&r0);
    let seed_off = V3::new(rng.random_range(0.0..100.0), rng.random_range(0.0..100.0), 0.0);
    let mut mesh = Mesh::tube(&spine, &radius, 10, Material::Bark, seed_off, true);
    let mut arms = Vec::new();
    for dir in [-1.0f32, 1.0] {
        let len = (half_gap - 0.05).max(0.2) * rng.random_range(0.8..1.0);
        let mut arm = Vec::new();
        let mut rr = Vec::new();
        for k in 0..=6 {
            let t = k as f32 / 6.0;
            let y = dir * len * t;
            let z = top.z + (CORDON_WIRE_Z - top.z) * t.powf(0.7) + 0.04 * (std::f32::consts::PI * t).sin();
            arm.push(V3::new(top.x + (base.x - top.x) * t + 0.01 * (9.0 * t).sin(), top.y + y, z));
            rr.push(r_top * (0.65 - 0.35 * t));
        }
        mesh.append(&Mesh::tube(&arm, &rr, 6, Material::Bark, seed_off + V3::new(7.0 * dir, 0.0, 0.0), true));
        arms.push(arm);
    }
    (mesh, h, arms)
}

/// A shed with a pent roof; walls carry (u along wall, height, wall id) local coordinates.
#[allow(clippy::too_many_arguments)]
fn shed_mesh(c: V3, sx: f32, sy: f32, h_front: f32, h_back: f32, mat: Material, yaw: f32, seed: f32) -> Mesh {
    let (s, co) = yaw.sin_cos();
    let rot = |x: f32, y: f32| V3::new(c.x + co * x - s * y, c.y + s * x + co * y, 0.0);
    let (hx, hy) = (sx * 0.5, sy * 0.5);
    // Front faces +x (towards the vines) and is the high side.
    let corners = [rot(hx, -hy), rot(hx, hy), rot(-hx, hy), rot(-hx, -hy)];
    let heights = [h_front, h_front, h_back, h_back];
    let mut mesh = Mesh::default();
    let mut u0 = 0.0f32;
    for i in 0..4 {
        let (a, b) = (corners[i], corners[(i + 1) % 4]);
        let (ha, hb) = (heights[i], heights[(i + 1) % 4]);
        let l = (b - a).norm();
        let wid = i as f32 + seed * 10.0;
        mesh.append(&Mesh::quad(
            [a, b, b + V3::new(0.0, 0.0, hb), a + V3::new(0.0, 0.0, ha)],
            [V3::new(u0, 0.0, wid), V3::new(u0 + l, 0.0, wid), V3::new(u0 + l, hb, wid), V3::new(u0, ha, wid)],
            mat,
        ));
        u0 += l;
    }
    // Roof with an overhang.
    let o = 0.3;
    let rc = [rot(hx + o, -hy - o), rot(hx + o, hy + o), rot(-hx - o, hy + o), rot(-hx - o, -hy - o)];
    let slope = (h_front - h_back) / sx;
    let rz = [h_front + o * slope, h_front + o * slope, h_back - o * slope, h_back - o * slope];
    let p: [V3; 4] = std::array::from_fn(|i| rc[i] + V3::new(0.0, 0.0, rz[i] + 0.02));
    let l: [V3; 4] = std::array::from_fn(|i| V3::new(p[i].x - c.x, p[i].y - c.y, seed * 10.0 + 9.0));
    // Wound so the normal points up.
    mesh.append(&Mesh::quad([p[0], p[3], p[2], p[1]], [l[0], l[3], l[2], l[1]], Material::Roof));
    mesh
}

fn wheel(centre: V3, axis: V3, r: f32, width: f32, id: f32) -> Mesh {
    let spine = [centre - axis * (width * 0.5), centre + axis * (width * 0.5)];
    let mut m = Mesh::tube(&spine, &[r, r], 16, Material::Tyre, V3::new(id * 10.0, 0.0, 0.0), true);
    // Close the other side too.
    let back = Mesh::tube(&[spine[1], spine[0]], &[r, r], 16, Material::Tyre, V3::new(id * 10.0, 0.0, 0.0), true);
    m.append(&back);
    m
}

fn tractor_mesh(c: V3, yaw: f32) -> Mesh {
    let (s, co) = yaw.sin_cos();
    let fwd = V3::new(co, s, 0.0);
    let side = V3::new(-s, co, 0.0);
    let at = |f: f32, l: f32, z: f32| c + fwd * f + side * l + V3::new(0.0, 0.0, z);
    let mut m = Mesh::default();
    m.append(&Mesh::oriented_box(at(0.9, 0.0, 1.0), V3::new(0.9, 0.45, 0.35), yaw, Material::Paint(0), V3::new(0.0, 0.0, 1.0)));
    m.append(&Mesh::oriented_box(at(-0.3, 0.0, 0.9), V3::new(0.5, 0.55, 0.35), yaw, Material::Paint(0), V3::new(3.0, 0.0, 1.0)));
    // Cabin: four pillars, a roof and dark glass.
    for (f, l) in [(0.15f32, 0.55f32), (0.15, -0.55), (-0.75, 0.55), (-0.75, -0.55)] {
        m.append(&Mesh::oriented_box(at(f, l, 1.85), V3::new(0.04, 0.04, 0.6), yaw, Material::Paint(1), V3::zeros()));
    }
    m.append(&Mesh::oriented_box(at(-0.3, 0.0, 2.5), V3::new(0.55, 0.65, 0.06), yaw, Material::Paint(0), V3::new(6.0, 0.0, 0.0)));
    m.append(&Mesh::oriented_box(at(-0.3, 0.0, 1.85), V3::new(0.42, 0.5, 0.55), yaw, Material::Glass, V3::zeros()));
    for l in [-1.0f32, 1.0] {
        m.append(&wheel(at(-0.55, l * 0.8, 0.72), side, 0.72, 0.42, 1.0 + l));
        m.append(&wheel(at(1.3, l * 0.7, 0.45), side, 0.45, 0.3, 5.0 + l));
    }
    m
}

fn robot_mesh(c: V3, yaw: f32) -> Mesh {
    let (s, co) = yaw.sin_cos();
    let fwd = V3::new(co, s, 0.0);
    let side = V3::new(-s, co, 0.0);
    let at = |f: f32, l: f32, z: f32| c + fwd * f + side * l + V3::new(0.0, 0.0, z);
    let mut m = Mesh::default();
    m.append(&Mesh::oriented_box(at(0.0, 0.0, 0.55), V3::new(0.6, 0.4, 0.18), yaw, Material::Paint(2), V3::new(0.0, 0.0, 2.0)));
    m.append(&Mesh::oriented_box(at(0.45, 0.0, 0.95), V3::new(0.05, 0.05, 0.25), yaw, Material::Paint(1), V3::zeros()));
    m.append(&Mesh::oriented_box(at(0.45, 0.0, 1.22), V3::new(0.08, 0.12, 0.05), yaw, Material::Glass, V3::zeros()));
    for (f, l) in [(0.45f32, 0.48f32), (0.45, -0.48), (-0.45, 0.48), (-0.45, -0.48)] {
        m.append(&Mesh::oriented_box(at(f, l, 0.5), V3::new(0.04, 0.04, 0.15), yaw, Material::Paint(1), V3::zeros()));
        m.append(&wheel(at(f, l, 0.22), side, 0.22, 0.12, f + l));
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_matches_the_spec() {
        let cfg = SimConfig::default();
        let w = World::build(&cfg);
        let trunks: Vec<_> = w.infos.iter().filter(|i| i.class == Class::Trunk).collect();
        let posts = w.infos.iter().filter(|i| i.class == Class::Pole).count();
        assert!(trunks.len() >= 4 * 45, "{} trunks", trunks.len());
        assert!(posts >= 4 * 9);
        assert_eq!(w.infos.iter().filter(|i| i.class == Class::Pipe).count(), 4);
        assert!(w.infos.iter().filter(|i| i.class == Class::Building).count() >= 2);
        for t in &trunks {
            assert!((0.55..=1.0).contains(&t.height), "trunk height {}", t.height);
        }
        // Spacing within 1.0..1.3 m along each row.
        for row in 0..4 {
            let ys: Vec<f64> = trunks.iter().filter(|t| t.row == Some(row)).map(|t| t.position[1]).collect();
            for p in ys.windows(2) {
                let d = p[1] - p[0];
                assert!((0.999..=1.301).contains(&d), "spacing {d}");
            }
        }
        // Track ids are unique.
        let mut ids: Vec<u64> = w.infos.iter().map(|i| i.track_id).collect();
        ids.sort();
        ids.dedup();
        assert_eq!(ids.len(), w.infos.len());
    }

    #[test]
    fn classed_geometry_is_month_independent_and_foliage_grows() {
        let cfg = SimConfig::default();
        let a = World::build(&cfg);
        let b = World::build(&cfg);
        assert_eq!(a.objects.len(), b.objects.len());
        assert_eq!(a.objects[10].mesh.pos, b.objects[10].mesh.pos);
        let tris = |m: Month| a.month_objects(m).iter().filter(|o| o.class.is_none()).map(|o| o.mesh.tris.len()).sum::<usize>();
        assert_eq!(tris(Month::March), 0);
        assert!(tris(Month::May) < tris(Month::June));
        assert!(tris(Month::June) < tris(Month::September));
    }
}
