//! SIFT keypoints and 128-D float descriptors.
//!
//! Takes a grayscale image; gives [`Features`] with N x 128 descriptors (kornia's, OpenCV-compatible
//! values; not L2-normalised here). kornia's SIFT expects intensities on the 0..255 scale (not 0..1),
//! which [`sift`] takes care of.

use image::GrayImage;
use kornia_imgproc::features::{FirstOctave, SiftConfig, SiftWorkspace, sift_detect_and_compute};

use crate::resize::limit_size;
use crate::{FeatureError, Features, Keypoint};

/// Smallest side SIFT accepts (after the optional resize).
const SIFT_MIN_SIDE: u32 = 16;

/// SIFT options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SiftOptions {
    /// Keep at most this many keypoints (strongest first); 0 = all.
    pub max_keypoints: usize,
    /// Upsample 2x before the pyramid (OpenCV's default) for more, smaller keypoints.
    pub upsample: bool,
    /// Contrast threshold (OpenCV default 0.04).
    pub contrast_threshold: f64,
    /// Shrink the image so its longest side is at most this many pixels before extracting
    /// (0 = no resize). Keypoints are reported in input-image coordinates either way.
    pub resize_max_side: u32,
    /// kornia's `fast` mode: the symmetric row filter for the horizontal Gaussian passes (same
    /// kernel, folded taps; not bit-exact with OpenCV's). Default false. Measured *slower* on
    /// x86-64 with the vendored AVX2 passes (131 vs 64 ms per 640x360 frame): it has no vector
    /// path there. Kept for aarch64, where upstream measured it faster.
    pub fast_blur: bool,
}

impl Default for SiftOptions {
    fn default() -> Self {
        Self { max_keypoints: 0, upsample: true, contrast_threshold: 0.04, resize_max_side: 0, fast_blur: false }
    }
}

