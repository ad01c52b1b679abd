//! Label propagation ("carry labels forward"): instances of frame t are moved to frame t+1.
//!
//! SIFT keypoints on both images are matched (mutual nearest neighbour + ratio test); for every
//! instance the matches whose frame-t keypoint lies on (within [`PropagateOptions::mask_radius`]
//! pixels of) its mask give a 6-dof affine map, fitted with a small RANSAC (3-point minimal solver,
//! fixed seed, least-squares refit on the inliers). With too few inliers the map falls back to a
//! similarity, then a pure translation by the median displacement. An instance with too few
//! matches on its mask uses the matches around it instead (its bounding box grown by
//! [`PropagateOptions::context_px`], x4 per round), which is how small far trunks and poles keep
//! moving with their surroundings.
//!
//! **Photometric refinement** (when the images are given, [`PropagateOptions::refine`]): the map
//! is then refined by maximising the normalised cross-correlation (NCC) between frame t's pixels
//! on the mask (dilated by [`PropagateOptions::refine_margin`]) and frame t+1 sampled bilinearly
//! through the map composed with a search over scale (about the warped centroid) and translation
//! (coarse grid, then three halving rounds). It is what keeps tiny instances (a few hundred pixels,
//! too small for SIFT) on their object; it is kept only where it raises the NCC and reaches
//! [`PropagateOptions::refine_min_ncc`]. Written here by hand: no crate does masked NCC
//! alignment with a scale search (imageproc's template matching is unmasked and translation-only).
//!
//! The mask is warped by inverse mapping every pixel of its warped bounding box (nearest
//! neighbour).
//!
//! Propagated instances keep `id`, `class` and `track_id`, and get `source: Propagated`,
//! `review: Pending`. Coordinates in the fit are in the keypoint convention (pixel centres at
//! integers), so pixel `(c, r)` of a mask sits at `(c, r)`.
//!
//! **Anchoring in chains** ([`PropagateOptions::anchor`], on by default): over several frames
//! ([`propagate_session`], [`propagate_forward`]) every instance keeps its mask in the first frame
//! and the composed map from there (each step's map applied after the previous ones). The step's
//! map, composed, is refined once more against the *first* frame's pixels, and the first frame's
//! mask is warped by the result, instead of warping the previous, already resampled, propagated
//! mask. This is the template-update drift correction of KLT trackers (Matthews, Ishikawa and
//! Baker 2004): a step's error is no longer baked into the next step's template.
//!
//! [`propagate_session`] chains the steps over a session (each step starts from the previous
//! *propagated* result, not from ground truth) and scores every step against the session's own
//! annotations of the target frame where they exist (synthetic GT), matching instances by
//! `track_id`. Nothing is written into the session; [`propagate_session_write`] writes the
//! propagated files into a separate folder.

use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::Path;

use image::{GrayImage, RgbImage};
use ksi_core::annotation::{ImageStatus, Review, Source};
use ksi_core::{ImageAnnotations, Instance, Mask, Session};
use ksi_features::{Features, SiftOptions, sift};
use ksi_match::{MatchOptions, match_features};
use rayon::prelude::*;

use crate::error::{EditError, Result};

/// Options of [`propagate`].
#[derive(Debug, Clone, Copy)]
pub struct PropagateOptions {
    /// SIFT options (default: at most 3000 keypoints).
    pub sift: SiftOptions,
    /// Matching options (default: mutual nearest neighbour, ratio 0.8).
    pub matching: MatchOptions,
    /// A match belongs to an instance if its frame-t keypoint is within this many pixels of a mask
    /// pixel centre.
    pub mask_radius: f32,
    /// RANSAC inlier threshold, pixels (reprojection distance in frame t+1).
    pub inlier_threshold: f64,
    /// RANSAC iterations per instance.
    pub ransac_iterations: usize,
    /// Fewer inliers than this: fall back to the median translation.
    pub min_inliers: usize,
    /// Fewer matches than this: drop the instance.
    pub min_matches: usize,
    /// RANSAC seed (the result is deterministic).
    pub seed: u64,
    /// An affine whose linear part has a singular value outside `[1 / max_scale, max_scale]` is
    /// treated as degenerate (e.g. all matches on a thin, nearly collinear trunk) and replaced by
    /// the median translation.
    pub max_scale: f64,
    /// Opt-in fallback for instances with fewer than [`Self::min_matches`] matches on the mask:
    /// when > 0, use the matches whose frame-t keypoint lies inside the instance's bounding box
    /// grown by this many pixels instead (same fit), before giving up. Default 0 (off: the
    /// instance is dropped).
    pub context_px: f32,
    /// How many windows the context fallback tries: the box grown by `context_px`, then by 4x
    /// and 16x that, ... (the first holding [`Self::min_context_matches`] matches is used).
    pub context_rounds: usize,
    /// Matches the context window needs (at least [`Self::min_matches`]).
    pub min_context_matches: usize,
    /// When > 0, an instance placed by its context moves by the median displacement of the
    /// this-many nearest context matches (a translation, refined photometrically when the images
    /// are given) instead of an affine or similarity fitted on the whole window.
    pub context_nearest: usize,
    /// Opt-in: when the affine fails (too few inliers or degenerate), try a 4-dof similarity
    /// (scale, rotation, translation; 2-point RANSAC, >= 3 inliers) before the translation, which
    /// follows the looming of objects under forward motion. Default true (measured: mean IoU
    /// after 1 frame 0.82 instead of 0.67 with translation only).
    pub similarity_fallback: bool,
    /// Refine each instance's map photometrically (masked NCC over scale and translation) when
    /// the images are available ([`propagate`], [`propagate_frames`], the session functions).
    pub refine: bool,
    /// Translation search radius of the refinement, pixels (grown to a quarter of the instance's
    /// size for large instances, at most 48).
    pub refine_radius: f64,
    /// The template is the mask dilated by this many pixels (its outline carries the contrast).
    pub refine_margin: i64,
    /// A refined map is kept only if its NCC reaches this.
    pub refine_min_ncc: f64,
    /// In chained propagation, warp each instance's first-frame mask by the composed map and
    /// refine that map against the first frame (see the module docs). Default true.
    pub anchor: bool,
}

