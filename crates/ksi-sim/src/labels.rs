//! Realistic labels: the exact synthetic masks degraded to the quality of human polygons, so the
//! pipeline can also be measured with imperfect masks (as with real annotations or a segmenter).
//!
//! Takes exact per-image annotations; gives the same instances with each outline traced,
//! simplified (Douglas-Peucker, 1.5 px), its vertices moved by up to `error_px` pixels in x and
//! y, holes dropped (annotators rarely cut them) and the mask refilled from the polygons. Tiny
//! instances that an annotator would skip (under 20 px, or empty after the jitter) are dropped.
//! Deterministic in the seed.

use ksi_core::annotation::ImageAnnotations;
use ksi_core::mask::{Polygon, rasterize_polygons};
use ksi_dataset::contour;

use crate::shade::hash;

/// Outlines are simplified with this tolerance, pixels.
pub const SIMPLIFY_PX: f64 = 1.5;
/// Instances smaller than this (pixels) are not labelled.
pub const MIN_LABEL_AREA: u64 = 20;

/// Degrades exact masks to human-polygon quality (see the module docs).
pub fn humanise(mut ann: ImageAnnotations, error_px: f32, seed: u64) -> ImageAnnotations {
    let (w, h) = (ann.width, ann.height);
    let mut out = Vec::with_capacity(ann.instances.len());
    for mut inst in std::mem::take(&mut ann.instances) {
        let Ok(mask) = inst.mask(w, h) else { continue };
        if mask.area() < MIN_LABEL_AREA {
            continue;
        }
        let rings = contour::trace(&mask);
        let mut polys = Vec::new();
        for (ri, ring) in rings.outers.iter().enumerate() {
            if contour::signed_area(ring).abs() < MIN_LABEL_AREA as f64 {
                continue;
            }
            let simple = contour::simplify_ring(ring, SIMPLIFY_PX);
            let jittered: Vec<[f64; 2]> = simple
                .iter()
                .enumerate()
                .map(|(vi, p)| {
                    let hh = hash(seed ^ inst.track_id.unwrap_or(0).wrapping_mul(0x9E37_79B9) ^ ((ri as u64) << 40) ^ vi as u64);
                    let a = (hh & 0xffff) as f64 / 65535.0 * 2.0 - 1.0;
                    let b = ((hh >> 16) & 0xffff) as f64 / 65535.0 * 2.0 - 1.0;
                    let e = error_px as f64;
                    [(p[0] + a * e).clamp(0.0, w as f64), (p[1] + b * e).clamp(0.0, h as f64)]
                })
                .collect();
            polys.push(Polygon { outer: jittered, holes: Vec::new() });
        }
        if polys.is_empty() {
            continue;
        }
        let filled = rasterize_polygons(&polys, w, h);
        let area = filled.area();
        if area < crate::MIN_INSTANCE_AREA {
            continue;
        }
        inst.area = Some(area);
        inst.bbox = filled.bbox();
        inst.rle = Some(filled.to_rle());
        inst.polygons = polys;
        out.push(inst);
    }
    for (k, inst) in out.iter_mut().enumerate() {
        inst.id = k as u32 + 1;
    }
    ann.instances = out;
    ann
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::Class;

    #[test]
    fn outlines_move_by_at_most_the_error_and_keep_most_of_the_mask() {
        // A 40 x 120 px "trunk" and a 3 px speck.
        let (w, h) = (100u32, 160u32);
        let mut track = vec![0u32; (w * h) as usize];
        for r in 20..140 {
            for c in 30..70 {
                track[(r * w + c) as usize] = 5;
            }
        }
        for c in 90..93 {
            track[(5 * w + c) as usize] = 6;
        }
        let exact = crate::instances_from_raster(&track, w, h, "images/x.png", |_| Some(Class::Trunk));
        assert_eq!(exact.instances.len(), 1, "the 3 px speck is below the sim's own minimum");
        let human = humanise(exact.clone(), 2.0, 9);
        assert_eq!(human.instances.len(), 1);
        let (a, b) = (exact.instances[0].mask(w, h).expect("a"), human.instances[0].mask(w, h).expect("b"));
        let iou = a.iou(&b).expect("iou");
        assert!(iou > 0.9 && iou < 1.0, "IoU {iou}");
        // No pixel farther than the error (plus the simplification tolerance) from the exact mask.
        for r in 0..h as i64 {
            for c in 0..w as i64 {
                if b.get(c, r) {
                    assert!((19 - 4..140 + 4).contains(&r) && (30 - 4..70 + 4).contains(&c), "({c},{r})");
                }
            }
        }
        assert!(!human.instances[0].polygons.is_empty());
        assert_eq!(human.instances[0].area, Some(b.area()));
        assert_eq!(humanise(exact, 2.0, 9), human, "deterministic");
    }
}
