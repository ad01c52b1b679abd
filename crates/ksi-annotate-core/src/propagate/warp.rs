//! Map -> mask: warps an instance's mask by its 2-D affine map (inverse mapping every pixel of
//! the warped bounding box, nearest neighbour) and builds the propagated instance.

use ksi_core::annotation::{Review, Source};
use ksi_core::{Instance, Mask};
use ksi_geom::affine2d::{Affine2, apply, invert};

use super::{InstanceOutcome, InstanceReport, Motion};

/// Warps `mask` by `m` (frame t -> frame t+1) into a `width` x `height` mask, inverse mapping
/// every pixel of the warped bounding box, nearest neighbour.
pub(crate) fn warp_mask(mask: &Mask, m: &Affine2, width: u32, height: u32) -> Option<Mask> {
    let inv = invert(m)?;
    let [bx, by, bw, bh] = mask.bbox()?;
    // bbox is in the continuous convention; in the keypoint convention the pixel centres span
    // [bx, bx + bw - 1]; the extent of the pixels is half a pixel more on each side.
    let (x0, y0, x1, y1) = (bx - 0.5, by - 0.5, bx + bw - 0.5, by + bh - 0.5);
    let corners = [[x0, y0], [x1, y0], [x0, y1], [x1, y1]].map(|p| apply(m, p));
    let minx = corners.iter().map(|p| p[0]).fold(f64::INFINITY, f64::min).floor().max(0.0);
    let miny = corners.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min).floor().max(0.0);
    let maxx = corners.iter().map(|p| p[0]).fold(f64::NEG_INFINITY, f64::max).ceil().min(width as f64 - 1.0);
    let maxy = corners.iter().map(|p| p[1]).fold(f64::NEG_INFINITY, f64::max).ceil().min(height as f64 - 1.0);
    let mut out = Mask::new(width, height);
    if !(minx <= maxx && miny <= maxy) {
        return Some(out);
    }
    for r in miny as i64..=maxy as i64 {
        for c in minx as i64..=maxx as i64 {
            let p = apply(&inv, [c as f64, r as f64]);
            if mask.get(p[0].round() as i64, p[1].round() as i64) {
                out.set(c, r, true);
            }
        }
    }
    Some(out)
}

/// Warps the mask by `m` and builds the propagated instance.
pub(crate) fn finish(
    inst: &Instance,
    mask: &Mask,
    m: &Affine2,
    motion: Motion,
    width: u32,
    height: u32,
    mut rep: InstanceReport,
) -> (InstanceReport, Option<(Instance, Affine2)>) {
    let warped = warp_mask(mask, m, width, height).unwrap_or_else(|| Mask::new(width, height));
    if warped.area() == 0 {
        rep.outcome = InstanceOutcome::LeftImage;
        return (rep, None);
    }
    rep.outcome = InstanceOutcome::Propagated(motion);
    let mut out = Instance::from_mask(inst.id, inst.class, inst.track_id, Source::Propagated, &warped);
    out.review = Review::Pending;
    out.z_order = inst.z_order;
    (rep, Some((out, *m)))
}
