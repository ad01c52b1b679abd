//! One propagation step's map estimate: SIFT matches on (or around) each instance's mask ->
//! affine, similarity or translation (RANSAC in [`ksi_geom::affine2d`]), optionally refined
//! photometrically; and the single-pair entry points [`propagate`], [`propagate_frames`],
//! [`propagate_features`]. Takes frame t's annotations and both frames' features (and images);
//! gives frame t+1's annotations, the report and each instance's map.

use image::{GrayImage, RgbImage};
use ksi_core::annotation::ImageStatus;
use ksi_core::{ImageAnnotations, Instance, Mask};
use ksi_features::Features;
use ksi_geom::affine2d::{Affine2, IDENTITY, ransac_affine, ransac_similarity, singular_values};
use ksi_match::match_features;
use rayon::prelude::*;

use super::refine::refine;
use super::warp::finish;
use super::{InstanceOutcome, InstanceReport, Motion, PropagateOptions, PropagateReport, gray};
use crate::error::{EditError, Result};

/// Propagates `ann_a` (annotations of `img_a`) to `img_b`. The returned annotations have the size
/// of `img_b`, status `Todo` and the same `image` name as `ann_a` (callers set the right one).
pub fn propagate(
    img_a: &RgbImage,
    ann_a: &ImageAnnotations,
    img_b: &RgbImage,
    opts: &PropagateOptions,
) -> Result<(ImageAnnotations, PropagateReport)> {
    if img_a.width() != ann_a.width || img_a.height() != ann_a.height {
        return Err(EditError::Invalid(format!(
            "annotations are {}x{} but the source image is {}x{}",
            ann_a.width,
            ann_a.height,
            img_a.width(),
            img_a.height()
        )));
    }
    let (ga, gb) = (gray(img_a), gray(img_b));
    let (fa, fb) = rayon::join(|| gray_features(&ga, opts), || gray_features(&gb, opts));
    propagate_frames(&fa?, &ga, ann_a, &fb?, &gb, opts)
}

/// SIFT of a grey frame through the suite's one extractor (`ksi-extract`, no KSI: propagation
/// matches plain descriptors), with the propagation's SIFT options.
pub(crate) fn gray_features(g: &GrayImage, opts: &PropagateOptions) -> Result<Features> {
    let err = |e: ksi_extract::ExtractError| EditError::Invalid(format!("SIFT: {e}"));
    let eo = ksi_extract::ExtractOptions {
        sift: opts.sift,
        ..ksi_extract::ExtractOptions::new(ksi_extract::FeatureKind::Sift, opts.sift.max_keypoints)
    }
    .with_ksi(false);
    let f = ksi_extract::Extractor::new(eo).map_err(err)?.local_gray(g, "frame").map_err(err)?;
    let dim = f.raw.dim();
    let descriptors = f.raw.as_f32().map(<[f32]>::to_vec).ok_or_else(|| EditError::Invalid("SIFT: descriptors are not float".into()))?;
    Ok(Features { keypoints: f.keypoints, descriptors, dim })
}

/// [`propagate`] on precomputed features, with the grayscale images for the photometric
/// refinement (frame t+1 has the size of `gray_b`).
pub fn propagate_frames(
    fa: &Features,
    gray_a: &GrayImage,
    ann_a: &ImageAnnotations,
    fb: &Features,
    gray_b: &GrayImage,
    opts: &PropagateOptions,
) -> Result<(ImageAnnotations, PropagateReport)> {
    check_source_size(gray_a, ann_a)?;
    propagate_maps(fa, ann_a, fb, gray_b.width(), gray_b.height(), Some((gray_a, gray_b)), opts).map(|(a, r, _)| (a, r))
}

/// The source image must have the annotations' size.
pub(crate) fn check_source_size(gray_a: &GrayImage, ann_a: &ImageAnnotations) -> Result<()> {
    if gray_a.dimensions() != (ann_a.width, ann_a.height) {
        return Err(EditError::Invalid(format!(
            "annotations are {}x{} but the source image is {}x{}",
            ann_a.width,
            ann_a.height,
            gray_a.width(),
            gray_a.height()
        )));
    }
    Ok(())
}

fn median(mut v: Vec<f64>) -> f64 {
    ksi_core::stats::median(&mut v).unwrap_or(0.0)
}

