//! Mask -> polygon conversion: boundary tracing, simplification and YOLO-style ring merging.
//!
//! In: a [`Mask`]. Out: closed rings in the continuous pixel convention of `ksi_core::mask`
//! ((0, 0) is the top-left image corner), outer rings clockwise on screen (positive shoelace area
//! with y down), holes counter-clockwise (negative area).
//!
//! Why hand-written rather than `imageproc::contours::find_contours`: imageproc traces the *centres*
//! of boundary pixels (Suzuki–Abe), so a polygon through its points loses half a pixel all round
//! under both our centre-inside fill rule and pycocotools' rasteriser. A 2 px pipe then fills to
//! 0–1 px and its IoU falls far below 0.9. It would also pull in a second nalgebra (0.32) and rand
//! (0.8), ab_glyph and rand_distr. Here we follow the *cracks* between pixels instead: every vertex
//! is a pixel corner, so the traced rings fill back to exactly the mask (IoU 1) under our rule and
//! under pycocotools' `frPyObjects`, before simplification.
//!
//! Tracing keeps foreground 4-connected: at a corner where two foreground pixels touch only
//! diagonally the walk turns right, so they become separate rings (a shared vertex).

use ksi_core::Mask;

/// A closed ring of `[x, y]` vertices (the first vertex is not repeated at the end).
pub type Ring = Vec<[f64; 2]>;

/// Rings of a mask: outer boundaries and holes.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Rings {
    /// Outer boundaries (positive area), one per 4-connected foreground component.
    pub outers: Vec<Ring>,
    /// Hole boundaries (negative area).
    pub holes: Vec<Ring>,
}

impl Rings {
    /// Total vertex count.
    pub fn vertices(&self) -> usize {
        self.outers.iter().chain(&self.holes).map(|r| r.len()).sum()
    }
    /// All rings, outers first.
    pub fn all(&self) -> impl Iterator<Item = &Ring> {
        self.outers.iter().chain(&self.holes)
    }
}

/// Shoelace area of a ring with y pointing down: positive for clockwise-on-screen rings.
pub fn signed_area(ring: &[[f64; 2]]) -> f64 {
    let n = ring.len();
    let mut s = 0.0;
    for i in 0..n {
        let [x0, y0] = ring[i];
        let [x1, y1] = ring[(i + 1) % n];
        s += x0 * y1 - x1 * y0;
    }
    s / 2.0
}

/// Traces every boundary of `mask` along pixel edges; vertices only at corners (collinear runs
/// are already merged).
pub fn trace(mask: &Mask) -> Rings {
    let Some([bx, by, bw, bh]) = mask.bbox() else {
        return Rings::default();
    };
    let (x0, y0) = (bx as i64, by as i64);
    let (w, h) = (bw as i64, bh as i64);
    let fg = |x: i64, y: i64| -> bool { x >= 0 && y >= 0 && x < w && y < h && mask.get(x + x0, y + y0) };
    // Outgoing edge `d` from vertex (x, y): 0 right, 1 down, 2 left, 3 up; foreground on the right.
    let has = |x: i64, y: i64, d: u8| -> bool {
        match d {
            0 => fg(x, y) && !fg(x, y - 1),
            1 => fg(x - 1, y) && !fg(x, y),
            2 => fg(x - 1, y - 1) && !fg(x - 1, y),
            _ => fg(x, y - 1) && !fg(x - 1, y - 1),
        }
    };
    const STEP: [(i64, i64); 4] = [(1, 0), (0, 1), (-1, 0), (0, -1)];
    let vw = (w + 1) as usize;
    let mut used = vec![0u8; vw * (h + 1) as usize];
    let mut rings = Rings::default();
    for sy in 0..=h {
        for sx in 0..=w {
            for sd in 0..4u8 {
                if used[sy as usize * vw + sx as usize] & (1 << sd) != 0 || !has(sx, sy, sd) {
                    continue;
                }
                let mut ring: Ring = Vec::new();
                let (mut x, mut y, mut d) = (sx, sy, sd);
                loop {
                    used[y as usize * vw + x as usize] |= 1 << d;
                    let (dx, dy) = STEP[d as usize];
                    x += dx;
                    y += dy;
                    // Prefer a right turn, then straight on, then a left turn.
                    let next = [(d + 1) % 4, d, (d + 3) % 4].into_iter().find(|&nd| has(x, y, nd));
                    let Some(nd) = next else { break };
                    if nd != d {
                        ring.push([(x + x0) as f64, (y + y0) as f64]);
                    }
                    d = nd;
                    if (x, y, d) == (sx, sy, sd) {
                        break;
                    }
                }
                if ring.len() >= 3 {
                    if signed_area(&ring) > 0.0 {
                        rings.outers.push(ring);
                    } else {
                        rings.holes.push(ring);
                    }
                }
            }
        }
    }
    rings
}

