//! Photometric refinement of an instance's map: masked normalised cross-correlation between
//! frame t's pixels on the (dilated) mask and frame t+1 sampled bilinearly, searched over scale
//! and translation. Takes the mask, both grayscale frames and the initial map; gives the refined
//! map or `None`.

use image::GrayImage;
use ksi_core::Mask;
use ksi_geom::affine2d::{Affine2, apply};

use super::PropagateOptions;

/// At most this many template pixels per instance (a regular subsample of larger ones).
const REFINE_MAX_POINTS: usize = 1500;

/// Pixel centres of `mask` dilated by `margin` (Chebyshev), subsampled to at most `max_points`.
pub(crate) fn support_points(mask: &Mask, margin: i64, max_points: usize) -> Vec<[i64; 2]> {
    let Some([bx, by, bw, bh]) = mask.bbox() else { return Vec::new() };
    let m = margin.max(0);
    let (c0, r0) = (bx as i64 - m, by as i64 - m);
    let (gw, gh) = (bw as i64 + 2 * m, bh as i64 + 2 * m);
    // Separable dilation on a local grid: rows, then columns.
    let inside = |c: i64, r: i64| mask.get(c0 + c, r0 + r);
    let mut rows = vec![false; (gw * gh) as usize];
    for r in 0..gh {
        for c in 0..gw {
            rows[(r * gw + c) as usize] = (c - m..=c + m).any(|cc| (0..gw).contains(&cc) && inside(cc, r));
        }
    }
    let mut pts = Vec::new();
    for r in 0..gh {
        for c in 0..gw {
            if (r - m..=r + m).any(|rr| (0..gh).contains(&rr) && rows[(rr * gw + c) as usize]) {
                pts.push([c0 + c, r0 + r]);
            }
        }
    }
    if pts.len() > max_points {
        let stride = pts.len().div_ceil(max_points);
        pts = pts.into_iter().step_by(stride).collect();
    }
    pts
}

pub(crate) fn sample_bilinear(img: &GrayImage, x: f64, y: f64) -> Option<f64> {
    let (w, h) = (img.width() as f64, img.height() as f64);
    if !(x >= 0.0 && y >= 0.0 && x <= w - 1.0 && y <= h - 1.0) {
        return None;
    }
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let (xi, yi) = (x0 as u32, y0 as u32);
    let (xj, yj) = ((xi + 1).min(img.width() - 1), (yi + 1).min(img.height() - 1));
    let p = |c: u32, r: u32| img.get_pixel(c, r)[0] as f64;
    let top = p(xi, yi) * (1.0 - fx) + p(xj, yi) * fx;
    let bottom = p(xi, yj) * (1.0 - fx) + p(xj, yj) * fx;
    Some(top * (1.0 - fy) + bottom * fy)
}

