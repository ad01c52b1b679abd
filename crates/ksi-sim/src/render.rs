//! Software renderer: z-buffered triangle rasteriser with near-plane clipping, analytic ground
//! plane and sky, 1-pixel trellis wires, and a deferred shading pass.
//!
//! Takes the scene objects and a `world_from_camera` pose; gives RGB, z-depth (metres), and a
//! per-pixel track id raster (the exact instance masks). Written by hand because no maintained
//! Rust crate rasterises to an id/depth G-buffer on the CPU without a GPU context; the pass
//! structure (raster -> G-buffer -> parallel shading) keeps it within the frame budget.

use ksi_core::{Camera, Pose};
use nalgebra::{Matrix3, Vector3};
use rayon::prelude::*;

use crate::mesh::V3;
use crate::scene::{Lod, Object, Wire};
use crate::shade::{Shader, Surface};

/// Near clipping distance, metres.
pub const NEAR: f32 = 0.05;
/// Farthest distance drawn for objects, metres.
pub const FAR: f32 = 250.0;

/// What the front-most surface at a pixel is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Frag {
    /// Nothing: sky.
    Sky,
    /// The ground plane z = 0.
    Ground,
    /// A trellis wire.
    Wire,
    /// Triangle `tri` of object `obj`.
    Tri {
        /// Object index.
        obj: u32,
        /// Triangle index within the object's mesh.
        tri: u32,
    },
}

/// Result of rendering one view.
#[derive(Debug, Clone)]
pub struct RenderOutput {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// RGB8, row-major.
    pub rgb: Vec<u8>,
    /// z-depth in metres along the optical axis (`f32::INFINITY` for sky).
    pub depth: Vec<f32>,
    /// Track id of the classed object at each pixel (0 = none).
    pub track: Vec<u32>,
}

impl RenderOutput {
    /// Depth as millimetres (0 = none or beyond 65.535 m), as stored in session depth PNGs.
    pub fn depth_mm(&self) -> Vec<u16> {
        self.depth.iter().map(|&z| if z.is_finite() && z > 0.0 && z * 1000.0 < 65535.5 { (z * 1000.0).round() as u16 } else { 0 }).collect()
    }
}

struct Gbuf {
    w: usize,
    h: usize,
    z: Vec<f32>,
    frag: Vec<Frag>,
    bary: Vec<[f32; 2]>,
}

#[derive(Clone, Copy)]
struct RVert {
    p: V3,
    b: [f32; 3],
}

/// Camera transform in f32 for the hot loops.
#[derive(Debug, Clone, Copy)]
pub struct CamXf {
    /// cam_from_world rotation.
    pub r: Matrix3<f32>,
    /// cam_from_world translation.
    pub t: V3,
    /// Camera centre in world.
    pub centre: V3,
    /// world_from_cam rotation.
    pub r_wc: Matrix3<f32>,
    /// Intrinsics.
    pub fx: f32,
    /// Intrinsics.
    pub fy: f32,
    /// Intrinsics.
    pub cx: f32,
    /// Intrinsics.
    pub cy: f32,
}

impl CamXf {
    /// From a camera and its `world_from_camera` pose.
    pub fn new(cam: &Camera, world_from_camera: &Pose) -> Self {
        let cam_from_world = world_from_camera.inverse();
        let r: Matrix3<f64> = *cam_from_world.rotation.to_rotation_matrix().matrix();
        let t: Vector3<f64> = cam_from_world.translation.vector;
        let c: Vector3<f64> = world_from_camera.translation.vector;
        Self {
            r: r.cast(),
            t: t.cast(),
            centre: c.cast(),
            r_wc: r.transpose().cast(),
            fx: cam.fx as f32,
            fy: cam.fy as f32,
            cx: cam.cx as f32,
            cy: cam.cy as f32,
        }
    }
    /// World point to camera coordinates.
    #[inline]
    pub fn to_cam(&self, p: &V3) -> V3 {
        self.r * p + self.t
    }
    /// World direction of the ray through pixel (u, v), with camera-z component 1.
    #[inline]
    pub fn ray_world(&self, u: f32, v: f32) -> V3 {
        self.r_wc * V3::new((u - self.cx) / self.fx, (v - self.cy) / self.fy, 1.0)
    }
}