impl Default for PropagateOptions {
    fn default() -> Self {
        Self {
            sift: SiftOptions { max_keypoints: 3000, ..SiftOptions::default() },
            matching: MatchOptions::default(),
            mask_radius: 2.0,
            inlier_threshold: 3.0,
            ransac_iterations: 300,
            min_inliers: 6,
            min_matches: 3,
            seed: 0x6b73_6970_726f_7031,
            max_scale: 2.0,
            context_px: 16.0,
            context_rounds: 4,
            min_context_matches: 3,
            context_nearest: 8,
            similarity_fallback: true,
            refine: true,
            refine_radius: 6.0,
            refine_margin: 2,
            refine_min_ncc: 0.5,
            anchor: true,
        }
    }
}

/// How one instance's map was obtained.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Motion {
    /// RANSAC affine refitted on its inliers.
    Affine,
    /// Similarity ([`PropagateOptions::similarity_fallback`]).
    Similarity,
    /// Median translation (too few inliers or a degenerate affine).
    Translation,
}

/// What happened to one source instance.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum InstanceOutcome {
    /// Propagated with this motion model.
    Propagated(Motion),
    /// Dropped: fewer than [`PropagateOptions::min_matches`] matches on the mask.
    TooFewMatches,
    /// Dropped: the warped mask is empty or outside the image.
    LeftImage,
    /// Dropped: the source mask could not be decoded or is empty.
    BadSource,
}

/// Per-instance detail of a [`PropagateReport`].
#[derive(Debug, Clone, PartialEq)]
pub struct InstanceReport {
    /// Source instance id.
    pub id: u32,
    /// Source track id.
    pub track_id: Option<u64>,
    /// Matches on the mask.
    pub matches: usize,
    /// RANSAC inliers (0 for translation / dropped).
    pub inliers: usize,
    /// Outcome.
    pub outcome: InstanceOutcome,
    /// The map was fitted on the matches around the instance ([`PropagateOptions::context_px`]).
    pub context: bool,
    /// The map was refined photometrically ([`PropagateOptions::refine`]).
    pub refined: bool,
}

/// Summary of one [`propagate`] call.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PropagateReport {
    /// Keypoints in frame t and t+1.
    pub keypoints: (usize, usize),
    /// Image-wide matches.
    pub matches: usize,
    /// Instances written to frame t+1.
    pub propagated: usize,
    /// Of those, with an affine map.
    pub affine: usize,
    /// Of those, with the translation fallback.
    pub translation: usize,
    /// Of those, with the similarity fallback.
    pub similarity: usize,
    /// Of those, fitted on the matches around the instance ([`PropagateOptions::context_px`]).
    pub context: usize,
    /// Of those, refined photometrically ([`PropagateOptions::refine`]).
    pub refined: usize,
    /// Dropped for too few matches (or an undecodable / empty source mask).
    pub dropped_few_matches: usize,
    /// Dropped because the warped mask is empty or outside the image.
    pub dropped_left_image: usize,
    /// Per source instance, in source order.
    pub instances: Vec<InstanceReport>,
}

impl PropagateReport {
    /// All dropped instances.
    pub fn dropped(&self) -> usize {
        self.dropped_few_matches + self.dropped_left_image
    }
}

/// One step of [`propagate_session`].
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// Step number, 1-based.
    pub step: usize,
    /// Target frame index.
    pub frame: usize,
    /// Instances propagated into the target frame.
    pub propagated: usize,
    /// Instances dropped in this step.
    pub dropped: usize,
    /// Whether the session has annotations (GT) for the target frame.
    pub has_gt: bool,
    /// Mean mask IoU of the propagated instances against the GT instance with the same track id
    /// (an instance without GT counterpart counts 0); `None` without GT or without instances.
    pub mean_iou: Option<f64>,
    /// GT instances in the target frame.
    pub gt_instances: usize,
    /// GT instances without a propagated counterpart (same track id).
    pub gt_missing: usize,
    /// Fraction of GT instances with a propagated counterpart; `None` without GT instances.
    pub recall: Option<f64>,
    /// Fraction of GT instances with a propagated counterpart of IoU >= 0.5.
    pub recall_iou50: Option<f64>,
    /// [`Self::mean_iou`] over the propagated instances whose GT mask has at least
    /// [`LARGE_AREA`] pixels (what a person labels; one-pixel offsets dominate the IoU of the
    /// many tiny far trunks); `None` when there is none.
    pub mean_iou_large: Option<f64>,
    /// Of the GT instances with at least [`LARGE_AREA`] pixels: how many, and the fraction with a
    /// propagated counterpart of IoU >= 0.5.
    pub large: (usize, Option<f64>),
    /// Details of the single propagation.
    pub report: PropagateReport,
}

fn gray(img: &RgbImage) -> GrayImage {
    image::DynamicImage::ImageRgb8(img.clone()).to_luma8()
}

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

