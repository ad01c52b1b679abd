//! Triangle meshes of scene objects and the generators for the shapes the vineyard needs
//! (tubes along a spine, boxes, leaves, small blobs).
//!
//! Vertices carry a world position, a normal and an object-local texture coordinate, so textures
//! stick to objects from any viewpoint and in every month.

use nalgebra::Vector3;

/// 3-vector of f32 (the renderer's precision).
pub type V3 = Vector3<f32>;

/// Surface appearance of a mesh; the shader picks its texture from this.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Material {
    /// Vine bark (trunks and cordon arms).
    Bark,
    /// Wooden trellis post.
    Wood,
    /// Black polyethylene irrigation pipe.
    Pipe,
    /// Brick wall of a shed.
    Brick,
    /// Corrugated metal cladding.
    Metal,
    /// Roof sheets.
    Roof,
    /// Painted vehicle body; the value picks the paint.
    Paint(u8),
    /// Rubber tyre.
    Tyre,
    /// Dark glass.
    Glass,
    /// A vine leaf.
    Leaf,
    /// Far canopy drawn as a hedge.
    Hedge,
    /// Grape berry.
    Grape,
    /// Green bud.
    Bud,
    /// Headland hedges and tree crowns (background vegetation).
    Shrub,
    /// Galvanised steel post (world v2).
    Galvanised,
    /// Concrete post (world v2).
    Concrete,
}

impl Material {
    /// Whether back faces must be drawn (open or flat surfaces).
    pub fn two_sided(self) -> bool {
        matches!(self, Material::Leaf | Material::Hedge)
    }
}

/// A triangle mesh of one object.
#[derive(Debug, Clone, Default)]
pub struct Mesh {
    /// World positions.
    pub pos: Vec<V3>,
    /// Unit normals (world).
    pub normal: Vec<V3>,
    /// Object-local texture coordinates.
    pub local: Vec<V3>,
    /// Triangles (indices into the vertex arrays).
    pub tris: Vec<[u32; 3]>,
    /// Material of each triangle.
    pub mat: Vec<Material>,
}

impl Mesh {
    /// Appends a vertex and returns its index.
    pub fn vertex(&mut self, p: V3, n: V3, local: V3) -> u32 {
        self.pos.push(p);
        self.normal.push(n);
        self.local.push(local);
        (self.pos.len() - 1) as u32
    }

    /// Appends a triangle.
    pub fn tri(&mut self, a: u32, b: u32, c: u32, m: Material) {
        self.tris.push([a, b, c]);
        self.mat.push(m);
    }

    /// Appends another mesh.
    pub fn append(&mut self, other: &Mesh) {
        let off = self.pos.len() as u32;
        self.pos.extend_from_slice(&other.pos);
        self.normal.extend_from_slice(&other.normal);
        self.local.extend_from_slice(&other.local);
        self.tris.extend(other.tris.iter().map(|t| [t[0] + off, t[1] + off, t[2] + off]));
        self.mat.extend_from_slice(&other.mat);
    }