/// Douglas–Peucker simplification of a closed ring with tolerance `tol` pixels. Rings that would
/// fall below 3 vertices are returned unchanged; `tol <= 0` returns the ring as is.
pub fn simplify_ring(ring: &[[f64; 2]], tol: f64) -> Ring {
    let n = ring.len();
    if tol <= 0.0 || n <= 4 {
        return ring.to_vec();
    }
    // Split the ring at vertex 0 and the vertex farthest from it.
    let far = (1..n).max_by(|&a, &b| dist2(ring[0], ring[a]).total_cmp(&dist2(ring[0], ring[b]))).unwrap_or(n / 2);
    let mut keep = vec![false; n];
    keep[0] = true;
    keep[far] = true;
    let closed: Vec<[f64; 2]> = ring.iter().copied().chain(std::iter::once(ring[0])).collect();
    dp(&closed, 0, far, tol, &mut keep);
    dp(&closed, far, n, tol, &mut keep);
    let out: Ring = (0..n).filter(|&i| keep[i]).map(|i| ring[i]).collect();
    if out.len() < 3 { ring.to_vec() } else { out }
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)
}

fn seg_dist(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let l2 = dx * dx + dy * dy;
    if l2 == 0.0 {
        return dist2(p, a).sqrt();
    }
    let t = (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / l2).clamp(0.0, 1.0);
    dist2(p, [a[0] + t * dx, a[1] + t * dy]).sqrt()
}

/// Iterative Douglas–Peucker over `pts[i..=j]` (indices into the closed point list; index n is
/// vertex 0 again, which `keep` never marks because it has only n slots).
fn dp(pts: &[[f64; 2]], i: usize, j: usize, tol: f64, keep: &mut [bool]) {
    let mut stack = vec![(i, j)];
    while let Some((a, b)) = stack.pop() {
        if b <= a + 1 {
            continue;
        }
        let (mut best, mut bd) = (a, -1.0);
        for k in a + 1..b {
            let d = seg_dist(pts[k], pts[a], pts[b]);
            if d > bd {
                bd = d;
                best = k;
            }
        }
        if bd > tol {
            keep[best] = true;
            stack.push((a, best));
            stack.push((best, b));
        }
    }
}

/// Indices of the closest vertex pair between rings `a` and `b`.
fn nearest_pair(a: &[[f64; 2]], b: &[[f64; 2]]) -> (usize, usize, f64) {
    let mut best = (0, 0, f64::INFINITY);
    for (i, &p) in a.iter().enumerate() {
        for (j, &q) in b.iter().enumerate() {
            let d = dist2(p, q);
            if d < best.2 {
                best = (i, j, d);
            }
        }
    }
    best
}

