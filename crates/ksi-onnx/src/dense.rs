//! Detection on dense score maps as the ALIKED and DISK reference code does it, and the input
//! padding their networks need.
//!
//! Takes a score map `[H, W]` (row-major) and [`ExtractorOptions`]; gives `(x, y, score)` in
//! map pixels (pixel centres at integers). Also pads an input plane to a multiple of the
//! network's stride and crops output maps back.
//!
//! - [`Detector::Window`]: the crate's original rule (a pixel that is the maximum of its window,
//!   score >= threshold and > 0), which is also kornia's DISK rule (`nms` with `cutoff`);
//! - [`Detector::Dkd`]: ALIKED's `DKD` module: SuperPoint's iterative `simple_nms`, border
//!   removal, threshold (falling back to the map mean when nothing passes) or top-k, then a
//!   soft-argmax (temperature 0.1) over the `(2 r + 1)^2` patch and the score sampled bilinearly at
//!   the refined position;
//! - [`Detector::Strict`]: kornia's DISK (`heatmap_to_keypoints`): strict window maxima away from
//!   the border, score strictly above the threshold, the strongest `max_keypoints`.

use crate::extractor::ExtractorOptions;

/// How keypoints are picked from a dense score map.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Detector {
    /// Window maximum, threshold, borders, top-k (SuperPoint heads, DISK).
    Window,
    /// ALIKED's differentiable keypoint detection (iterative NMS + soft-argmax sub-pixel refinement).
    Dkd,
    /// kornia's `nms2d` as its DISK uses it: strict maxima (greater than every other score of the
    /// full window; windows running off the map never count), score strictly above the threshold.
    Strict,
}

/// Padding of the network input to a multiple of its stride (the networks crop their outputs back).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Padding {
    /// Pad width and height up to a multiple of this.
    pub multiple: usize,
    /// Replicate border pixels (ALIKED's `InputPadder`) instead of zeros (kornia's DISK).
    pub replicate: bool,
    /// Split the padding between both sides, left/top getting the smaller half (ALIKED), instead
    /// of padding only right/bottom (DISK).
    pub centred: bool,
}

impl Padding {
    /// Padded size and the offset of the original image inside it: `(pw, ph, ox, oy)`.
    pub fn layout(&self, w: usize, h: usize) -> (usize, usize, usize, usize) {
        let m = self.multiple.max(1);
        let (pw, ph) = (w.div_ceil(m) * m, h.div_ceil(m) * m);
        if self.centred { (pw, ph, (pw - w) / 2, (ph - h) / 2) } else { (pw, ph, 0, 0) }
    }

    /// Pads one `w x h` plane.
    pub fn pad(&self, p: &[f32], w: usize, h: usize) -> Vec<f32> {
        let (pw, ph, ox, oy) = self.layout(w, h);
        let mut out = vec![0f32; pw * ph];
        for y in 0..ph {
            let sy = y as isize - oy as isize;
            if !self.replicate && (sy < 0 || sy >= h as isize) {
                continue;
            }
            let sy = sy.clamp(0, h as isize - 1) as usize;
            for x in 0..pw {
                let sx = x as isize - ox as isize;
                if !self.replicate && (sx < 0 || sx >= w as isize) {
                    continue;
                }
                out[y * pw + x] = p[sy * w + sx.clamp(0, w as isize - 1) as usize];
            }
        }
        out
    }
}

/// Crops `channels` planes of `pw x ph` to the `w x h` window at `(ox, oy)`.
pub fn crop(map: &[f32], channels: usize, pw: usize, ph: usize, (w, h, ox, oy): (usize, usize, usize, usize)) -> Vec<f32> {
    let mut out = Vec::with_capacity(channels * w * h);
    for c in 0..channels {
        let plane = &map[c * pw * ph..(c + 1) * pw * ph];
        for y in oy..oy + h {
            out.extend_from_slice(&plane[y * pw + ox..y * pw + ox + w]);
        }
    }
    out
}

/// Separable `(2 r + 1)^2` maximum filter; outside the map counts as `-inf` (torch's `max_pool2d` padding).
pub fn max_filter(src: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    if r == 0 {
        return src.to_vec();
    }
    let mut rows = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let (x0, x1) = (x.saturating_sub(r), (x + r).min(w - 1));
            rows[y * w + x] = src[y * w + x0..=y * w + x1].iter().copied().fold(f32::NEG_INFINITY, f32::max);
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        let (y0, y1) = (y.saturating_sub(r), (y + r).min(h - 1));
        for x in 0..w {
            out[y * w + x] = (y0..=y1).map(|yy| rows[yy * w + x]).fold(f32::NEG_INFINITY, f32::max);
        }
    }
    out
}

