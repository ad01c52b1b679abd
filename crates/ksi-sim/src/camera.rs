//! The camera of world v2: what turns the shaded linear samples into an 8-bit frame.
//!
//! Takes the supersampled linear RGB, the frame's z-depth and intrinsics; gives sRGB8 after a
//! lens-softness Gaussian over the samples (2x2 supersampling), motion blur along the direction
//! of travel (radial from the principal point, longer for near and off-centre points) plus a
//! little shake, a chroma gain, auto-exposure (the frame's mean log luminance is brought to a
//! target), vignetting, a soft shoulder, gamma and sensor noise with a shot-noise term.
//! Deterministic per frame seed.

use rayon::prelude::*;

use crate::shade::hash;

// The three camera constants below were set from `tools/realism.py` against the real photos in
// ../shared/reference/vineyard on seed 11, September, 10 frames 2.5 m apart (not the default
// seed): before them (tent filter, key 0.17, no chroma gain) SIFT 12 510 kp/MP (+30 %), slope
// -2.12 (+0.37), gradient 10.3 (+40 %), saturation 58.1 (-21 %), value 133.1 (+23 %); with them
// 10 047 (+4 %), -2.57 (-0.08), 7.4 (0 %), 73.0 (-1 %), 105.0 (-3 %).

/// Lens softness of the v2 camera, Gaussian sigma in output pixels.
pub const OPTICS_SIGMA_PX: f32 = 0.7;
/// Colour processing of the v2 camera: chroma gain about the luminance (consumer cameras boost
/// saturation in their colour matrix).
pub const SATURATION: f32 = 1.2;
/// Log-average linear luminance that auto-exposure aims at.
pub const EXPOSURE_KEY: f32 = 0.09;

/// Camera settings of one month.
#[derive(Debug, Clone, Copy)]
pub struct CameraFx {
    /// Distance the camera travels during the exposure, metres (speed x exposure time).
    pub travel: f32,
    /// Exposure multiplier of the month on top of auto-exposure.
    pub exposure: f32,
    /// Read-noise standard deviation, 8-bit levels.
    pub noise_sigma: f32,
    /// Lens and demosaicing softness: Gaussian sigma in output pixels.
    pub optics_sigma_px: f32,
    /// Mean luminance (log average, linear) auto-exposure brings a frame to.
    pub exposure_key: f32,
    /// Chroma gain about the luminance (1 = none).
    pub saturation: f32,
}

/// Downsamples `ss`-times supersampled linear RGB to `w x h` through the lens: a separable
/// Gaussian of `sigma_px` output pixels (the optics and demosaicing softness of a real camera;
/// at least the box of the samples), centred so that sample `(ss*c, ss*r)` lies on the centre of
/// pixel `(c, r)`.
pub fn resolve(lin: &[[f32; 3]], ss: usize, w: usize, h: usize, sigma_px: f32) -> Vec<[f32; 3]> {
    let (ws, hs) = (w * ss, h * ss);
    // Kernel in sample units; a tiny sigma degenerates to the pixel-centre sample.
    let sigma = (sigma_px * ss as f32).max(0.3);
    let radius = (2.0 * sigma).ceil() as isize;
    let taps: Vec<f32> = (-radius..=radius).map(|k| (-(k * k) as f32 / (2.0 * sigma * sigma)).exp()).collect();
    // Horizontal pass: every sample row, output columns only.
    let mut half = vec![[0f32; 3]; hs * w];
    half.par_chunks_mut(w).enumerate().for_each(|(y, out)| {
        let row = &lin[y * ws..(y + 1) * ws];
        for (c, o) in out.iter_mut().enumerate() {
            let (mut acc, mut sum) = ([0f32; 3], 0f32);
            for (t, k) in taps.iter().zip(-radius..=radius) {
                let x = (c * ss) as isize + k;
                if x < 0 || x >= ws as isize {
                    continue;
                }
                let s = row[x as usize];
                acc = [acc[0] + s[0] * t, acc[1] + s[1] * t, acc[2] + s[2] * t];
                sum += t;
            }
            *o = [acc[0] / sum, acc[1] / sum, acc[2] / sum];
        }
    });
    let mut out = vec![[0f32; 3]; w * h];
    out.par_chunks_mut(w).enumerate().for_each(|(r, out)| {
        for (c, o) in out.iter_mut().enumerate() {
            let (mut acc, mut sum) = ([0f32; 3], 0f32);
            for (t, k) in taps.iter().zip(-radius..=radius) {
                let y = (r * ss) as isize + k;
                if y < 0 || y >= hs as isize {
                    continue;
                }
                let s = half[y as usize * w + c];
                acc = [acc[0] + s[0] * t, acc[1] + s[1] * t, acc[2] + s[2] * t];
                sum += t;
            }
            *o = [acc[0] / sum, acc[1] / sum, acc[2] / sum];
        }
    });
    out
}

