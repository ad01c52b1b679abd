//! Hand-written 2-D helpers for the polygon tools: hit-testing vertices and edges of an
//! instance's rings (to drag, insert or delete vertices), point-in-ring and distances. Small
//! enough that a geometry crate would add more than it saves; all in image pixels (continuous
//! convention), tolerances in image pixels too (the GUI converts its screen tolerance with
//! `ImageFromScreen::scale_len`).

use ksi_core::Instance;

/// Which ring of a polygon part.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RingRef {
    /// The outer ring.
    Outer,
    /// Hole `k`.
    Hole(usize),
}

/// A vertex of a polygon instance: part `part` of `polygons`, ring `ring`, vertex `index`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VertexRef {
    /// Index into the instance's `polygons`.
    pub part: usize,
    /// Outer ring or a hole.
    pub ring: RingRef,
    /// Vertex index in the ring.
    pub index: usize,
}

/// Squared distance from `p` to the segment `a`-`b`.
pub fn segment_distance2(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> f64 {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    let (qx, qy) = (a[0] + t * dx - p[0], a[1] + t * dy - p[1]);
    qx * qx + qy * qy
}

/// The point of segment `a`-`b` closest to `p`.
pub fn project_on_segment(p: [f64; 2], a: [f64; 2], b: [f64; 2]) -> [f64; 2] {
    let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
    let len2 = dx * dx + dy * dy;
    let t = if len2 > 0.0 { (((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / len2).clamp(0.0, 1.0) } else { 0.0 };
    [a[0] + t * dx, a[1] + t * dy]
}

/// Even-odd test of `p` against a closed ring.
pub fn point_in_ring(p: [f64; 2], ring: &[[f64; 2]]) -> bool {
    let mut inside = false;
    let n = ring.len();
    for i in 0..n {
        let (a, b) = (ring[i], ring[(i + 1) % n]);
        if (a[1] > p[1]) != (b[1] > p[1]) {
            let x = a[0] + (p[1] - a[1]) * (b[0] - a[0]) / (b[1] - a[1]);
            if p[0] < x {
                inside = !inside;
            }
        }
    }
    inside
}

/// Mean of the vertices (good enough to pick the part a hole belongs to).
pub fn centroid(ring: &[[f64; 2]]) -> [f64; 2] {
    let n = ring.len().max(1) as f64;
    let (sx, sy) = ring.iter().fold((0.0, 0.0), |(x, y), v| (x + v[0], y + v[1]));
    [sx / n, sy / n]
}

/// Every ring of a polygon instance with its reference (outer rings first within each part).
pub fn rings(inst: &Instance) -> impl Iterator<Item = (usize, RingRef, &[[f64; 2]])> {
    inst.polygons.iter().enumerate().flat_map(|(part, p)| {
        std::iter::once((part, RingRef::Outer, p.outer.as_slice()))
            .chain(p.holes.iter().enumerate().map(move |(k, h)| (part, RingRef::Hole(k), h.as_slice())))
    })
}

/// The vertex of `inst` nearest to `p` within `tol`, if any.
pub fn nearest_vertex(inst: &Instance, p: [f64; 2], tol: f64) -> Option<VertexRef> {
    let mut best: Option<(f64, VertexRef)> = None;
    for (part, ring, pts) in rings(inst) {
        for (index, v) in pts.iter().enumerate() {
            let d2 = (v[0] - p[0]).powi(2) + (v[1] - p[1]).powi(2);
            if d2 <= tol * tol && best.is_none_or(|(b, _)| d2 < b) {
                best = Some((d2, VertexRef { part, ring, index }));
            }
        }
    }
    best.map(|(_, v)| v)
}

/// The edge of `inst` nearest to `p` within `tol`: the [`VertexRef`] to insert at (the edge's end
/// index; `len` for the closing edge) and the point of the edge nearest to `p`.
pub fn nearest_edge(inst: &Instance, p: [f64; 2], tol: f64) -> Option<(VertexRef, [f64; 2])> {
    let mut best: Option<(f64, VertexRef, [f64; 2])> = None;
    for (part, ring, pts) in rings(inst) {
        let n = pts.len();
        for i in 0..n {
            let (a, b) = (pts[i], pts[(i + 1) % n]);
            let d2 = segment_distance2(p, a, b);
            if d2 <= tol * tol && best.is_none_or(|(bd, _, _)| d2 < bd) {
                best = Some((d2, VertexRef { part, ring, index: i + 1 }, project_on_segment(p, a, b)));
            }
        }
    }
    best.map(|(_, v, q)| (v, q))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::mask::{Mask, Polygon};
    use ksi_core::{Class, annotation::Source};

    fn inst() -> Instance {
        let mut i = Instance::from_mask(1, Class::Pole, None, Source::Manual, &Mask::new(50, 50));
        i.rle = None;
        i.polygons = vec![Polygon {
            outer: vec![[0.0, 0.0], [20.0, 0.0], [20.0, 20.0], [0.0, 20.0]],
            holes: vec![vec![[5.0, 5.0], [10.0, 5.0], [10.0, 10.0]]],
        }];
        i
    }

    #[test]
    fn distances_and_inside() {
        assert_eq!(segment_distance2([5.0, 3.0], [0.0, 0.0], [10.0, 0.0]), 9.0);
        assert_eq!(segment_distance2([-3.0, 4.0], [0.0, 0.0], [10.0, 0.0]), 25.0, "beyond the end: distance to the end point");
        assert_eq!(segment_distance2([1.0, 1.0], [2.0, 2.0], [2.0, 2.0]), 2.0, "degenerate segment");
        assert_eq!(project_on_segment([5.0, 3.0], [0.0, 0.0], [10.0, 0.0]), [5.0, 0.0]);
        let sq = [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0]];
        assert!(point_in_ring([2.0, 2.0], &sq) && !point_in_ring([5.0, 2.0], &sq) && !point_in_ring([2.0, -0.1], &sq));
        assert_eq!(centroid(&sq), [2.0, 2.0]);
    }

    #[test]
    fn vertex_and_edge_hits() {
        let i = inst();
        assert_eq!(nearest_vertex(&i, [19.0, 1.0], 2.0), Some(VertexRef { part: 0, ring: RingRef::Outer, index: 1 }));
        assert_eq!(nearest_vertex(&i, [9.5, 9.0], 2.0), Some(VertexRef { part: 0, ring: RingRef::Hole(0), index: 2 }));
        assert_eq!(nearest_vertex(&i, [15.0, 10.0], 2.0), None);
        // Closing edge of the outer ring (vertex 3 -> 0): insert at index 4 (append).
        let (v, q) = nearest_edge(&i, [1.0, 12.0], 2.0).expect("edge");
        assert_eq!((v, q), (VertexRef { part: 0, ring: RingRef::Outer, index: 4 }, [0.0, 12.0]));
        let (v, q) = nearest_edge(&i, [7.0, 4.0], 2.0).expect("hole edge");
        assert_eq!((v, q), (VertexRef { part: 0, ring: RingRef::Hole(0), index: 1 }, [7.0, 5.0]));
        assert!(nearest_edge(&i, [15.0, 10.0], 2.0).is_none());
    }
}