/// Joins several rings (parts and holes) into ONE ring with zero-width bridges, the way
/// ultralytics' `merge_multi_segment` does: consecutive rings are linked at their nearest vertex
/// pair; the walk goes out along every bridge and comes back along it, so each bridge encloses no
/// area and even-odd (and, because holes run the other way, non-zero) filling of the result equals
/// the union of the parts minus the holes.
///
/// The rings are chained greedily (each next ring is the one nearest the previous), starting with
/// the largest, which keeps the bridges short; ultralytics takes list order, which is one such
/// chain too.
pub fn merge_rings(rings: &[Ring]) -> Ring {
    let rings: Vec<&Ring> = rings.iter().filter(|r| !r.is_empty()).collect();
    match rings.len() {
        0 => return Vec::new(),
        1 => return rings[0].clone(),
        _ => {}
    }
    // Greedy chain order.
    let first = (0..rings.len()).max_by(|&a, &b| signed_area(rings[a]).abs().total_cmp(&signed_area(rings[b]).abs())).unwrap_or(0);
    let mut order = vec![first];
    let mut left: Vec<usize> = (0..rings.len()).filter(|&i| i != first).collect();
    // links[k] = (exit vertex in order[k], entry vertex in order[k+1])
    let mut links: Vec<(usize, usize)> = Vec::new();
    while !left.is_empty() {
        let cur = rings[*order.last().unwrap_or(&first)];
        let (pos, (i, j, _)) = left
            .iter()
            .enumerate()
            .map(|(p, &r)| (p, nearest_pair(cur, rings[r])))
            .min_by(|a, b| a.1.2.total_cmp(&b.1.2))
            .unwrap_or((0, (0, 0, 0.0)));
        links.push((i, j));
        order.push(left.remove(pos));
    }
    let n = order.len();
    let mut out: Ring = Vec::new();
    // Pushes ring r's vertices from `from`, `steps` steps forward (steps + 1 points).
    let walk = |out: &mut Ring, r: &Ring, from: usize, steps: usize| {
        for s in 0..=steps {
            out.push(r[(from + s) % r.len()]);
        }
    };
    // Steps of the outward walk of middle ring k (entry -> exit); a full loop when they coincide,
    // so the way back then has nothing left to walk.
    let out_steps = |k: usize| {
        let m = rings[order[k]].len();
        let s = (links[k].0 + m - links[k - 1].1) % m;
        if s == 0 { m } else { s }
    };
    // Out: the first ring fully from its exit, then each middle ring from entry to exit.
    walk(&mut out, rings[order[0]], links[0].0, rings[order[0]].len());
    for k in 1..n - 1 {
        walk(&mut out, rings[order[k]], links[k - 1].1, out_steps(k));
    }
    // The last ring fully.
    let last = rings[order[n - 1]];
    walk(&mut out, last, links[n - 2].1, last.len());
    // Back: each middle ring from its exit on round to its entry, in reverse order.
    for k in (1..n - 1).rev() {
        let m = rings[order[k]].len();
        walk(&mut out, rings[order[k]], links[k].0, m - out_steps(k));
    }
    // The polygon closes onto out[0] (the first ring's exit vertex), finishing the first bridge.
    let first = out.first().copied();
    if out.len() > 1 && out.last().copied() == first {
        out.pop();
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::mask::{Polygon, rasterize_polygons};

    fn mask_from(rows: &[&str]) -> Mask {
        let h = rows.len() as u32;
        let w = rows[0].len() as u32;
        let data = rows.iter().flat_map(|r| r.bytes().map(|b| (b == b'#') as u8)).collect();
        Mask::from_raw(w, h, data).expect("mask")
    }

    fn fill(rings: &Rings, w: u32, h: u32) -> Mask {
        let mut m = rasterize_polygons(&rings.outers.iter().map(|o| Polygon { outer: o.clone(), holes: vec![] }).collect::<Vec<_>>(), w, h);
        let holes = rasterize_polygons(&rings.holes.iter().map(|o| Polygon { outer: o.clone(), holes: vec![] }).collect::<Vec<_>>(), w, h);
        m.subtract(&holes).expect("size");
        m
    }

    #[test]
    fn traces_parts_holes_and_diagonals_exactly() {
        let m = mask_from(&["..........", ".#####..#.", ".#...#.#..", ".#.#.#....", ".#####.##.", "........#."]);
        let r = trace(&m);
        // a ring whose hole is a U (the centre pixel joins the bottom), two diagonal singles, one L
        assert_eq!(r.holes.len(), 1, "{r:?}");
        assert_eq!(r.outers.len(), 4, "{r:?}");
        assert_eq!(fill(&r, 10, 6), m);
        let merged = merge_rings(&r.all().cloned().collect::<Vec<_>>());
        let mm = Polygon { outer: merged.clone(), holes: vec![] }.rasterize(10, 6);
        assert_eq!(mm, m, "{merged:?}\n{:?}\n{:?}", mm.as_raw(), m.as_raw());
    }

    #[test]
    fn simplify_keeps_shape_within_tolerance() {
        let ring: Ring = (0..100)
            .map(|i| {
                let t = i as f64 / 100.0 * std::f64::consts::TAU;
                [50.0 + 30.0 * t.cos(), 50.0 + 30.0 * t.sin()]
            })
            .collect();
        let s = simplify_ring(&ring, 0.5);
        assert!(s.len() < ring.len() && s.len() >= 8, "{}", s.len());
        assert_eq!(simplify_ring(&ring, 0.0), ring);
    }
}
