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
//! *propagated* result, not from ground truth). Nothing is written into the session;
//! [`propagate_session_write`] writes the propagated files into a separate folder. Scoring the
//! steps against the session's own annotations (synthetic GT, by `track_id`) and the
//! `ksi data propagate` table are the evaluation layer's (`ksi_eval::propagation`).
//!
//! Stages, one module each: [`estimate`] (matches on a mask -> map, the single-pair entry
//! points), [`warp`] (map -> warped mask and instance), [`refine`] (photometric NCC refinement),
//! [`chain`] (anchored chains over several frames) and [`session`] (sessions: chains and the
//! annotator's forward merge). The 2-D RANSAC lives in
//! [`ksi_geom::affine2d`].

use image::{GrayImage, RgbImage};
use ksi_features::SiftOptions;
use ksi_geom::affine2d::Ransac2dOptions;
use ksi_match::MatchOptions;

pub mod chain;
pub mod estimate;
pub mod refine;
pub mod session;
pub mod warp;

pub use estimate::{propagate, propagate_features, propagate_frames};
pub use session::{ChainStep, ForwardStep, propagate_forward, propagate_session, propagate_session_write};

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

impl PropagateOptions {
    /// The RANSAC part of the options.
    pub fn ransac(&self) -> Ransac2dOptions {
        Ransac2dOptions { inlier_threshold: self.inlier_threshold, iterations: self.ransac_iterations }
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

pub(crate) fn gray(img: &RgbImage) -> GrayImage {
    image::DynamicImage::ImageRgb8(img.clone()).to_luma8()
}

/// Test images and masks shared by the stage tests.
#[cfg(test)]
pub(crate) mod testutil {
    use image::RgbImage;
    use ksi_core::annotation::Source;
    use ksi_core::{Class, ImageAnnotations, Instance, Mask};

    /// SplitMix64 (the test images were made with it).
    struct Rng(u64);

    impl Rng {
        fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
            z ^ (z >> 31)
        }
    }

    /// Deterministic textured image with blobs at several scales; `shift` moves the content right.
    pub(crate) fn textured(w: u32, h: u32, shift: i64) -> RgbImage {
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
    pub(crate) fn ellipse_trunk(w: u32, h: u32, cx: i64) -> (Mask, ImageAnnotations) {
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
    pub(crate) fn shifted(m: &Mask, dx: i64) -> Mask {
        let mut out = Mask::new(m.width(), m.height());
        for r in 0..m.height() as i64 {
            for c in 0..m.width() as i64 {
                out.set(c, r, m.get(c - dx, r));
            }
        }
        out
    }
}