/// Photometric refinement of `m0` (see the module docs): the refined map, or `None` when it does
/// not raise the NCC or stays below [`PropagateOptions::refine_min_ncc`].
pub(crate) fn refine(mask: &Mask, ga: &GrayImage, gb: &GrayImage, m0: &Affine2, opts: &PropagateOptions) -> Option<Affine2> {
    let pts = support_points(mask, opts.refine_margin, REFINE_MAX_POINTS);
    if pts.len() < 8 {
        return None;
    }
    let mut tpl = Vec::with_capacity(pts.len());
    let mut q0 = Vec::with_capacity(pts.len());
    for &[c, r] in &pts {
        if c < 0 || r < 0 || c >= ga.width() as i64 || r >= ga.height() as i64 {
            continue;
        }
        tpl.push(ga.get_pixel(c as u32, r as u32)[0] as f64);
        q0.push(apply(m0, [c as f64, r as f64]));
    }
    let n = tpl.len();
    if n < 8 {
        return None;
    }
    let (mut cx, mut cy) = (0.0, 0.0);
    for q in &q0 {
        cx += q[0];
        cy += q[1];
    }
    let (cx, cy) = (cx / n as f64, cy / n as f64);
    // NCC of the template against frame t+1 through q' = c + s (q - c) + t.
    let ncc = |s: f64, tx: f64, ty: f64| -> f64 {
        let (mut st, mut si, mut stt, mut sii, mut sti, mut k) = (0.0, 0.0, 0.0, 0.0, 0.0, 0usize);
        for (q, &t) in q0.iter().zip(&tpl) {
            let (x, y) = (cx + s * (q[0] - cx) + tx, cy + s * (q[1] - cy) + ty);
            if let Some(i) = sample_bilinear(gb, x, y) {
                st += t;
                si += i;
                stt += t * t;
                sii += i * i;
                sti += t * i;
                k += 1;
            }
        }
        if k < 8 || (k as f64) < 0.6 * n as f64 {
            return -1.0;
        }
        let kf = k as f64;
        let vt = stt - st * st / kf;
        let vi = sii - si * si / kf;
        if vt < 1e-6 * kf || vi < 1e-6 * kf {
            return -1.0;
        }
        (sti - st * si / kf) / (vt * vi).sqrt()
    };
    let base = ncc(1.0, 0.0, 0.0);
    let [_, _, bw, bh] = mask.bbox()?;
    let radius = opts.refine_radius.max(0.25 * (bw * bh).sqrt()).min(48.0);
    let step = (radius / 4.0).max(1.0);
    let steps = (radius / step).round() as i64;
    let mut best = (base, 1.0, 0.0, 0.0);
    for s in [0.87, 1.0, 1.15, 1.32] {
        for iy in -steps..=steps {
            for ix in -steps..=steps {
                let (tx, ty) = (ix as f64 * step, iy as f64 * step);
                let v = ncc(s, tx, ty);
                if v > best.0 {
                    best = (v, s, tx, ty);
                }
            }
        }
    }
    let (mut st, mut ss) = (step, 0.07);
    for _ in 0..3 {
        st /= 2.0;
        ss /= 2.0;
        let (_, s0, x0, y0) = best;
        for ds in [-ss, 0.0, ss] {
            for dy in [-st, 0.0, st] {
                for dx in [-st, 0.0, st] {
                    let v = ncc(s0 + ds, x0 + dx, y0 + dy);
                    if v > best.0 {
                        best = (v, s0 + ds, x0 + dx, y0 + dy);
                    }
                }
            }
        }
    }
    let (v, s, tx, ty) = best;
    if v < opts.refine_min_ncc || v <= base + 1e-3 {
        return None;
    }
    // S(q) = s q + (1 - s) c + t, composed after m0.
    Some([s * m0[0], s * m0[1], s * m0[2] + (1.0 - s) * cx + tx, s * m0[3], s * m0[4], s * m0[5] + (1.0 - s) * cy + ty])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::propagate::gray;
    use crate::propagate::testutil::textured;

    #[test]
    fn refinement_recovers_shift_and_scale_without_matches() {
        let (w, h) = (200u32, 160u32);
        let a = gray(&textured(w, h, 0));
        // Frame t+1: the content moved 5 px right and 3 px down, scaled 1.1 about (100, 80).
        let b = GrayImage::from_fn(w, h, |c, r| {
            let x = (c as f64 - 100.0 - 5.0) / 1.1 + 100.0;
            let y = (r as f64 - 80.0 - 3.0) / 1.1 + 80.0;
            image::Luma([sample_bilinear(&a, x, y).map_or(0, |v| v.round() as u8)])
        });
        let mut m = Mask::new(w, h);
        for r in 70..86 {
            for c in 92..104 {
                m.set(c, r, true);
            }
        }
        let id: Affine2 = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let r = refine(&m, &a, &b, &id, &PropagateOptions::default()).expect("refined");
        let truth: Affine2 = [1.1, 0.0, 5.0 - 10.0, 0.0, 1.1, 3.0 - 8.0];
        for p in [[92.0, 70.0], [103.0, 85.0], [97.0, 78.0]] {
            let (got, want) = (apply(&r, p), apply(&truth, p));
            assert!((got[0] - want[0]).abs() < 1.0 && (got[1] - want[1]).abs() < 1.0, "{p:?}: {got:?} vs {want:?} ({r:?})");
        }
        // A flat image has nothing to align: no refinement.
        let flat = GrayImage::from_pixel(w, h, image::Luma([90]));
        assert!(refine(&m, &flat, &flat, &id, &PropagateOptions::default()).is_none());
        // Dilated support: a single pixel with margin 2 is a 5x5 block.
        let mut one = Mask::new(w, h);
        one.set(10, 10, true);
        assert_eq!(support_points(&one, 2, 100).len(), 25);
        assert_eq!(support_points(&m, 0, 50).len(), 48, "192 pixels subsampled by 4");
    }
}