fn gray_features(g: &GrayImage, opts: &PropagateOptions) -> Result<Features> {
    sift(g, &opts.sift).map_err(|e| EditError::Invalid(format!("SIFT: {e}")))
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
fn check_source_size(gray_a: &GrayImage, ann_a: &ImageAnnotations) -> Result<()> {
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

/// 2x3 affine map `[a b c; d e f]`: `x' = a x + b y + c`, `y' = d x + e y + f`.
type Affine = [f64; 6];

fn apply(m: &Affine, p: [f64; 2]) -> [f64; 2] {
    [m[0] * p[0] + m[1] * p[1] + m[2], m[3] * p[0] + m[4] * p[1] + m[5]]
}

fn invert(m: &Affine) -> Option<Affine> {
    let det = m[0] * m[4] - m[1] * m[3];
    if det.abs() < 1e-9 || !det.is_finite() {
        return None;
    }
    let (a, b, d, e) = (m[4] / det, -m[1] / det, -m[3] / det, m[0] / det);
    Some([a, b, -(a * m[2] + b * m[5]), d, e, -(d * m[2] + e * m[5])])
}

/// Solves the 3x3 system `m x = r` by Cramer's rule.
fn solve3(m: [[f64; 3]; 3], r: [f64; 3]) -> Option<[f64; 3]> {
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(m);
    let scale = m.iter().flatten().fold(0.0f64, |a, v| a.max(v.abs())).max(1e-12);
    if !d.is_finite() || d.abs() < 1e-10 * scale.powi(3) {
        return None;
    }
    let mut out = [0.0; 3];
    for (k, o) in out.iter_mut().enumerate() {
        let mut mk = m;
        for i in 0..3 {
            mk[i][k] = r[i];
        }
        *o = det(mk) / d;
    }
    Some(out)
}

/// Least-squares affine through `(src, dst)` pairs (>= 3, not collinear). Centred for conditioning.
fn fit_affine(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<Affine> {
    let n = src.len() as f64;
    let (mut cx, mut cy) = (0.0, 0.0);
    for p in src {
        cx += p[0];
        cy += p[1];
    }
    cx /= n;
    cy /= n;
    let mut ata = [[0.0; 3]; 3];
    let (mut bx, mut by) = ([0.0; 3], [0.0; 3]);
    for (p, q) in src.iter().zip(dst) {
        let row = [p[0] - cx, p[1] - cy, 1.0];
        for i in 0..3 {
            for j in 0..3 {
                ata[i][j] += row[i] * row[j];
            }
            bx[i] += row[i] * q[0];
            by[i] += row[i] * q[1];
        }
    }
    let x = solve3(ata, bx)?;
    let y = solve3(ata, by)?;
    // Undo the centring: x' = a (x - cx) + b (y - cy) + c.
    Some([x[0], x[1], x[2] - x[0] * cx - x[1] * cy, y[0], y[1], y[2] - y[0] * cx - y[1] * cy])
}

/// Singular values of the 2x2 linear part.
fn singular_values(m: &Affine) -> (f64, f64) {
    let (a, b, c, d) = (m[0], m[1], m[3], m[4]);
    let s1 = a * a + b * b + c * c + d * d;
    let s2 = ((a * a + b * b - c * c - d * d).powi(2) + 4.0 * (a * c + b * d).powi(2)).sqrt();
    (((s1 + s2) / 2.0).max(0.0).sqrt(), ((s1 - s2) / 2.0).max(0.0).sqrt())
}

/// SplitMix64, enough for sampling.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n as u64) as usize
    }
}

fn inliers(m: &Affine, src: &[[f64; 2]], dst: &[[f64; 2]], thr2: f64) -> Vec<usize> {
    (0..src.len())
        .filter(|&i| {
            let p = apply(m, src[i]);
            let (dx, dy) = (p[0] - dst[i][0], p[1] - dst[i][1]);
            dx * dx + dy * dy <= thr2
        })
        .collect()
}

/// RANSAC affine: best model and its inlier indices (after two least-squares refits).
fn ransac_affine(src: &[[f64; 2]], dst: &[[f64; 2]], opts: &PropagateOptions, seed: u64) -> Option<(Affine, Vec<usize>)> {
    let n = src.len();
    if n < 3 {
        return None;
    }
    let thr2 = opts.inlier_threshold * opts.inlier_threshold;
    let mut rng = Rng(seed);
    let mut best: Option<(Affine, Vec<usize>)> = None;
    for _ in 0..opts.ransac_iterations.max(1) {
        let i = rng.below(n);
        let mut j = rng.below(n);
        let mut k = rng.below(n);
        if n > 3 {
            while j == i {
                j = rng.below(n);
            }
            while k == i || k == j {
                k = rng.below(n);
            }
        } else {
            (j, k) = (1, 2);
        }
        let (s, d) = ([src[i], src[j], src[k]], [dst[i], dst[j], dst[k]]);
        // Reject nearly collinear samples (triangle area below 2 px^2).
        let area = ((s[1][0] - s[0][0]) * (s[2][1] - s[0][1]) - (s[2][0] - s[0][0]) * (s[1][1] - s[0][1])).abs() / 2.0;
        if area < 2.0 {
            if n == 3 {
                break;
            }
            continue;
        }
        let Some(m) = fit_affine(&s, &d) else { continue };
        let inl = inliers(&m, src, dst, thr2);
        if best.as_ref().is_none_or(|(_, b)| inl.len() > b.len()) {
            let all = inl.len() == n;
            best = Some((m, inl));
            if all {
                break;
            }
        }
        if n == 3 {
            break;
        }
    }
    let (mut m, mut inl) = best?;
    for _ in 0..2 {
        if inl.len() < 3 {
            break;
        }
        let s: Vec<_> = inl.iter().map(|&i| src[i]).collect();
        let d: Vec<_> = inl.iter().map(|&i| dst[i]).collect();
        let Some(r) = fit_affine(&s, &d) else { break };
        let ri = inliers(&r, src, dst, thr2);
        if ri.len() < inl.len() {
            break;
        }
        (m, inl) = (r, ri);
    }
    Some((m, inl))
}

/// Least-squares similarity `x' = a x - b y + tx, y' = b x + a y + ty` as an affine.
fn fit_similarity(src: &[[f64; 2]], dst: &[[f64; 2]]) -> Option<Affine> {
    let n = src.len() as f64;
    let c = |v: &[[f64; 2]], k: usize| v.iter().map(|p| p[k]).sum::<f64>() / n;
    let (sx, sy, dx, dy) = (c(src, 0), c(src, 1), c(dst, 0), c(dst, 1));
    let (mut num_a, mut num_b, mut den) = (0.0, 0.0, 0.0);
    for (p, q) in src.iter().zip(dst) {
        let (px, py, qx, qy) = (p[0] - sx, p[1] - sy, q[0] - dx, q[1] - dy);
        num_a += px * qx + py * qy;
        num_b += px * qy - py * qx;
        den += px * px + py * py;
    }
    if den < 1e-6 {
        return None;
    }
    let (a, b) = (num_a / den, num_b / den);
    Some([a, -b, dx - a * sx + b * sy, b, a, dy - b * sx - a * sy])
}

/// RANSAC similarity (2-point samples), refitted on the inliers.
fn ransac_similarity(src: &[[f64; 2]], dst: &[[f64; 2]], opts: &PropagateOptions, seed: u64) -> Option<(Affine, Vec<usize>)> {
    let n = src.len();
    if n < 2 {
        return None;
    }
    let thr2 = opts.inlier_threshold * opts.inlier_threshold;
    let mut rng = Rng(seed ^ 0x5151);
    let mut best: Option<(Affine, Vec<usize>)> = None;
    let iters = if n <= 8 { n * (n - 1) / 2 } else { opts.ransac_iterations.max(1) };
    let mut pairs_seen = 0;
    'outer: for i in 0..n {
        for j in i + 1..n {
            if pairs_seen >= iters {
                break 'outer;
            }
            pairs_seen += 1;
            let (i, j) = if n <= 8 {
                (i, j)
            } else {
                let a = rng.below(n);
                let mut b = rng.below(n);
                while b == a {
                    b = rng.below(n);
                }
                (a, b)
            };
            let Some(m) = fit_similarity(&[src[i], src[j]], &[dst[i], dst[j]]) else { continue };
            let inl = inliers(&m, src, dst, thr2);
            if best.as_ref().is_none_or(|(_, b)| inl.len() > b.len()) {
                best = Some((m, inl));
            }
        }
    }
    let (m, inl) = best?;
    let s: Vec<_> = inl.iter().map(|&i| src[i]).collect();
    let d: Vec<_> = inl.iter().map(|&i| dst[i]).collect();
    Some((fit_similarity(&s, &d).unwrap_or(m), inl))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { (v[n / 2 - 1] + v[n / 2]) / 2.0 }
}