/// Indices of the matches whose frame-t keypoint lies within `radius` of a mask pixel centre.
pub(crate) fn matches_on_mask(mask: &Mask, fa: &Features, pairs: &[(u32, u32)], radius: f32) -> Vec<usize> {
    let r = radius.max(0.0);
    let ri = r.ceil() as i64;
    let r2 = r * r;
    pairs
        .iter()
        .enumerate()
        .filter(|(_, (qa, _))| {
            let k = fa.keypoints[*qa as usize];
            let (cx, cy) = (k.x.round() as i64, k.y.round() as i64);
            for dr in -ri..=ri {
                for dc in -ri..=ri {
                    let (c, rr) = (cx + dc, cy + dr);
                    let (dx, dy) = (c as f32 - k.x, rr as f32 - k.y);
                    if dx * dx + dy * dy <= r2 && mask.get(c, rr) {
                        return true;
                    }
                }
            }
            false
        })
        .map(|(i, _)| i)
        .collect()
}

/// [`propagate`] on precomputed features only (frame t+1 is `width` x `height`): no photometric
/// refinement, and instances without matches nearby are dropped.
pub fn propagate_features(
    fa: &Features,
    ann_a: &ImageAnnotations,
    fb: &Features,
    width: u32,
    height: u32,
    opts: &PropagateOptions,
) -> Result<(ImageAnnotations, PropagateReport)> {
    propagate_maps(fa, ann_a, fb, width, height, None, opts).map(|(a, r, _)| (a, r))
}

pub(crate) type GrayPair<'a> = Option<(&'a GrayImage, &'a GrayImage)>;

/// Propagation of `ann_a` onto frame B, with the map of every propagated instance (same order
/// as the output's instances).
pub(crate) fn propagate_maps(
    fa: &Features,
    ann_a: &ImageAnnotations,
    fb: &Features,
    width: u32,
    height: u32,
    images: GrayPair<'_>,
    opts: &PropagateOptions,
) -> Result<(ImageAnnotations, PropagateReport, Vec<Affine2>)> {
    let mut report = PropagateReport { keypoints: (fa.len(), fb.len()), ..Default::default() };
    let mut out = ImageAnnotations::new(ann_a.image.clone(), width, height);
    out.status = ImageStatus::Todo;
    let pairs = if fa.is_empty() || fb.is_empty() {
        Vec::new()
    } else {
        match_features(fa, fb, &opts.matching).map_err(|e| EditError::Invalid(format!("matching: {e}")))?.pairs
    };
    report.matches = pairs.len();
    let results: Vec<(InstanceReport, Option<(Instance, Affine2)>)> = ann_a
        .instances
        .par_iter()
        .enumerate()
        .map(|(idx, inst)| propagate_instance(inst, idx, ann_a, fa, fb, &pairs, width, height, images, opts))
        .collect();
    let mut maps = Vec::new();
    for (r, inst) in results {
        match r.outcome {
            InstanceOutcome::Propagated(Motion::Affine) => report.affine += 1,
            InstanceOutcome::Propagated(Motion::Translation) => report.translation += 1,
            InstanceOutcome::Propagated(Motion::Similarity) => report.similarity += 1,
            InstanceOutcome::TooFewMatches | InstanceOutcome::BadSource => report.dropped_few_matches += 1,
            InstanceOutcome::LeftImage => report.dropped_left_image += 1,
        }
        report.context += usize::from(r.context && inst.is_some());
        report.refined += usize::from(r.refined && inst.is_some());
        if let Some((i, m)) = inst {
            out.instances.push(i);
            maps.push(m);
        }
        report.instances.push(r);
    }
    report.propagated = out.instances.len();
    Ok((out, report, maps))
}

