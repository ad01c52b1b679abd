//! ORB keypoints and 256-bit binary descriptors.
//!
//! Takes a grayscale image; gives [`BinaryFeatures`] with N x 32-byte descriptors from
//! `kornia_imgproc::features::OrbDetector` (u8 pipeline: FAST + Harris + octree distribution per
//! pyramid level, rotated BRIEF). Keypoint `size` follows OpenCV (31 px patch times the level's
//! scale), `angle` is in degrees; kornia's u8 pipeline reports no response, so `response` is 0.
//!
//! The pyramid is cut short so its coarsest level keeps at least [`ORB_MIN_SIDE`] pixels on the
//! short side: kornia's border handling assumes levels larger than the 19-pixel edge margin.

use image::GrayImage;
use kornia_image::{Image, ImageSize};
use kornia_imgproc::features::OrbDetector;

use crate::resize::limit_size;
use crate::{BinaryFeatures, FeatureError, Keypoint};

/// Smallest side ORB accepts (after the optional resize), and the smallest pyramid level kept.
pub const ORB_MIN_SIDE: u32 = 64;
/// BRIEF patch diameter at octave 0 (OpenCV's `patchSize`).
const PATCH: f32 = 31.0;

/// ORB options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OrbOptions {
    /// Keep at most this many keypoints, distributed over the pyramid (must be >= 1; a hard cap).
    pub max_keypoints: usize,
    /// Scale factor between pyramid levels (> 1; ORB-SLAM3 uses 1.2).
    pub scale_factor: f32,
    /// Number of pyramid levels (>= 1; fewer are used on small images).
    pub levels: usize,
    /// Initial FAST threshold on the 0..255 scale (ORB-SLAM3: 20).
    pub fast_threshold: f32,
    /// Fallback FAST threshold for cells without corners at `fast_threshold` (ORB-SLAM3: 7).
    pub min_fast_threshold: f32,
    /// Shrink the image so its longest side is at most this many pixels before extracting
    /// (0 = no resize). Keypoints are reported in input-image coordinates either way.
    pub resize_max_side: u32,
}

impl Default for OrbOptions {
    fn default() -> Self {
        Self { max_keypoints: 1000, scale_factor: 1.2, levels: 8, fast_threshold: 20.0, min_fast_threshold: 7.0, resize_max_side: 0 }
    }
}