/// SuperPoint's / ALIKED's `simple_nms`: window maxima, then twice more the maxima among the
/// pixels outside the windows of those already found. Suppressed pixels become 0.
pub fn simple_nms(scores: &[f32], w: usize, h: usize, r: usize) -> Vec<f32> {
    let mx = max_filter(scores, w, h, r);
    let mut keep: Vec<bool> = scores.iter().zip(&mx).map(|(s, m)| s == m).collect();
    for _ in 0..2 {
        let kf: Vec<f32> = keep.iter().map(|&k| if k { 1.0 } else { 0.0 }).collect();
        let supp: Vec<bool> = max_filter(&kf, w, h, r).iter().map(|&v| v > 0.0).collect();
        let ss: Vec<f32> = scores.iter().zip(&supp).map(|(&s, &sp)| if sp { 0.0 } else { s }).collect();
        let smx = max_filter(&ss, w, h, r);
        for i in 0..w * h {
            keep[i] |= ss[i] == smx[i] && !supp[i];
        }
    }
    scores.iter().zip(&keep).map(|(&s, &k)| if k { s } else { 0.0 }).collect()
}

/// Bilinear sample with `align_corners=True` pixel coordinates and zero padding (torch's
/// `grid_sample` as ALIKED calls it).
fn bilinear_zero(map: &[f32], w: usize, h: usize, x: f32, y: f32) -> f32 {
    let (x0, y0) = (x.floor(), y.floor());
    let (lx, ly) = (x - x0, y - y0);
    let at = |xx: f32, yy: f32| -> f32 {
        if xx < 0.0 || yy < 0.0 || xx >= w as f32 || yy >= h as f32 { 0.0 } else { map[yy as usize * w + xx as usize] }
    };
    (1.0 - ly) * ((1.0 - lx) * at(x0, y0) + lx * at(x0 + 1.0, y0)) + ly * ((1.0 - lx) * at(x0, y0 + 1.0) + lx * at(x0 + 1.0, y0 + 1.0))
}

/// kornia's DISK detection on a `w x h` map: `(x, y, score)` strongest first (raster order among ties).
pub fn strict(score: &[f32], w: usize, h: usize, opts: &ExtractorOptions) -> Vec<(f32, f32, f32)> {
    let r = opts.nms_radius;
    let b = r.max(opts.remove_borders);
    let mut pts = Vec::new();
    for y in b..h.saturating_sub(b) {
        for x in b..w.saturating_sub(b) {
            let s = score[y * w + x];
            if s <= opts.detection_threshold {
                continue;
            }
            let (x0, x1, y0, y1) = (x.saturating_sub(r), (x + r).min(w - 1), y.saturating_sub(r), (y + r).min(h - 1));
            let is_max = (y0..=y1).all(|yy| (x0..=x1).all(|xx| (xx == x && yy == y) || score[yy * w + xx] < s));
            if is_max {
                pts.push((x as f32, y as f32, s));
            }
        }
    }
    // Stable sort: ties stay in raster order, as kornia fills the cut.
    pts.sort_by(|a, c| c.2.total_cmp(&a.2));
    if opts.max_keypoints > 0 {
        pts.truncate(opts.max_keypoints);
    }
    pts
}