/// Warps `mask` by `m` (frame t -> frame t+1) into a `width` x `height` mask, inverse mapping
/// every pixel of the warped bounding box, nearest neighbour.
fn warp_mask(mask: &Mask, m: &Affine, width: u32, height: u32) -> Option<Mask> {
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

/// Indices of the matches whose frame-t keypoint lies within `radius` of a mask pixel centre.
fn matches_on_mask(mask: &Mask, fa: &Features, pairs: &[(u32, u32)], radius: f32) -> Vec<usize> {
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

type GrayPair<'a> = Option<(&'a GrayImage, &'a GrayImage)>;

/// Propagation of `ann_a` onto frame B, with the map of every propagated instance (same order
/// as the output's instances).
fn propagate_maps(
    fa: &Features,
    ann_a: &ImageAnnotations,
    fb: &Features,
    width: u32,
    height: u32,
    images: GrayPair<'_>,
    opts: &PropagateOptions,
) -> Result<(ImageAnnotations, PropagateReport, Vec<Affine>)> {
    let mut report = PropagateReport { keypoints: (fa.len(), fb.len()), ..Default::default() };
    let mut out = ImageAnnotations::new(ann_a.image.clone(), width, height);
    out.status = ImageStatus::Todo;
    let pairs = if fa.is_empty() || fb.is_empty() {
        Vec::new()
    } else {
        match_features(fa, fb, &opts.matching).map_err(|e| EditError::Invalid(format!("matching: {e}")))?.pairs
    };
    report.matches = pairs.len();
    let results: Vec<(InstanceReport, Option<(Instance, Affine)>)> = ann_a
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
fn propagate_instance(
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
) -> (InstanceReport, Option<(Instance, Affine)>) {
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
        && let Some([bx, by, bw, bh]) = mask.bbox()
    {
        // Grow the window (context_px, x4, x16, ...) until it holds enough matches.
        let mut g = opts.context_px as f64;
        for _ in 0..opts.context_rounds.max(1) {
            let (x0, y0, x1, y1) = (bx - 0.5 - g, by - 0.5 - g, bx + bw - 0.5 + g, by + bh - 0.5 + g);
            let ctx: Vec<usize> = (0..pairs.len())
                .filter(|&i| {
                    let k = fa.keypoints[pairs[i].0 as usize];
                    (x0..=x1).contains(&(k.x as f64)) && (y0..=y1).contains(&(k.y as f64))
                })
                .collect();
            if ctx.len() >= opts.min_context_matches.max(opts.min_matches).max(1) {
                rep.context = true;
                on = ctx;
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
                break;
            }
            g *= 4.0;
        }
    }
    if on.len() < opts.min_matches.max(1) {
        // No matches anywhere near: only the images can place it (from where it was).
        let refined = refine_with.and_then(|(ga, gb)| refine(&mask, ga, gb, &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0], opts));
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
    let affine = ransac_affine(&src, &dst, opts, seed).filter(|_| !context_only).filter(|(m, inl)| {
        let (s1, s2) = singular_values(m);
        inl.len() >= opts.min_inliers && s1 <= opts.max_scale && s2 >= 1.0 / opts.max_scale
    });
    let similarity = if affine.is_none() && opts.similarity_fallback && !context_only {
        ransac_similarity(&src, &dst, opts, seed).filter(|(m, inl)| {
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

/// Warps the mask by `m` and builds the propagated instance.
fn finish(
    inst: &Instance,
    mask: &Mask,
    m: &Affine,
    motion: Motion,
    width: u32,
    height: u32,
    mut rep: InstanceReport,
) -> (InstanceReport, Option<(Instance, Affine)>) {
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

/// `a` after `b`: `x -> a(b(x))`.
fn compose(a: &Affine, b: &Affine) -> Affine {
    [
        a[0] * b[0] + a[1] * b[3],
        a[0] * b[1] + a[1] * b[4],
        a[0] * b[2] + a[1] * b[5] + a[2],
        a[3] * b[0] + a[4] * b[3],
        a[3] * b[1] + a[4] * b[4],
        a[3] * b[2] + a[4] * b[5] + a[5],
    ]
}

const IDENTITY: Affine = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];

/// A chained propagation ([`PropagateOptions::anchor`]): the first frame's grayscale image, and per
/// instance id its mask there and the composed map from there to the current frame.
struct Chain {
    key_gray: GrayImage,
    key: HashMap<u32, (Mask, Affine)>,
}

impl Chain {
    fn new(key_gray: GrayImage, start: &ImageAnnotations) -> Self {
        let key = start
            .instances
            .iter()
            .filter_map(|i| i.mask(start.width, start.height).ok().filter(|m| m.area() > 0).map(|m| (i.id, (m, IDENTITY))))
            .collect();
        Self { key_gray, key }
    }

    /// One step from `cur` (on `gray_a`) to `gray_b`, like [`propagate_frames`], then anchored.
    fn step(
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
        let anchored: Vec<Option<(Affine, Instance)>> = out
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

/// At most this many template pixels per instance (a regular subsample of larger ones).
const REFINE_MAX_POINTS: usize = 1500;

/// Pixel centres of `mask` dilated by `margin` (Chebyshev), subsampled to at most `max_points`.
fn support_points(mask: &Mask, margin: i64, max_points: usize) -> Vec<[i64; 2]> {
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

fn sample_bilinear(img: &GrayImage, x: f64, y: f64) -> Option<f64> {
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
fn refine(mask: &Mask, ga: &GrayImage, gb: &GrayImage, m0: &Affine, opts: &PropagateOptions) -> Option<Affine> {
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

/// Scores `pred` against `gt` by track id: (mean IoU, GT missing, recall, recall at IoU 0.5).
/// (mean IoU, GT missing, recall, recall at IoU 0.5).
type Score = (Option<f64>, usize, Option<f64>, Option<f64>, Option<f64>, (usize, Option<f64>));

/// GT masks of at least this many pixels count as "large" in [`StepReport::mean_iou_large`].
pub const LARGE_AREA: u64 = 400;

fn score(pred: &ImageAnnotations, gt: &ImageAnnotations) -> Result<Score> {
    let (w, h) = (gt.width, gt.height);
    let mut by_track: HashMap<u64, &Instance> = HashMap::new();
    for g in &gt.instances {
        if let Some(t) = g.track_id {
            by_track.insert(t, g);
        }
    }
    let mut ious = Vec::with_capacity(pred.instances.len());
    let mut large_ious = Vec::new();
    let mut best_for_gt: HashMap<u64, f64> = HashMap::new();
    for p in &pred.instances {
        let iou = match p.track_id.and_then(|t| by_track.get(&t).map(|g| (t, g))) {
            Some((t, g)) => {
                let gm = g.mask(w, h)?;
                let v = p.mask(w, h)?.iou(&gm)?;
                if gm.area() >= LARGE_AREA {
                    large_ious.push(v);
                }
                let e = best_for_gt.entry(t).or_insert(0.0);
                *e = e.max(v);
                v
            }
            None => 0.0,
        };
        ious.push(iou);
    }
    let mean = (!ious.is_empty()).then(|| ious.iter().sum::<f64>() / ious.len() as f64);
    let n_gt = gt.instances.len();
    let found = gt.instances.iter().filter(|g| g.track_id.is_some_and(|t| best_for_gt.contains_key(&t))).count();
    let found50 = gt.instances.iter().filter(|g| g.track_id.and_then(|t| best_for_gt.get(&t)).is_some_and(|&v| v >= 0.5)).count();
    let recall = (n_gt > 0).then(|| found as f64 / n_gt as f64);
    let recall50 = (n_gt > 0).then(|| found50 as f64 / n_gt as f64);
    let mean_large = (!large_ious.is_empty()).then(|| large_ious.iter().sum::<f64>() / large_ious.len() as f64);
    let mut n_large = 0;
    let mut found_large = 0;
    for g in &gt.instances {
        if g.mask(w, h)?.area() >= LARGE_AREA {
            n_large += 1;
            found_large += usize::from(g.track_id.and_then(|t| best_for_gt.get(&t)).is_some_and(|&v| v >= 0.5));
        }
    }
    let recall_large = (n_large > 0).then(|| found_large as f64 / n_large as f64);
    Ok((mean, n_gt - found, recall, recall50, mean_large, (n_large, recall_large)))
}

fn run_session(session: &Session, from: usize, steps: usize, opts: &PropagateOptions) -> Result<Vec<(StepReport, ImageAnnotations)>> {
    let n = session.len();
    if from >= n {
        return Err(EditError::Invalid(format!("frame {from} is out of range (the session has {n} frames)")));
    }
    let Some(start) = session.read_annotations(from)? else {
        return Err(EditError::Invalid(format!("frame {from} has no annotations to propagate")));
    };
    let last = (from + steps).min(n - 1);
    let feats: Vec<Result<(Features, GrayImage)>> = (from..=last)
        .into_par_iter()
        .map(|i| {
            let g = gray(&session.read_image(i)?);
            Ok((gray_features(&g, opts)?, g))
        })
        .collect();
    let feats: Vec<(Features, GrayImage)> = feats.into_iter().collect::<Result<_>>()?;
    let mut chain = Chain::new(feats[0].1.clone(), &start);
    let mut cur = start;
    let mut out = Vec::with_capacity(last - from);
    for (k, frame) in (from + 1..=last).enumerate() {
        let (fa, fb) = (&feats[k], &feats[k + 1]);
        let (mut next, report) = chain.step(&fa.0, &fa.1, &cur, &fb.0, &fb.1, opts)?;
        next.image = session.meta.frames[frame].image.clone();
        let gt = session.read_annotations(frame)?;
        let (mean_iou, gt_missing, recall, recall_iou50, mean_iou_large, large) = match &gt {
            Some(g) => score(&next, g)?,
            None => (None, 0, None, None, None, (0, None)),
        };
        let step = StepReport {
            step: k + 1,
            frame,
            propagated: report.propagated,
            dropped: report.dropped(),
            has_gt: gt.is_some(),
            mean_iou,
            gt_instances: gt.as_ref().map_or(0, |g| g.instances.len()),
            gt_missing,
            recall,
            recall_iou50,
            mean_iou_large,
            large,
            report,
        };
        out.push((step, next.clone()));
        cur = next;
    }
    Ok(out)
}

/// Propagates the annotations of frame `from` over the next `steps` frames (fewer if the session
/// ends), each step from the previous propagated result, and scores each step against the
/// session's annotations of the target frame where present. Writes nothing.
pub fn propagate_session(session: &Session, from: usize, steps: usize, opts: &PropagateOptions) -> Result<Vec<StepReport>> {
    Ok(run_session(session, from, steps, opts)?.into_iter().map(|(s, _)| s).collect())
}

/// [`propagate_session`], also writing each propagated frame's annotations as
/// `<out_dir>/<frame stem>.json`. Refuses to write into the session's own `annotations/` folder.
pub fn propagate_session_write(
    session: &Session,
    from: usize,
    steps: usize,
    out_dir: &Path,
    opts: &PropagateOptions,
) -> Result<Vec<StepReport>> {
    let gt_dir = session.root().join("annotations");
    std::fs::create_dir_all(out_dir).map_err(|e| EditError::Invalid(format!("{}: {e}", out_dir.display())))?;
    if let (Ok(a), Ok(b)) = (std::fs::canonicalize(out_dir), std::fs::canonicalize(&gt_dir))
        && a == b
    {
        return Err(EditError::Invalid(format!("{} is the session's annotation folder; choose a separate folder", out_dir.display())));
    }
    let steps = run_session(session, from, steps, opts)?;
    let mut reports = Vec::with_capacity(steps.len());
    for (s, ann) in steps {
        let path = out_dir.join(format!("{}.json", session.meta.frames[s.frame].stem()));
        ann.check(&path)?;
        ann.write(&path)?;
        reports.push(s);
    }
    Ok(reports)
}

/// One target frame of [`propagate_forward`].
#[derive(Debug, Clone, PartialEq)]
pub struct ForwardStep {
    /// Target frame index.
    pub frame: usize,
    /// Propagated instances added to the frame.
    pub added: usize,
    /// Propagated instances not added because the frame already has their track id.
    pub kept_existing: usize,
    /// Instances lost by the propagation in this step.
    pub dropped: usize,
    /// The frame was rejected and left alone.
    pub skipped_rejected: bool,
}

/// The annotator's propagation: carries `start` (the annotations of frame `from`, e.g. the open
/// document with unsaved edits) over the next `steps` frames, chaining each step from the previous
/// propagated result, and merges the results into the frames' annotation files: existing
/// instances stay untouched, a propagated instance is added (new id, `source: propagated`,
/// review pending) unless the frame already has its track id. Rejected frames are skipped (the
/// chain goes on through them). Files are written atomically; `progress(done, total)` is called
/// after each step.
pub fn propagate_forward(
    session: &Session,
    from: usize,
    start: &ImageAnnotations,
    steps: usize,
    opts: &PropagateOptions,
    mut progress: impl FnMut(usize, usize),
) -> Result<Vec<ForwardStep>> {
    let n = session.len();
    if from >= n {
        return Err(EditError::Invalid(format!("frame {from} is out of range (the session has {n} frames)")));
    }
    let last = (from + steps).min(n - 1);
    let total = last - from;
    let mut prev_gray = gray(&session.read_image(from)?);
    let mut prev_feat = gray_features(&prev_gray, opts)?;
    let mut chain = Chain::new(prev_gray.clone(), start);
    let mut cur = start.clone();
    let mut out = Vec::with_capacity(total);
    for frame in from + 1..=last {
        let g = gray(&session.read_image(frame)?);
        let feat = gray_features(&g, opts)?;
        let (next, report) = chain.step(&prev_feat, &prev_gray, &cur, &feat, &g, opts)?;
        let img = &g;
        let mut target = match crate::autosave::recover(session, frame) {
            Some(a) => a,
            None => ImageAnnotations::new(session.meta.frames[frame].image.clone(), img.width(), img.height()),
        };
        let mut step = ForwardStep { frame, added: 0, kept_existing: 0, dropped: report.dropped(), skipped_rejected: false };
        if target.status == ImageStatus::Rejected {
            step.skipped_rejected = true;
        } else {
            let tracks: std::collections::HashSet<u64> = target.instances.iter().filter_map(|i| i.track_id).collect();
            let mut id = target.instances.iter().map(|i| i.id).max().unwrap_or(0);
            for inst in &next.instances {
                if inst.track_id.is_some_and(|t| tracks.contains(&t)) {
                    step.kept_existing += 1;
                    continue;
                }
                id += 1;
                let mut inst = inst.clone();
                inst.id = id;
                inst.source = Source::Propagated;
                inst.review = Review::Pending;
                inst.locked = false;
                inst.hidden = false;
                target.instances.push(inst);
                step.added += 1;
            }
            if step.added > 0 {
                session.write_annotations(frame, &target)?;
                let _ = std::fs::remove_file(crate::autosave::AutosavePaths::for_frame(session, frame).journal);
            }
        }
        out.push(step);
        progress(frame - from, total);
        prev_feat = feat;
        prev_gray = g;
        cur = next;
    }
    Ok(out)
}

fn fmt_opt(v: Option<f64>) -> String {
    v.map_or_else(|| "-".to_string(), |x| format!("{x:.3}"))
}

/// Formats step reports as a text table.
pub fn format_steps(steps: &[StepReport]) -> String {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "{:>4} {:>6} {:>10} {:>7} {:>8} {:>7} {:>9} {:>10} {:>14} {:>16}",
        "step", "frame", "propagated", "dropped", "mean IoU", "recall", "recall@.5", "GT missing", "IoU (>=400px)", "recall@.5 (>=400)"
    );
    for r in steps {
        let _ = writeln!(
            s,
            "{:>4} {:>6} {:>10} {:>7} {:>8} {:>7} {:>9} {:>10} {:>14} {:>16}",
            r.step,
            r.frame,
            r.propagated,
            r.dropped,
            fmt_opt(r.mean_iou),
            fmt_opt(r.recall),
            fmt_opt(r.recall_iou50),
            if r.has_gt { format!("{}/{}", r.gt_missing, r.gt_instances) } else { "-".into() },
            fmt_opt(r.mean_iou_large),
            r.large.1.map_or_else(|| "-".to_string(), |v| format!("{v:.3} of {}", r.large.0))
        );
    }
    s
}

/// Opens the session at `session`, propagates from frame `from` for `steps` frames with the
/// default options and returns the table (step, propagated, dropped, mean IoU vs GT, recall).
pub fn propagate_cmd(session: &Path, from: usize, steps: usize) -> Result<String> {
    let s = Session::open(session)?;
    let steps = propagate_session(&s, from, steps, &PropagateOptions::default())?;
    Ok(format_steps(&steps))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::Class;

    /// Deterministic textured image with blobs at several scales; `shift` moves the content right.
    fn textured(w: u32, h: u32, shift: i64) -> RgbImage {
        let mut rng = Rng(42);
        let blobs: Vec<(f64, f64, f64, f64)> = (0..260)
            .map(|_| {
                let x = (rng.next() % 1000) as f64 / 1000.0 * w as f64;
                let y = (rng.next() % 1000) as f64 / 1000.0 * h as f64;
                let r = 2.0 + (rng.next() % 100) as f64 / 100.0 * 7.0;
                let v = (rng.next() % 256) as f64;
                (x, y, r, v)
            })
            .collect();
        RgbImage::from_fn(w, h, |c, r| {
            let (x, y) = (c as f64 - shift as f64, r as f64);
            let mut v = 128.0 + 30.0 * ((x * 0.07).sin() * (y * 0.05).cos());
            for &(bx, by, br, bv) in &blobs {
                let d2 = (x - bx).powi(2) + (y - by).powi(2);
                v += (bv - 128.0) * (-d2 / (2.0 * br * br)).exp();
            }
            let g = v.clamp(0.0, 255.0) as u8;
            image::Rgb([g, g, g])
        })
    }

    /// An elliptic trunk mask centred at (`cx`, 80) on a `w` x `h` image, and the annotations
    /// holding it as instance 1 (track 9).
    fn ellipse_trunk(w: u32, h: u32, cx: i64) -> (Mask, ImageAnnotations) {
        let mut m = Mask::new(w, h);
        for r in 40..120 {
            for c in cx - 35..cx + 35 {
                if (c - cx).pow(2) * 4 + (r - 80i64).pow(2) * 3 < 5200 {
                    m.set(c, r, true);
                }
            }
        }
        let mut ann = ImageAnnotations::new("a.png", w, h);
        ann.instances.push(Instance::from_mask(1, Class::Trunk, Some(9), Source::Synthetic, &m));
        (m, ann)
    }

    /// `m` moved `dx` pixels to the right.
    fn shifted(m: &Mask, dx: i64) -> Mask {
        let mut out = Mask::new(m.width(), m.height());
        for r in 0..m.height() as i64 {
            for c in 0..m.width() as i64 {
                out.set(c, r, m.get(c - dx, r));
            }
        }
        out
    }

    #[test]
    fn affine_fit_and_inverse() {
        let m: Affine = [1.1, 0.1, 5.0, -0.05, 0.9, -3.0];
        let src: Vec<[f64; 2]> = (0..20).map(|i| [(i * 7 % 13) as f64 * 5.0, (i * 3 % 11) as f64 * 4.0]).collect();
        let mut dst: Vec<[f64; 2]> = src.iter().map(|p| apply(&m, *p)).collect();
        dst[3] = [500.0, 500.0];
        dst[9] = [-50.0, 10.0];
        let (f, inl) = ransac_affine(&src, &dst, &PropagateOptions::default(), 1).expect("fit");
        assert_eq!(inl.len(), 18);
        for k in 0..6 {
            assert!((f[k] - m[k]).abs() < 1e-6, "{f:?}");
        }
        let inv = invert(&m).expect("inv");
        let p = apply(&inv, apply(&m, [3.0, 4.0]));
        assert!((p[0] - 3.0).abs() < 1e-9 && (p[1] - 4.0).abs() < 1e-9);
    }

    #[test]
    fn composition_applies_the_right_map_first() {
        let a: Affine = [1.1, 0.1, 5.0, -0.05, 0.9, -3.0];
        let b: Affine = [0.8, -0.2, 1.0, 0.3, 1.2, 7.0];
        let p = [3.0, -4.0];
        let (x, y) = (apply(&compose(&a, &b), p), apply(&a, apply(&b, p)));
        assert!((x[0] - y[0]).abs() < 1e-12 && (x[1] - y[1]).abs() < 1e-12, "{x:?} {y:?}");
        assert_eq!(compose(&a, &IDENTITY), a);
    }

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

    #[test]
    fn similarity_fit() {
        let (sc, th) = (1.2f64, 0.1f64);
        let m: Affine = [sc * th.cos(), -sc * th.sin(), 4.0, sc * th.sin(), sc * th.cos(), -2.0];
        let src = vec![[10.0, 10.0], [30.0, 12.0], [15.0, 40.0], [50.0, 50.0]];
        let mut dst: Vec<[f64; 2]> = src.iter().map(|p| apply(&m, *p)).collect();
        dst[3] = [0.0, 0.0];
        let (f, inl) = ransac_similarity(&src, &dst, &PropagateOptions::default(), 3).expect("fit");
        assert_eq!(inl, vec![0, 1, 2]);
        for k in 0..6 {
            assert!((f[k] - m[k]).abs() < 1e-6, "{f:?}");
        }
    }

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
        let id: Affine = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0];
        let r = refine(&m, &a, &b, &id, &PropagateOptions::default()).expect("refined");
        let truth: Affine = [1.1, 0.0, 5.0 - 10.0, 0.0, 1.1, 3.0 - 8.0];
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

    #[test]
    fn synthetic_session_one_step() {
        let dir = tempfile::tempdir().expect("tmp");
        let cfg = ksi_sim::SimConfig {
            months: vec![ksi_sim::Month::March],
            max_frames: 4,
            frame_spacing: 0.5,
            loop_length: 20.0,
            ..ksi_sim::SimConfig::quick()
        };
        ksi_sim::write_world(&cfg, dir.path(), false).expect("sim");
        let root = dir.path().join("march");
        let session = Session::open(&root).expect("open");
        let before = std::fs::read(session.annotation_path(1)).expect("gt");
        let out = dir.path().join("propagated");
        let steps = propagate_session_write(&session, 0, 1, &out, &PropagateOptions::default()).expect("propagate");
        assert_eq!(steps.len(), 1);
        for s in &steps {
            assert!(s.has_gt);
            for v in [s.mean_iou, s.recall, s.recall_iou50].into_iter().flatten() {
                assert!((0.0..=1.0).contains(&v), "{s:?}");
            }
        }
        // Most GT instances are carried (the tiny far ones by their context), and the large ones
        // land on their object (without the context fallback recall was under 0.1).
        let s0 = &steps[0];
        assert!(s0.recall.expect("recall") > 0.7, "recall {:?}", s0.recall);
        assert!(s0.large.0 > 0 && s0.large.1.expect("large recall") >= 0.5, "large {:?}, IoU {:?}", s0.large, s0.mean_iou_large);
        assert!(s0.mean_iou_large.expect("large IoU") > 0.5, "large IoU {:?}", s0.mean_iou_large);
        // GT untouched, propagated file written separately and valid.
        assert_eq!(std::fs::read(session.annotation_path(1)).expect("gt"), before);
        let stem = session.meta.frames[1].stem();
        let p = ImageAnnotations::read(&out.join(format!("{stem}.json"))).expect("read propagated");
        assert_eq!(p.instances.len(), steps[0].propagated);
        assert!(p.instances.iter().all(|i| i.source == Source::Propagated));
        let table = format_steps(&steps);
        assert!(table.contains("mean IoU"), "{table}");
        assert!(propagate_session_write(&session, 0, 1, &root.join("annotations"), &PropagateOptions::default()).is_err());
    }
}
