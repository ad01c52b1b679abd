//! Anchored chains ([`PropagateOptions::anchor`]): over several frames each instance keeps its
//! first-frame mask and the composed map from there; each step's map is composed onto it,
//! refined against the first frame and the first-frame mask warped once. Takes the frames one by
//! one; gives each step's annotations.

use std::collections::HashMap;

use image::GrayImage;
use ksi_core::{ImageAnnotations, Instance, Mask};
use ksi_features::Features;
use ksi_geom::affine2d::{Affine2, IDENTITY, compose};
use rayon::prelude::*;

use super::estimate::{check_source_size, propagate_maps};
use super::refine::refine;
use super::warp::warp_mask;
use super::{PropagateOptions, PropagateReport};
use crate::error::Result;

/// A chained propagation ([`PropagateOptions::anchor`]): the first frame's grayscale image, and per
/// instance id its mask there and the composed map from there to the current frame.
pub(crate) struct Chain {
    key_gray: GrayImage,
    key: HashMap<u32, (Mask, Affine2)>,
}

impl Chain {
    pub(crate) fn new(key_gray: GrayImage, start: &ImageAnnotations) -> Self {
        let key = start
            .instances
            .iter()
            .filter_map(|i| i.mask(start.width, start.height).ok().filter(|m| m.area() > 0).map(|m| (i.id, (m, IDENTITY))))
            .collect();
        Self { key_gray, key }
    }

    /// One step from `cur` (on `gray_a`) to `gray_b`, like [`propagate_frames`], then anchored.
    pub(crate) fn step(
        &mut self,
        fa: &Features,
        gray_a: &GrayImage,
        cur: &ImageAnnotations,
        fb: &Features,
        gray_b: &GrayImage,
        opts: &PropagateOptions,
    ) -> Result<(ImageAnnotations, PropagateReport)> {
        check_source_size(gray_a, cur)?;
        let (w, h) = gray_b.dimensions();
        let (mut out, report, maps) = propagate_maps(fa, cur, fb, w, h, Some((gray_a, gray_b)), opts)?;
        if !opts.anchor || self.key_gray.dimensions() != (w, h) {
            self.key.clear();
            return Ok((out, report));
        }
        let key_gray = &self.key_gray;
        let key = &self.key;
        let anchored: Vec<Option<(Affine2, Instance)>> = out
            .instances
            .par_iter()
            .zip(&maps)
            .map(|(inst, m)| {
                let (kmask, prev) = key.get(&inst.id)?;
                let mut mm = compose(m, prev);
                if opts.refine
                    && let Some(r) = refine(kmask, key_gray, gray_b, &mm, opts)
                {
                    mm = r;
                }
                let warped = warp_mask(kmask, &mm, w, h)?;
                if warped.area() == 0 {
                    return None;
                }
                let mut a = Instance::from_mask(inst.id, inst.class, inst.track_id, inst.source, &warped);
                a.review = inst.review;
                a.z_order = inst.z_order;
                Some((mm, a))
            })
            .collect();
        let mut next_key = HashMap::with_capacity(anchored.len());
        for (inst, a) in out.instances.iter_mut().zip(anchored) {
            // Without an anchored result (no first-frame mask, or it warped out of the image)
            // the step's own result stands and the instance is no longer anchored.
            if let Some((mm, a)) = a
                && let Some((kmask, _)) = self.key.remove(&inst.id)
            {
                *inst = a;
                next_key.insert(inst.id, (kmask, mm));
            }
        }
        self.key = next_key;
        Ok((out, report))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::propagate::estimate::gray_features;
    use crate::propagate::gray;
    use crate::propagate::testutil::{ellipse_trunk, shifted, textured};
    use ksi_core::annotation::Source;

    #[test]
    fn anchored_chain_follows_a_moving_mask() {
        let (w, h) = (200u32, 160u32);
        let frames: Vec<GrayImage> = (0..9).map(|k| gray(&textured(w, h, 3 * k))).collect();
        let (m, ann) = ellipse_trunk(w, h, 75);
        let opts = PropagateOptions::default();
        let feats: Vec<Features> = frames.iter().map(|g| gray_features(g, &opts).expect("sift")).collect();
        let mut chain = Chain::new(frames[0].clone(), &ann);
        let mut cur = ann;
        for k in 1..frames.len() {
            let (next, rep) = chain.step(&feats[k - 1], &frames[k - 1], &cur, &feats[k], &frames[k], &opts).expect("step");
            assert_eq!(rep.propagated, 1, "step {k}: {rep:?}");
            cur = next;
        }
        // Eight steps of 3 px: the composed map from the first frame is a 24 px shift.
        let (_, map) = chain.key.get(&1).expect("still anchored");
        assert!((map[2] - 24.0).abs() < 0.75 && map[5].abs() < 0.75, "{map:?}");
        assert!((map[0] - 1.0).abs() < 0.02 && (map[4] - 1.0).abs() < 0.02 && map[1].abs() < 0.02 && map[3].abs() < 0.02, "{map:?}");
        let truth = shifted(&m, 24);
        let got = &cur.instances[0];
        assert_eq!((got.track_id, got.source), (Some(9), Source::Propagated));
        let iou = got.mask(w, h).expect("mask").iou(&truth).expect("iou");
        assert!(iou > 0.95, "IoU after 8 anchored steps {iou}");
    }
}