/// Renders one view of `objects` and `wires`.
pub fn render(
    cam: &Camera,
    world_from_camera: &Pose,
    objects: &[&Object],
    wires: &[Wire],
    shader: &Shader,
    frame_seed: u64,
) -> RenderOutput {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let xf = CamXf::new(cam, world_from_camera);
    let mut g = Gbuf { w, h, z: vec![f32::INFINITY; w * h], frag: vec![Frag::Sky; w * h], bary: vec![[0.0; 2]; w * h] };
    ground_pass(&xf, &mut g);
    let mut scratch = Vec::new();
    for (oi, obj) in objects.iter().enumerate() {
        if !visible(obj, &xf, w as f32, h as f32) {
            continue;
        }
        raster_object(oi as u32, obj, &xf, &mut g, &mut scratch);
    }
    for wire in wires {
        raster_wire(wire, &xf, &mut g);
    }
    // Deferred shading, rows in parallel; each pixel's colour depends only on its own G-buffer
    // entry, so the result is identical whatever the thread count.
    let mut rgb = vec![0u8; w * h * 3];
    let mut track = vec![0u32; w * h];
    rgb.par_chunks_mut(w * 3).zip(track.par_chunks_mut(w)).enumerate().for_each(|(row, (out, tr))| {
        for col in 0..w {
            let i = row * w + col;
            if let Frag::Tri { obj, .. } = g.frag[i] {
                let o = objects[obj as usize];
                if o.class.is_some() {
                    tr[col] = o.track_id as u32;
                }
            }
            let surf = surface(&g, i, col, row, &xf, objects);
            let dist = if g.z[i].is_finite() { g.z[i] } else { f32::INFINITY };
            let c = shader.shade(&surf, dist, frame_seed, i as u64, (col as f32 / w as f32, row as f32 / h as f32));
            out[col * 3..col * 3 + 3].copy_from_slice(&c);
        }
    });
    RenderOutput { width: w as u32, height: h as u32, rgb, depth: g.z, track }
}

/// Renders one view in the world v2 look: `ss x ss` samples per pixel, the wind pose of the
/// foliage at `time` seconds, and the camera of [`crate::camera`]. Depth and track ids come from
/// the sample on each pixel centre, so masks and depth stay exact.
#[allow(clippy::too_many_arguments)]
pub fn render_v2(
    cam: &Camera,
    world_from_camera: &Pose,
    objects: &[&Object],
    wires: &[Wire],
    shader: &Shader,
    fx: &crate::camera::CameraFx,
    frame_seed: u64,
    time: f32,
    ss: usize,
) -> RenderOutput {
    let (w, h) = (cam.width as usize, cam.height as usize);
    let ssf = ss as f32;
    let mut xf = CamXf::new(cam, world_from_camera);
    let principal = (xf.cx, xf.cy);
    xf.fx *= ssf;
    xf.fy *= ssf;
    xf.cx *= ssf;
    xf.cy *= ssf;
    let (ws, hs) = (w * ss, h * ss);
    let mut g = Gbuf { w: ws, h: hs, z: vec![f32::INFINITY; ws * hs], frag: vec![Frag::Sky; ws * hs], bary: vec![[0.0; 2]; ws * hs] };
    ground_pass(&xf, &mut g);
    let mut scratch = Vec::new();
    for (oi, obj) in objects.iter().enumerate() {
        if !visible(obj, &xf, ws as f32, hs as f32) {
            continue;
        }
        if obj.sway > 0.0 {
            raster_object_swaying(oi as u32, obj, &xf, &mut g, &mut scratch, time);
        } else {
            raster_object(oi as u32, obj, &xf, &mut g, &mut scratch);
        }
    }
    for wire in wires {
        raster_wire(wire, &xf, &mut g);
    }
    let mut lin = vec![[0f32; 3]; ws * hs];
    lin.par_chunks_mut(ws).enumerate().for_each(|(row, out)| {
        for (col, o) in out.iter_mut().enumerate() {
            let i = row * ws + col;
            let surf = surface(&g, i, col, row, &xf, objects);
            *o = shader.shade_linear_v2(&surf, g.z[i]);
        }
    });
    let img = crate::camera::resolve(&lin, ss, w, h, fx.optics_sigma_px);
    let mut depth = vec![f32::INFINITY; w * h];
    let mut track = vec![0u32; w * h];
    for r in 0..h {
        for c in 0..w {
            let i = (r * ss) * ws + c * ss;
            depth[r * w + c] = g.z[i];
            if let Frag::Tri { obj, .. } = g.frag[i] {
                let o = objects[obj as usize];
                if o.class.is_some() {
                    track[r * w + c] = o.track_id as u32;
                }
            }
        }
    }
    let rgb = crate::camera::develop(&img, &depth, w, h, principal, fx, frame_seed);
    RenderOutput { width: w as u32, height: h as u32, rgb, depth, track }
}