    /// Axis-aligned bounds (min, max); zero box for an empty mesh.
    pub fn bounds(&self) -> (V3, V3) {
        if self.pos.is_empty() {
            return (V3::zeros(), V3::zeros());
        }
        let mut lo = V3::repeat(f32::INFINITY);
        let mut hi = V3::repeat(f32::NEG_INFINITY);
        for p in &self.pos {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        (lo, hi)
    }

    /// A tube along `spine` with per-point radius; `sides` vertices per ring, a cap at the end.
    /// Local coordinates are (ring x, ring y, arc length) + `local_offset`, continuous around the tube.
    pub fn tube(spine: &[V3], radius: &[f32], sides: usize, m: Material, local_offset: V3, cap: bool) -> Mesh {
        let mut mesh = Mesh::default();
        if spine.len() < 2 {
            return mesh;
        }
        // Parallel-transport frames avoid twisting along bends.
        let t0 = (spine[1] - spine[0]).normalize();
        let helper = if t0.z.abs() < 0.9 { V3::z() } else { V3::x() };
        let mut u = t0.cross(&helper).normalize();
        let mut arc = 0.0f32;
        let mut rings = Vec::with_capacity(spine.len());
        for i in 0..spine.len() {
            let t = if i + 1 < spine.len() { spine[i + 1] - spine[i] } else { spine[i] - spine[i - 1] }.normalize();
            u = (u - t * u.dot(&t)).normalize();
            let v = t.cross(&u);
            if i > 0 {
                arc += (spine[i] - spine[i - 1]).norm();
            }
            let base = mesh.pos.len() as u32;
            for s in 0..sides {
                let a = s as f32 / sides as f32 * std::f32::consts::TAU;
                let dir = u * a.cos() + v * a.sin();
                let r = radius[i];
                let local = V3::new(a.cos() * r, a.sin() * r, arc) + local_offset;
                mesh.vertex(spine[i] + dir * r, dir, local);
            }
            rings.push(base);
        }
        for w in rings.windows(2) {
            let (a, b) = (w[0], w[1]);
            for s in 0..sides as u32 {
                let s1 = (s + 1) % sides as u32;
                mesh.tri(a + s, a + s1, b + s1, m);
                mesh.tri(a + s, b + s1, b + s, m);
            }
        }
        if cap {
            let last = *spine.last().unwrap_or(&spine[0]);
            let t = (spine[spine.len() - 1] - spine[spine.len() - 2]).normalize();
            let c = mesh.vertex(last, t, V3::new(0.0, 0.0, arc) + local_offset);
            let b = *rings.last().unwrap_or(&0);
            for s in 0..sides as u32 {
                let s1 = (s + 1) % sides as u32;
                mesh.tri(b + s, b + s1, c, m);
            }
        }
        mesh
    }

    /// An oriented box: centre, half extents along the yaw-rotated axes, yaw about z (radians).
    /// Local coordinates are box-local positions + `local_offset`.
    pub fn oriented_box(centre: V3, half: V3, yaw: f32, m: Material, local_offset: V3) -> Mesh {
        let (s, c) = yaw.sin_cos();
        let ax = V3::new(c, s, 0.0);
        let ay = V3::new(-s, c, 0.0);
        let az = V3::z();
        let mut mesh = Mesh::default();
        // Each face: normal axis, sign, and the two in-face axes.
        let faces: [(V3, f32, V3, f32, V3, f32); 6] = [
            (ax, half.x, ay, half.y, az, half.z),
            (-ax, half.x, -ay, half.y, az, half.z),
            (ay, half.y, -ax, half.x, az, half.z),
            (-ay, half.y, ax, half.x, az, half.z),
            (az, half.z, ax, half.x, ay, half.y),
            (-az, half.z, -ax, half.x, ay, half.y),
        ];
        for (n, hn, a, ha, b, hb) in faces {
            let base = mesh.pos.len() as u32;
            for (sa, sb) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let off = n * hn + a * (sa * ha) + b * (sb * hb);
                let local = V3::new(off.dot(&ax), off.dot(&ay), off.dot(&az)) + local_offset;
                mesh.vertex(centre + off, n, local);
            }
            mesh.tri(base, base + 1, base + 2, m);
            mesh.tri(base, base + 2, base + 3, m);
        }
        mesh
    }

    /// A flat quad with corners `p0..p3` (counter-clockwise seen from the front) and local coords.
    pub fn quad(p: [V3; 4], local: [V3; 4], m: Material) -> Mesh {
        let n = (p[1] - p[0]).cross(&(p[3] - p[0])).normalize();
        let mut mesh = Mesh::default();
        for i in 0..4 {
            mesh.vertex(p[i], n, local[i]);
        }
        mesh.tri(0, 1, 2, m);
        mesh.tri(0, 2, 3, m);
        mesh
    }

    /// A small octahedron blob (berries, buds), radius `r`.
    pub fn blob(c: V3, r: f32, m: Material, local: V3) -> Mesh {
        let mut mesh = Mesh::default();
        let dirs = [V3::x(), -V3::x(), V3::y(), -V3::y(), V3::z(), -V3::z()];
        for d in dirs {
            mesh.vertex(c + d * r, d, local + d * r);
        }
        let faces = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]];
        for f in faces {
            mesh.tri(f[0], f[1], f[2], m);
        }
        mesh
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tube_and_box_shapes() {
        let spine = [V3::new(0.0, 0.0, 0.0), V3::new(0.0, 0.0, 1.0)];
        let t = Mesh::tube(&spine, &[0.1, 0.1], 8, Material::Bark, V3::zeros(), true);
        assert_eq!(t.pos.len(), 17);
        assert_eq!(t.tris.len(), 24);
        for (p, n) in t.pos.iter().zip(&t.normal).take(16) {
            assert!(((p.x * p.x + p.y * p.y).sqrt() - 0.1).abs() < 1e-6);
            assert!((n.norm() - 1.0).abs() < 1e-5);
        }
        let b = Mesh::oriented_box(V3::new(1.0, 2.0, 3.0), V3::new(0.5, 0.25, 1.0), 0.3, Material::Wood, V3::zeros());
        let (lo, hi) = b.bounds();
        assert!((lo.z - 2.0).abs() < 1e-6 && (hi.z - 4.0).abs() < 1e-6);
        assert_eq!(b.tris.len(), 12);
        // Outward normals: each face centre lies along its normal from the box centre.
        for tri in &b.tris {
            let c = (b.pos[tri[0] as usize] + b.pos[tri[1] as usize] + b.pos[tri[2] as usize]) / 3.0;
            assert!((c - V3::new(1.0, 2.0, 3.0)).dot(&b.normal[tri[0] as usize]) > 0.0);
        }
    }
}