#[inline]
fn bilinear(img: &[[f32; 3]], w: usize, h: usize, x: f32, y: f32) -> [f32; 3] {
    let x = x.clamp(0.0, (w - 1) as f32);
    let y = y.clamp(0.0, (h - 1) as f32);
    let (x0, y0) = (x as usize, y as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (tx, ty) = (x - x0 as f32, y - y0 as f32);
    let mut out = [0f32; 3];
    for k in 0..3 {
        let a = img[y0 * w + x0][k] + (img[y0 * w + x1][k] - img[y0 * w + x0][k]) * tx;
        let b = img[y1 * w + x0][k] + (img[y1 * w + x1][k] - img[y1 * w + x0][k]) * tx;
        out[k] = a + (b - a) * ty;
    }
    out
}

/// Finishes a frame: motion blur, auto-exposure, chroma gain, vignetting, tone curve, gamma and
/// noise.
#[allow(clippy::too_many_arguments)]
pub fn develop(img: &[[f32; 3]], depth: &[f32], w: usize, h: usize, principal: (f32, f32), fx: &CameraFx, frame_seed: u64) -> Vec<u8> {
    // Shake: a small per-frame smear in a random direction (vibration on rough ground).
    let hs = hash(frame_seed ^ 0x5ca1_ab1e);
    let ang = (hs & 0xffff) as f32 / 65535.0 * std::f32::consts::TAU;
    let mag = ((hs >> 16) & 0xffff) as f32 / 65535.0 * 1.2;
    let shake = (ang.cos() * mag, ang.sin() * mag);
    let (cx, cy) = principal;
    let taps = [-0.5f32, -0.25, 0.0, 0.25, 0.5];
    let mut blurred = vec![[0f32; 3]; w * h];
    blurred.par_chunks_mut(w).enumerate().for_each(|(r, row)| {
        for (c, px) in row.iter_mut().enumerate() {
            let i = r * w + c;
            let (dx, dy) = (c as f32 - cx, r as f32 - cy);
            let z = depth[i];
            // Image motion of a static point while the camera moves `travel` forward.
            let k = if z.is_finite() && z > 0.05 { (fx.travel / z).min(0.03) } else { 0.0 };
            let (mx, my) = (dx * k + shake.0, dy * k + shake.1);
            if mx.abs() + my.abs() < 0.3 {
                *px = img[i];
                continue;
            }
            let mut acc = [0f32; 3];
            for t in taps {
                let s = bilinear(img, w, h, c as f32 + mx * t, r as f32 + my * t);
                acc = [acc[0] + s[0], acc[1] + s[1], acc[2] + s[2]];
            }
            *px = [acc[0] / 5.0, acc[1] / 5.0, acc[2] / 5.0];
        }
    });
    // Auto-exposure on the mean log luminance (sky counts half: cameras meter centre-weighted).
    let (mut sum, mut n) = (0f64, 0f64);
    for (i, p) in blurred.iter().enumerate().step_by(7) {
        let y = 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
        let wgt = if depth[i].is_finite() { 1.0 } else { 0.5 };
        sum += wgt * (y.max(1e-4) as f64).ln();
        n += wgt;
    }
    let key = (sum / n.max(1.0)).exp() as f32;
    let gain = (fx.exposure_key / key.max(1e-4)).clamp(0.4, 3.0) * fx.exposure;
    let mut out = vec![0u8; w * h * 3];
    out.par_chunks_mut(w * 3).enumerate().for_each(|(r, row)| {
        for c in 0..w {
            let i = r * w + c;
            let (du, dv) = (c as f32 / w as f32 - 0.5, r as f32 / h as f32 - 0.5);
            let e = gain * (1.0 - 0.4 * (du * du + dv * dv));
            let p = blurred[i];
            let y = 0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2];
            let p = [y + (p[0] - y) * fx.saturation, y + (p[1] - y) * fx.saturation, y + (p[2] - y) * fx.saturation];
            for k in 0..3 {
                let v = (p[k] * e).max(0.0);
                let v = v / (1.0 + 0.3 * v);
                let srgb = v.powf(1.0 / 2.2);
                let hh = hash(frame_seed.wrapping_mul(0x1000193) ^ (i as u64).wrapping_mul(3).wrapping_add(k as u64));
                let a = (hh & 0xffff) as f32 / 65535.0 + ((hh >> 16) & 0xffff) as f32 / 65535.0 - 1.0;
                let sigma = fx.noise_sigma * (0.6 + 0.9 * srgb.sqrt());
                row[c * 3 + k] = (srgb * 255.0 + a * sigma * 1.73).round().clamp(0.0, 255.0) as u8;
            }
        }
    });
    out
}