/// The surface seen by G-buffer entry `i` (at sample column `col`, row `row`).
fn surface(g: &Gbuf, i: usize, col: usize, row: usize, xf: &CamXf, objects: &[&Object]) -> Surface {
    match g.frag[i] {
        Frag::Sky => Surface::Sky { dir: xf.ray_world(col as f32, row as f32).normalize() },
        Frag::Ground => Surface::Ground { p: xf.centre + xf.ray_world(col as f32, row as f32) * g.z[i] },
        Frag::Wire => Surface::Wire,
        Frag::Tri { obj, tri } => {
            let o = objects[obj as usize];
            let t = o.mesh.tris[tri as usize];
            let [b1, b2] = g.bary[i];
            let b0 = 1.0 - b1 - b2;
            let (a, b, c) = (t[0] as usize, t[1] as usize, t[2] as usize);
            let m = &o.mesh;
            let p = m.pos[a] * b0 + m.pos[b] * b1 + m.pos[c] * b2;
            let mut n = m.normal[a] * b0 + m.normal[b] * b1 + m.normal[c] * b2;
            let view = (p - xf.centre).normalize();
            if n.dot(&view) > 0.0 {
                n = -n; // two-sided surfaces seen from behind
            }
            let local = m.local[a] * b0 + m.local[b] * b1 + m.local[c] * b2;
            Surface::Mesh { mat: m.mat[tri as usize], p, n: n.normalize(), local, view }
        }
    }
}

/// Wind offset of a foliage vertex at `time`: a few slow sines whose phase varies in space.
#[inline]
pub fn wind_offset(p: &V3, time: f32, amp: f32) -> V3 {
    V3::new(
        (1.7 * time + 3.1 * p.x + 2.3 * p.y + 1.3 * p.z).sin(),
        (2.3 * time + 1.9 * p.y + 2.9 * p.z + 0.7).sin(),
        0.5 * (1.3 * time + 2.1 * p.x + 3.7 * p.z + 1.9).sin(),
    ) * amp
}

fn raster_object_swaying(oi: u32, obj: &Object, xf: &CamXf, g: &mut Gbuf, scratch: &mut Vec<V3>, time: f32) {
    scratch.clear();
    scratch.extend(obj.mesh.pos.iter().map(|p| xf.to_cam(&(p + wind_offset(p, time, obj.sway)))));
    for (ti, t) in obj.mesh.tris.iter().enumerate() {
        let (a, b, c) = (scratch[t[0] as usize], scratch[t[1] as usize], scratch[t[2] as usize]);
        if a.z < NEAR && b.z < NEAR && c.z < NEAR {
            continue;
        }
        let verts = [RVert { p: a, b: [1.0, 0.0, 0.0] }, RVert { p: b, b: [0.0, 1.0, 0.0] }, RVert { p: c, b: [0.0, 0.0, 1.0] }];
        let frag = Frag::Tri { obj: oi, tri: ti as u32 };
        if a.z >= NEAR && b.z >= NEAR && c.z >= NEAR {
            raster_tri(&verts, xf, g, frag);
        } else {
            let poly = clip_near(&verts);
            for k in 1..poly.len().saturating_sub(1) {
                raster_tri(&[poly[0], poly[k], poly[k + 1]], xf, g, frag);
            }
        }
    }
}

fn ground_pass(xf: &CamXf, g: &mut Gbuf) {
    let cz = xf.centre.z;
    let w = g.w;
    g.z.par_chunks_mut(w).zip(g.frag.par_chunks_mut(w)).enumerate().for_each(|(row, (z, f))| {
        for col in 0..w {
            let d = xf.ray_world(col as f32, row as f32);
            if d.z < -1e-6 && cz > 0.0 {
                let t = -cz / d.z;
                if t < 1e5 {
                    z[col] = t;
                    f[col] = Frag::Ground;
                }
            }
        }
    });
}