/// Detects and describes SIFT keypoints on a grayscale image.
pub fn sift(img: &GrayImage, opts: &SiftOptions) -> Result<Features, FeatureError> {
    if img.width() < SIFT_MIN_SIDE || img.height() < SIFT_MIN_SIDE {
        return Err(FeatureError::Image {
            width: img.width(),
            height: img.height(),
            message: format!("SIFT needs at least {SIFT_MIN_SIDE}x{SIFT_MIN_SIDE} pixels"),
        });
    }
    let scaled = limit_size(img, opts.resize_max_side);
    let work = scaled.image.as_ref();
    let (w, h) = (work.width() as usize, work.height() as usize);
    if work.width() < SIFT_MIN_SIDE || work.height() < SIFT_MIN_SIDE {
        return Err(FeatureError::Image {
            width: img.width(),
            height: img.height(),
            message: format!("resized to {w}x{h} (resize_max_side {}), below SIFT's {SIFT_MIN_SIDE}x{SIFT_MIN_SIDE}", opts.resize_max_side),
        });
    }
    // kornia's SIFT expects intensities on the 0..255 scale (not 0..1).
    let src: Vec<f32> = work.as_raw().iter().map(|&v| v as f32).collect();
    let cfg = SiftConfig { n_features: opts.max_keypoints, contrast_threshold: opts.contrast_threshold, ..SiftConfig::default() };
    let mut ws = SiftWorkspace::new();
    let first = if opts.upsample { FirstOctave::Double } else { FirstOctave::Native };
    let f = sift_detect_and_compute(&mut ws, &src, w, h, &cfg, first, usize::MAX, opts.fast_blur)
        .map_err(|e| FeatureError::Extractor(format!("SIFT: {e}")))?;
    let keypoints = f
        .keypoints
        .iter()
        .map(|k| scaled.to_input(Keypoint { x: k.x, y: k.y, size: k.size, angle: k.angle, response: k.response }))
        .collect();
    Ok(Features { keypoints, descriptors: f.descriptors, dim: 128 })
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(crate) fn discs(w: u32, h: u32, discs: &[(f32, f32, f32)]) -> GrayImage {
        let mut img = GrayImage::new(w, h);
        for &(cx, cy, r) in discs {
            for y in 0..h {
                for x in 0..w {
                    let d = ((x as f32 - cx).powi(2) + (y as f32 - cy).powi(2)).sqrt();
                    if d < r {
                        img.put_pixel(x, y, image::Luma([220]));
                    }
                }
            }
        }
        img
    }

    #[test]
    fn sift_finds_blobs_and_rejects_tiny_images() {
        // Bright discs on a dark background: each is a scale-space extremum.
        let img = discs(128, 96, &[(30.0, 30.0, 5.0), (90.0, 40.0, 7.0), (60.0, 70.0, 4.0)]);
        let f = sift(&img, &SiftOptions::default()).expect("sift");
        assert!(f.len() >= 3, "{} keypoints", f.len());
        assert_eq!(f.descriptors.len(), f.len() * 128);
        // A keypoint sits near each disc centre.
        for (cx, cy) in [(30.0f32, 30.0f32), (90.0, 40.0), (60.0, 70.0)] {
            assert!(f.keypoints.iter().any(|k| (k.x - cx).abs() < 2.0 && (k.y - cy).abs() < 2.0), "no keypoint at {cx},{cy}");
        }
        assert!(sift(&GrayImage::new(8, 8), &SiftOptions::default()).is_err());
        assert!(sift(&GrayImage::new(0, 0), &SiftOptions::default()).is_err());
    }

    #[test]
    fn sift_on_resized_image_reports_input_coordinates() {
        let img = discs(256, 192, &[(60.0, 60.0, 10.0), (180.0, 80.0, 14.0), (120.0, 140.0, 8.0)]);
        let opts = SiftOptions { resize_max_side: 128, ..SiftOptions::default() };
        let f = sift(&img, &opts).expect("sift");
        for (cx, cy) in [(60.0f32, 60.0f32), (180.0, 80.0), (120.0, 140.0)] {
            assert!(f.keypoints.iter().any(|k| (k.x - cx).abs() < 3.0 && (k.y - cy).abs() < 3.0), "no keypoint at {cx},{cy}");
        }
        let e = sift(&img, &SiftOptions { resize_max_side: 10, ..opts }).expect_err("too small after resize");
        assert!(e.to_string().contains("resize_max_side 10"), "{e}");
    }

    /// A textured 203x157 image (odd sizes exercise every vector tail): smooth waves plus LCG
    /// blobs, deterministic.
    fn texture() -> GrayImage {
        let mut seed = 0x2545_f491_u32;
        let mut rnd = || {
            seed = seed.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (seed >> 8) as f32 / (1u32 << 24) as f32
        };
        let blobs: Vec<(f32, f32, f32, f32)> =
            (0..120).map(|_| (rnd() * 203.0, rnd() * 157.0, 1.5 + 6.0 * rnd(), rnd() * 255.0 - 128.0)).collect();
        GrayImage::from_fn(203, 157, |c, r| {
            let (x, y) = (c as f32, r as f32);
            let mut v = 128.0 + 40.0 * (x * 0.11).sin() * (y * 0.07).cos();
            for &(bx, by, br, a) in &blobs {
                v += a * (-((x - bx).powi(2) + (y - by).powi(2)) / (2.0 * br * br)).exp();
            }
            image::Luma([v.clamp(0.0, 255.0) as u8])
        })
    }

    fn fnv(h: &mut u64, bits: u32) {
        for b in bits.to_le_bytes() {
            *h = (*h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
        }
    }

    /// Bit-exactness of the vendored kornia patch (`vendor/kornia-imgproc`: AVX2 Gaussian passes,
    /// HAL batches, extremum prefilter, descriptor collection and scatter): keypoints and descriptors hash to the values upstream kornia-imgproc 0.2.0 gave on
    /// this image, before the patch, with both first octaves.
    #[test]
    fn sift_output_is_bit_identical_to_upstream_kornia() {
        let img = texture();
        for (upsample, want) in [(true, 0x394a_c42e_4203_cf5e_u64), (false, 0xfbf4_cdbe_4760_f7c1)] {
            let f = sift(&img, &SiftOptions { upsample, ..SiftOptions::default() }).expect("sift");
            let mut h = 0xcbf2_9ce4_8422_2325u64;
            for k in &f.keypoints {
                for v in [k.x, k.y, k.size, k.angle, k.response] {
                    fnv(&mut h, v.to_bits());
                }
            }
            for d in &f.descriptors {
                fnv(&mut h, d.to_bits());
            }
            eprintln!("upsample {upsample}: {} keypoints, hash {h:#018x}", f.len());
            assert!(f.len() > 50, "{} keypoints", f.len());
            assert_eq!(h, want, "upsample {upsample}: {} keypoints, hash {h:#018x}", f.len());
        }
    }
}
