//! Cast shadows on the ground for world v2: a per-month sun-direction shadow map.
//!
//! Takes the month's objects (trunks, posts, pipes, leaves), the wires and the sun direction;
//! gives a grid over the vine block (2 cm cells) holding the share of sunlight blocked, built once
//! per month by projecting every triangle along the sun onto `z = 0`. The ground shader samples it
//! bilinearly, so shadow edges are soft at the scale of the cells.

use crate::mesh::{Material, V3};
use crate::scene::{Object, Wire};

/// Cell size, metres.
pub const CELL: f32 = 0.02;

/// Blocked-sunlight grid on the ground plane.
#[derive(Debug, Clone)]
pub struct ShadowMap {
    x0: f32,
    y0: f32,
    nx: usize,
    ny: usize,
    /// 0 = sunlit, 255 = fully blocked.
    cells: Vec<u8>,
}

impl ShadowMap {
    /// An empty map covering `x0..x1`, `y0..y1`.
    pub fn new(x0: f32, x1: f32, y0: f32, y1: f32) -> Self {
        let nx = ((x1 - x0) / CELL).ceil().max(1.0) as usize;
        let ny = ((y1 - y0) / CELL).ceil().max(1.0) as usize;
        Self { x0, y0, nx, ny, cells: vec![0; nx * ny] }
    }

    /// Projects the objects and wires along `sun` (unit, pointing to the sun) onto the ground.
    pub fn build(mut self, objects: &[&Object], wires: &[Wire], sun: V3) -> Self {
        if sun.z <= 0.05 {
            return self;
        }
        let ground = |p: &V3| (p.x - sun.x * p.z / sun.z, p.y - sun.y * p.z / sun.z);
        for o in objects {
            let m = &o.mesh;
            let proj: Vec<(f32, f32)> = m.pos.iter().map(ground).collect();
            for (t, mat) in m.tris.iter().zip(&m.mat) {
                // Leaves let some light through; solid objects block it all.
                let opacity = match mat {
                    Material::Leaf => 215,
                    Material::Hedge | Material::Shrub => continue,
                    _ => 255,
                };
                self.fill_tri(proj[t[0] as usize], proj[t[1] as usize], proj[t[2] as usize], opacity);
            }
        }
        for w in wires {
            let (a, b) = (ground(&w.a), ground(&w.b));
            let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
            let steps = (len / (CELL * 0.5)).ceil() as usize;
            for k in 0..=steps {
                let t = k as f32 / steps.max(1) as f32;
                // A 2-3 mm wire blocks about a tenth of a 2 cm cell.
                self.max_at(a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t, 60);
            }
        }
        self
    }

    fn max_at(&mut self, x: f32, y: f32, v: u8) {
        let (cx, cy) = ((x - self.x0) / CELL, (y - self.y0) / CELL);
        if cx < 0.0 || cy < 0.0 {
            return;
        }
        let (i, j) = (cx as usize, cy as usize);
        if i < self.nx && j < self.ny {
            let c = &mut self.cells[j * self.nx + i];
            *c = (*c).max(v);
        }
    }

    fn fill_tri(&mut self, a: (f32, f32), b: (f32, f32), c: (f32, f32), v: u8) {
        let to = |p: (f32, f32)| ((p.0 - self.x0) / CELL, (p.1 - self.y0) / CELL);
        let (a, b, c) = (to(a), to(b), to(c));
        let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
        let xmin = a.0.min(b.0).min(c.0).floor().max(0.0) as i64;
        let xmax = (a.0.max(b.0).max(c.0).ceil() as i64).min(self.nx as i64 - 1);
        let ymin = a.1.min(b.1).min(c.1).floor().max(0.0) as i64;
        let ymax = (a.1.max(b.1).max(c.1).ceil() as i64).min(self.ny as i64 - 1);
        if xmin > xmax || ymin > ymax {
            return;
        }
        if area.abs() < 1e-6 {
            // Degenerate (edge-on) triangle: mark the cells its vertices fall in.
            for p in [a, b, c] {
                let (i, j) = (p.0 as i64, p.1 as i64);
                if (xmin..=xmax).contains(&i) && (ymin..=ymax).contains(&j) {
                    let cell = &mut self.cells[j as usize * self.nx + i as usize];
                    *cell = (*cell).max(v);
                }
            }
            return;
        }
        let inv = 1.0 / area;
        for j in ymin..=ymax {
            let y = j as f32 + 0.5;
            for i in xmin..=xmax {
                let x = i as f32 + 0.5;
                let w0 = ((b.0 - x) * (c.1 - y) - (b.1 - y) * (c.0 - x)) * inv;
                let w1 = ((c.0 - x) * (a.1 - y) - (c.1 - y) * (a.0 - x)) * inv;
                let w2 = 1.0 - w0 - w1;
                if w0 >= -0.02 && w1 >= -0.02 && w2 >= -0.02 {
                    let cell = &mut self.cells[j as usize * self.nx + i as usize];
                    *cell = (*cell).max(v);
                }
            }
        }
    }

    /// Share of sunlight blocked at ground point (x, y), bilinear between cell centres (0..1).
    #[inline]
    pub fn blocked(&self, x: f32, y: f32) -> f32 {
        let (fx, fy) = ((x - self.x0) / CELL - 0.5, (y - self.y0) / CELL - 0.5);
        if fx < 0.0 || fy < 0.0 {
            return 0.0;
        }
        let (i, j) = (fx as usize, fy as usize);
        if i + 1 >= self.nx || j + 1 >= self.ny {
            return 0.0;
        }
        let (tx, ty) = (fx - i as f32, fy - j as f32);
        let at = |i: usize, j: usize| self.cells[j * self.nx + i] as f32;
        let top = at(i, j) + (at(i + 1, j) - at(i, j)) * tx;
        let bot = at(i, j + 1) + (at(i + 1, j + 1) - at(i, j + 1)) * tx;
        (top + (bot - top) * ty) / 255.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Mesh;
    use crate::scene::Lod;

    #[test]
    fn a_post_casts_its_shadow_away_from_the_sun() {
        let post = Mesh::tube(&[V3::new(1.0, 1.0, 0.0), V3::new(1.0, 1.0, 1.0)], &[0.05, 0.05], 8, Material::Wood, V3::zeros(), true);
        let obj = Object::new(None, 0, post, Lod::Always);
        // Sun due south (-y) at 45 degrees: the shadow runs 1 m towards +y.
        let sun = V3::new(0.0, -1.0, 1.0).normalize();
        let m = ShadowMap::new(0.0, 2.0, 0.0, 3.0).build(&[&obj], &[], sun);
        assert!(m.blocked(1.0, 1.5) > 0.9, "{}", m.blocked(1.0, 1.5));
        assert!(m.blocked(1.0, 0.5) < 0.01);
        assert!(m.blocked(1.3, 1.5) < 0.01);
    }
}