fn visible(obj: &Object, xf: &CamXf, w: f32, h: f32) -> bool {
    let dist = (obj.anchor - xf.centre).norm();
    match obj.lod {
        Lod::Near(d) if dist >= d => return false,
        Lod::Far(d) if dist < d => return false,
        _ => {}
    }
    if obj.mesh.tris.is_empty() {
        return false;
    }
    // Bounding-box corners against the view frustum.
    let (lo, hi) = (obj.lo, obj.hi);
    let mut all_behind = true;
    let (mut left, mut right, mut top, mut bottom, mut far) = (true, true, true, true, true);
    for k in 0..8 {
        let p = V3::new(if k & 1 == 0 { lo.x } else { hi.x }, if k & 2 == 0 { lo.y } else { hi.y }, if k & 4 == 0 { lo.z } else { hi.z });
        let c = xf.to_cam(&p);
        if c.z > NEAR {
            all_behind = false;
        }
        if c.z < FAR {
            far = false;
        }
        // Outside tests in homogeneous form (valid for any sign of z).
        let u = xf.fx * c.x + xf.cx * c.z;
        let v = xf.fy * c.y + xf.cy * c.z;
        left = left && u < 0.0 && c.z > 0.0;
        right = right && u > w * c.z && c.z > 0.0;
        top = top && v < 0.0 && c.z > 0.0;
        bottom = bottom && v > h * c.z && c.z > 0.0;
    }
    !(all_behind || far || left || right || top || bottom)
}

fn raster_object(oi: u32, obj: &Object, xf: &CamXf, g: &mut Gbuf, scratch: &mut Vec<V3>) {
    scratch.clear();
    scratch.extend(obj.mesh.pos.iter().map(|p| xf.to_cam(p)));
    let two_sided_all = obj.mesh.mat.iter().all(|m| m.two_sided());
    for (ti, t) in obj.mesh.tris.iter().enumerate() {
        let (a, b, c) = (scratch[t[0] as usize], scratch[t[1] as usize], scratch[t[2] as usize]);
        if a.z < NEAR && b.z < NEAR && c.z < NEAR {
            continue;
        }
        if !two_sided_all && !obj.mesh.mat[ti].two_sided() {
            let n = obj.mesh.normal[t[0] as usize] + obj.mesh.normal[t[1] as usize] + obj.mesh.normal[t[2] as usize];
            let n_cam = xf.r * n;
            if n_cam.dot(&a) > 0.0 && n_cam.dot(&b) > 0.0 && n_cam.dot(&c) > 0.0 {
                continue; // back face
            }
        }
        let verts = [RVert { p: a, b: [1.0, 0.0, 0.0] }, RVert { p: b, b: [0.0, 1.0, 0.0] }, RVert { p: c, b: [0.0, 0.0, 1.0] }];
        let frag = Frag::Tri { obj: oi, tri: ti as u32 };
        if a.z >= NEAR && b.z >= NEAR && c.z >= NEAR {
            raster_tri(&verts, xf, g, frag);
        } else {
            let poly = clip_near(&verts);
            for k in 1..poly.len().saturating_sub(1) {
                raster_tri(&[poly[0], poly[k], poly[k + 1]], xf, g, frag);
            }
        }
    }
}

fn clip_near(v: &[RVert; 3]) -> Vec<RVert> {
    let mut out = Vec::with_capacity(4);
    for i in 0..3 {
        let (p, q) = (v[i], v[(i + 1) % 3]);
        let (pin, qin) = (p.p.z >= NEAR, q.p.z >= NEAR);
        if pin {
            out.push(p);
        }
        if pin != qin {
            let t = (NEAR - p.p.z) / (q.p.z - p.p.z);
            let b = [p.b[0] + (q.b[0] - p.b[0]) * t, p.b[1] + (q.b[1] - p.b[1]) * t, p.b[2] + (q.b[2] - p.b[2]) * t];
            out.push(RVert { p: p.p + (q.p - p.p) * t, b });
        }
    }
    out
}