/// Detects ORB keypoints and computes their 32-byte descriptors on a grayscale image.
pub fn orb(img: &GrayImage, opts: &OrbOptions) -> Result<BinaryFeatures, FeatureError> {
    if img.width() < ORB_MIN_SIDE || img.height() < ORB_MIN_SIDE {
        return Err(FeatureError::Image {
            width: img.width(),
            height: img.height(),
            message: format!("ORB needs at least {ORB_MIN_SIDE}x{ORB_MIN_SIDE} pixels"),
        });
    }
    if opts.max_keypoints == 0 {
        return Err(FeatureError::Extractor("ORB: max_keypoints must be at least 1".into()));
    }
    if !(opts.scale_factor > 1.0 && opts.scale_factor.is_finite()) {
        return Err(FeatureError::Extractor(format!("ORB: scale_factor must be > 1, got {}", opts.scale_factor)));
    }
    if opts.levels == 0 {
        return Err(FeatureError::Extractor("ORB: levels must be at least 1".into()));
    }
    if !(opts.fast_threshold > 0.0 && opts.min_fast_threshold > 0.0 && opts.min_fast_threshold <= opts.fast_threshold) {
        return Err(FeatureError::Extractor(format!(
            "ORB: need 0 < min_fast_threshold <= fast_threshold, got {} and {}",
            opts.min_fast_threshold, opts.fast_threshold
        )));
    }
    let scaled = limit_size(img, opts.resize_max_side);
    let work = scaled.image.as_ref();
    let (w, h) = work.dimensions();
    if w < ORB_MIN_SIDE || h < ORB_MIN_SIDE {
        return Err(FeatureError::Image {
            width: img.width(),
            height: img.height(),
            message: format!("resized to {w}x{h} (resize_max_side {}), below ORB's {ORB_MIN_SIDE}x{ORB_MIN_SIDE}", opts.resize_max_side),
        });
    }
    // Levels whose short side stays >= ORB_MIN_SIDE.
    let short = w.min(h) as f32;
    let fit = 1 + ((short / ORB_MIN_SIDE as f32).ln() / opts.scale_factor.ln()).floor().max(0.0) as usize;
    let levels = opts.levels.min(fit);
    let det = OrbDetector {
        n_keypoints: opts.max_keypoints,
        ini_fast_threshold: opts.fast_threshold / 255.0,
        min_fast_threshold: opts.min_fast_threshold / 255.0,
        downscale: opts.scale_factor,
        n_scales: levels,
        ..OrbDetector::default()
    };
    let src = Image::<u8, 1>::new(ImageSize { width: w as usize, height: h as usize }, work.as_raw().clone())
        .map_err(|e| FeatureError::Extractor(format!("ORB input: {e}")))?;
    let f = det.detect_and_extract_u8(&src).map_err(|e| FeatureError::Extractor(format!("ORB: {e}")))?;
    let n = f.keypoints_xy.len();
    if f.descriptors.len() != n || f.orientations.len() != n || f.octaves.len() != n {
        return Err(FeatureError::Extractor(format!(
            "ORB: inconsistent output ({n} keypoints, {} descriptors, {} orientations, {} octaves)",
            f.descriptors.len(),
            f.orientations.len(),
            f.octaves.len()
        )));
    }
    // kornia's octree distribution treats n_keypoints as a target and may return more; the u8
    // pipeline reports no responses to rank by, so decimate uniformly over the extraction order
    // (per level, per octree cell), which keeps the spatial and scale distribution.
    let keep = n.min(opts.max_keypoints);
    let mut keypoints = Vec::with_capacity(keep);
    let mut descriptors = Vec::with_capacity(keep * 32);
    let mut octaves = Vec::with_capacity(keep);
    for k in 0..keep {
        let i = k * n / keep;
        let [x, y] = f.keypoints_xy[i];
        let size = PATCH * opts.scale_factor.powi(f.octaves[i] as i32);
        let angle = f.orientations[i].to_degrees().rem_euclid(360.0);
        keypoints.push(scaled.to_input(Keypoint { x, y, size, angle, response: 0.0 }));
        descriptors.extend_from_slice(&f.descriptors[i]);
        octaves.push(f.octaves[i]);
    }
    Ok(BinaryFeatures { keypoints, octaves, descriptors, bytes: 32 })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A checkerboard of 16-pixel squares with a few bright rectangles: many FAST corners.
    fn corners(w: u32, h: u32) -> GrayImage {
        let mut img = GrayImage::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let v = if ((x / 16) + (y / 16)) % 2 == 0 { 40 } else { 200 };
                let v = if (x * 7 + y * 3) % 97 < 5 { 255 - v } else { v };
                img.put_pixel(x, y, image::Luma([v]));
            }
        }
        img
    }

    #[test]
    fn orb_gives_32_byte_descriptors_inside_the_image() {
        let img = corners(320, 240);
        let f = orb(&img, &OrbOptions { max_keypoints: 300, ..OrbOptions::default() }).expect("orb");
        assert!(f.len() > 50, "{} keypoints", f.len());
        assert!(f.len() <= 300, "{} keypoints", f.len());
        assert_eq!(f.bytes, 32);
        assert_eq!(f.descriptors.len(), f.len() * 32);
        assert_eq!(f.octaves.len(), f.len());
        for k in &f.keypoints {
            assert!(k.x >= 0.0 && k.y >= 0.0 && k.x < 320.0 && k.y < 240.0, "{k:?}");
            assert!((0.0..360.0).contains(&k.angle) && k.size >= PATCH, "{k:?}");
        }
        // Deterministic.
        let g = orb(&img, &OrbOptions { max_keypoints: 300, ..OrbOptions::default() }).expect("orb");
        assert_eq!(f.descriptors, g.descriptors);
    }

    #[test]
    fn orb_resize_maps_back_and_small_images_are_errors() {
        let img = corners(640, 480);
        let f = orb(&img, &OrbOptions { resize_max_side: 320, max_keypoints: 200, ..OrbOptions::default() }).expect("orb");
        assert!(f.len() > 20);
        assert!(f.keypoints.iter().any(|k| k.x > 330.0), "keypoints not mapped back to 640 px");
        assert!(f.keypoints.iter().all(|k| k.x < 640.0 && k.y < 480.0));
        let e = orb(&GrayImage::new(32, 200), &OrbOptions::default()).expect_err("small");
        assert!(e.to_string().contains("32x200"), "{e}");
        assert!(orb(&GrayImage::new(0, 0), &OrbOptions::default()).is_err());
        // Just large enough: one level, no panic.
        let tiny = corners(64, 64);
        assert!(orb(&tiny, &OrbOptions::default()).is_ok());
        assert!(orb(&img, &OrbOptions { max_keypoints: 0, ..OrbOptions::default() }).is_err());
        assert!(orb(&img, &OrbOptions { resize_max_side: 40, ..OrbOptions::default() }).is_err());
    }
}