#[allow(clippy::too_many_arguments)]
pub(crate) fn propagate_instance(
    inst: &Instance,
    idx: usize,
    ann_a: &ImageAnnotations,
    fa: &Features,
    fb: &Features,
    pairs: &[(u32, u32)],
    width: u32,
    height: u32,
    images: GrayPair<'_>,
    opts: &PropagateOptions,
) -> (InstanceReport, Option<(Instance, Affine2)>) {
    let mut rep = InstanceReport {
        id: inst.id,
        track_id: inst.track_id,
        matches: 0,
        inliers: 0,
        outcome: InstanceOutcome::BadSource,
        context: false,
        refined: false,
    };
    let refine_with = images.filter(|_| opts.refine);
    let Ok(mask) = inst.mask(ann_a.width, ann_a.height) else {
        return (rep, None);
    };
    if mask.area() == 0 {
        return (rep, None);
    }
    let mut on = matches_on_mask(&mask, fa, pairs, opts.mask_radius);
    rep.matches = on.len();
    if on.len() < opts.min_matches.max(1)
        && opts.context_px > 0.0
        && let Some(ctx) = context_matches(&mask, fa, pairs, opts)
    {
        rep.context = true;
        on = ctx;
    }
    if on.len() < opts.min_matches.max(1) {
        // No matches anywhere near: only the images can place it (from where it was).
        let refined = refine_with.and_then(|(ga, gb)| refine(&mask, ga, gb, &IDENTITY, opts));
        let Some(m) = refined else {
            rep.outcome = InstanceOutcome::TooFewMatches;
            return (rep, None);
        };
        rep.refined = true;
        return finish(inst, &mask, &m, Motion::Translation, width, height, rep);
    }
    let src: Vec<[f64; 2]> = on
        .iter()
        .map(|&i| {
            let k = fa.keypoints[pairs[i].0 as usize];
            [k.x as f64, k.y as f64]
        })
        .collect();
    let dst: Vec<[f64; 2]> = on
        .iter()
        .map(|&i| {
            let k = fb.keypoints[pairs[i].1 as usize];
            [k.x as f64, k.y as f64]
        })
        .collect();
    let seed = opts.seed ^ (idx as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ inst.track_id.unwrap_or(inst.id as u64);
    // Around the instance (not on it), only the local translation is trusted: an affine fitted
    // on its surroundings extrapolates badly onto a small object at another depth.
    let context_only = rep.context && opts.context_nearest > 0;
    let affine = ransac_affine(&src, &dst, &opts.ransac(), seed).filter(|_| !context_only).filter(|(m, inl)| {
        let (s1, s2) = singular_values(m);
        inl.len() >= opts.min_inliers && s1 <= opts.max_scale && s2 >= 1.0 / opts.max_scale
    });
    let similarity = if affine.is_none() && opts.similarity_fallback && !context_only {
        ransac_similarity(&src, &dst, &opts.ransac(), seed).filter(|(m, inl)| {
            let (s1, _) = singular_values(m);
            inl.len() >= 3 && s1 <= opts.max_scale && s1 >= 1.0 / opts.max_scale
        })
    } else {
        None
    };
    let (m, motion) = match (affine, similarity) {
        (Some((m, inl)), _) => {
            rep.inliers = inl.len();
            (m, Motion::Affine)
        }
        (None, Some((m, inl))) => {
            rep.inliers = inl.len();
            (m, Motion::Similarity)
        }
        (None, None) => {
            let tx = median(src.iter().zip(&dst).map(|(p, q)| q[0] - p[0]).collect());
            let ty = median(src.iter().zip(&dst).map(|(p, q)| q[1] - p[1]).collect());
            ([1.0, 0.0, tx, 0.0, 1.0, ty], Motion::Translation)
        }
    };
    let m = match refine_with.and_then(|(ga, gb)| refine(&mask, ga, gb, &m, opts)) {
        Some(r) => {
            rep.refined = true;
            r
        }
        None => m,
    };
    finish(inst, &mask, &m, motion, width, height, rep)
}

/// The matches around an instance with too few on its mask: those whose frame-t keypoint lies in
/// its box grown by [`PropagateOptions::context_px`] (x4 per round) once the window holds
/// enough, nearest first when [`PropagateOptions::context_nearest`] is set.
fn context_matches(mask: &Mask, fa: &Features, pairs: &[(u32, u32)], opts: &PropagateOptions) -> Option<Vec<usize>> {
    let [bx, by, bw, bh] = mask.bbox()?;
    // Grow the window (context_px, x4, x16, ...) until it holds enough matches.
    let mut g = opts.context_px as f64;
    for _ in 0..opts.context_rounds.max(1) {
        let (x0, y0, x1, y1) = (bx - 0.5 - g, by - 0.5 - g, bx + bw - 0.5 + g, by + bh - 0.5 + g);
        let mut on: Vec<usize> = (0..pairs.len())
            .filter(|&i| {
                let k = fa.keypoints[pairs[i].0 as usize];
                (x0..=x1).contains(&(k.x as f64)) && (y0..=y1).contains(&(k.y as f64))
            })
            .collect();
        if on.len() >= opts.min_context_matches.max(opts.min_matches).max(1) {
            if opts.context_nearest > 0 {
                // The nearest matches (distance of the frame-t keypoint to the box).
                let dist = |i: usize| {
                    let k = fa.keypoints[pairs[i].0 as usize];
                    let dx = (bx - 0.5 - k.x as f64).max(k.x as f64 - (bx + bw - 0.5)).max(0.0);
                    let dy = (by - 0.5 - k.y as f64).max(k.y as f64 - (by + bh - 0.5)).max(0.0);
                    dx * dx + dy * dy
                };
                on.sort_by(|&a, &b| dist(a).total_cmp(&dist(b)).then(a.cmp(&b)));
                on.truncate(opts.context_nearest.max(opts.min_matches));
            }
            return Some(on);
        }
        g *= 4.0;
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::propagate::testutil::{ellipse_trunk, shifted, textured};
    use ksi_core::Class;
    use ksi_core::annotation::{Review, Source};

    #[test]
    fn shifted_image_propagates_mask() {
        let (w, h) = (200u32, 160u32);
        let a = textured(w, h, 0);
        let b = textured(w, h, 7);
        let (m, ann) = ellipse_trunk(w, h, 95);
        let (out, rep) = propagate(&a, &ann, &b, &PropagateOptions::default()).expect("propagate");
        assert_eq!(rep.propagated, 1, "{rep:?}");
        let truth = shifted(&m, 7);
        let got = &out.instances[0];
        assert_eq!(got.track_id, Some(9));
        assert_eq!(got.class, Class::Trunk);
        assert_eq!(got.source, Source::Propagated);
        assert_eq!(got.review, Review::Pending);
        let iou = got.mask(w, h).expect("mask").iou(&truth).expect("iou");
        assert!(iou > 0.95, "IoU {iou}, {rep:?}");
    }

    #[test]
    fn small_instance_between_matches_follows_the_image() {
        let (w, h) = (200u32, 160u32);
        let a = textured(w, h, 0);
        let b = textured(w, h, 6);
        // A 3x10 sliver: too thin for keypoints on it, carried by the context and refined.
        let mut m = Mask::new(w, h);
        for r in 60..70 {
            for c in 120..123 {
                m.set(c, r, true);
            }
        }
        let mut ann = ImageAnnotations::new("a.png", w, h);
        ann.instances.push(Instance::from_mask(1, Class::Pole, Some(3), Source::Synthetic, &m));
        let (out, rep) = propagate(&a, &ann, &b, &PropagateOptions::default()).expect("propagate");
        assert_eq!(rep.propagated, 1, "{rep:?}");
        let mut truth = Mask::new(w, h);
        for r in 60..70 {
            for c in 126..129 {
                truth.set(c, r, true);
            }
        }
        let iou = out.instances[0].mask(w, h).expect("mask").iou(&truth).expect("iou");
        assert!(iou > 0.8, "IoU {iou}, {rep:?}");
        // Without images (features only) the same instance is placed by the context alone.
        let opts = PropagateOptions { refine: false, ..PropagateOptions::default() };
        let (_, plain) = propagate(&a, &ann, &b, &opts).expect("propagate");
        assert_eq!(plain.refined, 0);
    }

    #[test]
    fn instance_without_matches_is_dropped() {
        let (w, h) = (120u32, 100u32);
        let a = RgbImage::from_pixel(w, h, image::Rgb([90, 90, 90]));
        let mut m = Mask::new(w, h);
        m.set(10, 10, true);
        let mut ann = ImageAnnotations::new("a.png", w, h);
        ann.instances.push(Instance::from_mask(1, Class::Pole, Some(1), Source::Manual, &m));
        let (out, rep) = propagate(&a, &ann, &a, &PropagateOptions::default()).expect("propagate");
        assert!(out.instances.is_empty());
        assert_eq!(rep.dropped(), 1);
    }
}