#[inline]
fn raster_tri(v: &[RVert; 3], xf: &CamXf, g: &mut Gbuf, frag: Frag) {
    let mut s = [[0f32; 3]; 3]; // sx, sy, 1/z
    for k in 0..3 {
        let iz = 1.0 / v[k].p.z;
        s[k] = [xf.fx * v[k].p.x * iz + xf.cx, xf.fy * v[k].p.y * iz + xf.cy, iz];
    }
    let area = (s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[1][1] - s[0][1]) * (s[2][0] - s[0][0]);
    if area.abs() < 1e-9 {
        return;
    }
    let (w, h) = (g.w as f32, g.h as f32);
    let xmin = s.iter().map(|p| p[0]).fold(f32::INFINITY, f32::min).ceil().max(0.0);
    let xmax = s.iter().map(|p| p[0]).fold(f32::NEG_INFINITY, f32::max).floor().min(w - 1.0);
    let ymin = s.iter().map(|p| p[1]).fold(f32::INFINITY, f32::min).ceil().max(0.0);
    let ymax = s.iter().map(|p| p[1]).fold(f32::NEG_INFINITY, f32::max).floor().min(h - 1.0);
    if xmin > xmax || ymin > ymax {
        return;
    }
    let inv_area = 1.0 / area;
    // Edge function of edge (i -> j) at point p, scaled so the three sum to 1 inside.
    let edge = |i: usize, j: usize, x: f32, y: f32| ((s[j][0] - s[i][0]) * (y - s[i][1]) - (s[j][1] - s[i][1]) * (x - s[i][0])) * inv_area;
    let (x0, x1, y0, y1) = (xmin as usize, xmax as usize, ymin as usize, ymax as usize);
    // Per-pixel increments of the barycentrics along x.
    let dl0 = -(s[2][1] - s[1][1]) * inv_area;
    let dl1 = -(s[0][1] - s[2][1]) * inv_area;
    let dl2 = -(s[1][1] - s[0][1]) * inv_area;
    let bw: [[f32; 3]; 3] = [v[0].b, v[1].b, v[2].b];
    for row in y0..=y1 {
        let y = row as f32;
        let mut l0 = edge(1, 2, x0 as f32, y);
        let mut l1 = edge(2, 0, x0 as f32, y);
        let mut l2 = edge(0, 1, x0 as f32, y);
        let base = row * g.w;
        for col in x0..=x1 {
            if l0 >= -1e-6 && l1 >= -1e-6 && l2 >= -1e-6 {
                let iz = l0 * s[0][2] + l1 * s[1][2] + l2 * s[2][2];
                let z = 1.0 / iz;
                let idx = base + col;
                if z < g.z[idx] && z >= NEAR {
                    g.z[idx] = z;
                    g.frag[idx] = frag;
                    // Perspective-correct weights of the original triangle's vertices.
                    let (w0, w1, w2) = (l0 * s[0][2] * z, l1 * s[1][2] * z, l2 * s[2][2] * z);
                    let b1 = w0 * bw[0][1] + w1 * bw[1][1] + w2 * bw[2][1];
                    let b2 = w0 * bw[0][2] + w1 * bw[1][2] + w2 * bw[2][2];
                    g.bary[idx] = [b1, b2];
                }
            }
            l0 += dl0;
            l1 += dl1;
            l2 += dl2;
        }
    }
}

fn raster_wire(wire: &Wire, xf: &CamXf, g: &mut Gbuf) {
    let (mut a, mut b) = (xf.to_cam(&wire.a), xf.to_cam(&wire.b));
    if a.z < NEAR && b.z < NEAR {
        return;
    }
    if a.z < NEAR {
        a += (b - a) * ((NEAR - a.z) / (b.z - a.z));
    } else if b.z < NEAR {
        b += (a - b) * ((NEAR - b.z) / (a.z - b.z));
    }
    let proj = |p: V3| (xf.fx * p.x / p.z + xf.cx, xf.fy * p.y / p.z + xf.cy, 1.0 / p.z);
    let (pa, pb) = (proj(a), proj(b));
    // Clip the screen segment to the image (Liang-Barsky) before stepping.
    let (dx, dy) = (pb.0 - pa.0, pb.1 - pa.1);
    let (mut t0, mut t1) = (0f32, 1f32);
    let (w, h) = (g.w as f32 - 1.0, g.h as f32 - 1.0);
    for (p, q) in [(-dx, pa.0), (dx, w - pa.0), (-dy, pa.1), (dy, h - pa.1)] {
        if p.abs() < 1e-12 {
            if q < 0.0 {
                return;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    if t0 > t1 {
        return;
    }
    let steps = ((dx.abs().max(dy.abs())) * (t1 - t0)).ceil().max(1.0) as usize;
    for k in 0..=steps {
        let t = t0 + (t1 - t0) * k as f32 / steps as f32;
        let (x, y) = (pa.0 + dx * t, pa.1 + dy * t);
        let iz = pa.2 + (pb.2 - pa.2) * t;
        let (col, row) = (x.round() as isize, y.round() as isize);
        if col < 0 || row < 0 || col >= g.w as isize || row >= g.h as isize {
            continue;
        }
        let idx = row as usize * g.w + col as usize;
        let z = 1.0 / iz;
        if z < g.z[idx] {
            g.z[idx] = z;
            g.frag[idx] = Frag::Wire;
        }
    }
}