/// ALIKED's `DKD.forward` (sub-pixel mode) on one `w x h` score map: `(x, y, score)` in map
/// pixels, in the order ALIKED returns them (raster order, or by score when `max_keypoints`
/// truncates).
pub fn dkd(score: &[f32], w: usize, h: usize, opts: &ExtractorOptions) -> Vec<(f32, f32, f32)> {
    const TEMPERATURE: f32 = 0.1;
    const N_LIMIT_MAX: usize = 20000;
    let r = opts.nms_radius;
    let mut nms = simple_nms(score, w, h, r);
    let b = opts.remove_borders;
    for y in 0..h {
        for x in 0..w {
            if y < b || x < b || y + b >= h || x + b >= w {
                nms[y * w + x] = 0.0;
            }
        }
    }
    let th = opts.detection_threshold;
    let mut idx: Vec<usize> = if th > 0.0 {
        let mut v: Vec<usize> = (0..w * h).filter(|&i| nms[i] > th).collect();
        if v.is_empty() {
            let mean = (score.iter().map(|&s| s as f64).sum::<f64>() / score.len().max(1) as f64) as f32;
            v = (0..w * h).filter(|&i| nms[i] > mean).collect();
        }
        let limit = if opts.max_keypoints > 0 { opts.max_keypoints } else { N_LIMIT_MAX };
        if v.len() > limit {
            v.sort_by(|&a, &c| score[c].total_cmp(&score[a]));
            v.truncate(limit);
        }
        v
    } else {
        let mut v: Vec<usize> = (0..w * h).collect();
        v.sort_by(|&a, &c| nms[c].total_cmp(&nms[a]));
        v.truncate(opts.max_keypoints.max(1));
        v
    };
    idx.dedup();
    let ri = r as isize;
    idx.iter()
        .map(|&i| {
            let (cx, cy) = ((i % w) as isize, (i / w) as isize);
            // nn.Unfold pads with zeros.
            let mut patch = Vec::with_capacity((2 * r + 1) * (2 * r + 1));
            for dy in -ri..=ri {
                for dx in -ri..=ri {
                    let (x, y) = (cx + dx, cy + dy);
                    let v = if x < 0 || y < 0 || x >= w as isize || y >= h as isize { 0.0 } else { score[y as usize * w + x as usize] };
                    patch.push((dx as f32, dy as f32, v));
                }
            }
            let m = patch.iter().map(|p| p.2).fold(f32::NEG_INFINITY, f32::max);
            let (mut sx, mut sy, mut z) = (0f32, 0f32, 0f32);
            for &(dx, dy, v) in &patch {
                let e = ((v - m) / TEMPERATURE).exp();
                sx += e * dx;
                sy += e * dy;
                z += e;
            }
            let (x, y) = (cx as f32 + sx / z, cy as f32 + sy / z);
            (x, y, bilinear_zero(score, w, h, x, y))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn simple_nms_recovers_maxima_hidden_by_suppressed_neighbours() {
        // One row, r = 1. Window maxima: 0.9 (x = 2) and 0.6 (x = 5). 0.3 at x = 0 is not one
        // (0.4 beside it), but 0.4 lies in 0.9's window, so the second pass finds 0.3 (and 0.1 at
        // x = 7, outside 0.6's window) as maxima among the unsuppressed pixels.
        let s = vec![0.3, 0.4, 0.9, 0.4, 0.5, 0.6, 0.2, 0.1];
        assert_eq!(simple_nms(&s, 8, 1, 1), vec![0.3, 0.0, 0.9, 0.0, 0.0, 0.6, 0.0, 0.1]);
        // The plain window rule keeps only the first two.
        let mx = max_filter(&s, 8, 1, 1);
        assert_eq!(s.iter().zip(&mx).filter(|(a, b)| a == b).count(), 2);
    }

    #[test]
    fn strict_maxima_drop_ties_and_the_border_strip() {
        let (w, h) = (12, 12);
        let mut s = vec![-1f32; w * h];
        s[6 * w + 6] = 2.0;
        s[6 * w + 3] = 1.5; // a tie pair: neither is strictly greater
        s[7 * w + 3] = 1.5;
        s[w + 9] = 3.0; // in the border strip (y = 1 < r = 2)
        let opts = ExtractorOptions { nms_radius: 2, detection_threshold: 0.0, remove_borders: 0, max_keypoints: 0, resize_max_side: 0 };
        assert_eq!(strict(&s, w, h, &opts), vec![(6.0, 6.0, 2.0)]);
        // The plain window rule keeps the tie and the border peak.
        let window = ExtractorOptions { remove_borders: 0, ..opts.clone() };
        assert_eq!(crate::extractor::detect_for_tests(&s, w, h, &window).len(), 4);
    }

    #[test]
    fn padding_layouts_match_aliked_and_disk() {
        let centred = Padding { multiple: 32, replicate: true, centred: true };
        assert_eq!(centred.layout(640, 360), (640, 384, 0, 12));
        let end = Padding { multiple: 16, replicate: false, centred: false };
        assert_eq!(end.layout(640, 360), (640, 368, 0, 0));
        let p = vec![1.0, 2.0, 3.0, 4.0];
        let r = Padding { multiple: 4, replicate: true, centred: true }.pad(&p, 2, 2);
        assert_eq!(&r[..4], &[1.0, 1.0, 2.0, 2.0]);
        let z = Padding { multiple: 4, replicate: false, centred: false }.pad(&p, 2, 2);
        assert_eq!(&z[..8], &[1.0, 2.0, 0.0, 0.0, 3.0, 4.0, 0.0, 0.0]);
        assert_eq!(crop(&r, 1, 4, 4, (2, 2, 1, 1)), p);
    }

    #[test]
    fn dkd_refines_towards_the_mass_of_the_peak() {
        let (w, h) = (16, 16);
        let mut s = vec![0f32; w * h];
        s[8 * w + 8] = 0.9;
        s[8 * w + 9] = 0.9;
        let opts = ExtractorOptions { nms_radius: 2, detection_threshold: 0.2, remove_borders: 2, max_keypoints: 0, resize_max_side: 0 };
        let k = dkd(&s, w, h, &opts);
        // Both pixels are window maxima (ties); each refines to about the midpoint 8.5 (the 23
        // zero pixels of the patch weigh exp(-9) each and pull it 8e-4 back towards the centre).
        assert_eq!(k.len(), 2);
        for (x, y, sc) in k {
            assert!((x - 8.5).abs() < 2e-3 && (x - 8.5).abs() > 1e-4 && (y - 8.0).abs() < 1e-5, "{x} {y}");
            assert!((sc - 0.9).abs() < 1e-4);
        }
    }
}
