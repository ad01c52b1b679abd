//! An instance's mask cropped to its bounding box, without materialising the full-image raster:
//! the GUI builds one overlay texture per instance from it and hit-tests clicks against it, so a
//! 1920x1080 frame with 200 instances costs 200 small crops instead of 200 full decodes.
//!
//! Hand-written on top of hotcoco's counts-string decoder (the COCO RLE runs are walked column by
//! column and only the part inside the box is written); polygon instances are filled with
//! ksi-core's scanline filler on vertices shifted into the box.

use ksi_core::Instance;
use ksi_core::mask::{Mask, Polygon, rasterize_polygons};

use crate::error::{EditError, Result};

/// A mask crop: pixel `(c, r)` of `mask` is image pixel `(x0 + c, y0 + r)`.
#[derive(Debug, Clone, PartialEq)]
pub struct Crop {
    /// Left column of the crop in the image.
    pub x0: u32,
    /// Top row of the crop in the image.
    pub y0: u32,
    /// The cropped mask.
    pub mask: Mask,
}

impl Crop {
    /// Whether image pixel `(col, row)` is set.
    pub fn contains(&self, col: u32, row: u32) -> bool {
        col >= self.x0 && row >= self.y0 && self.mask.get((col - self.x0) as i64, (row - self.y0) as i64)
    }
}

/// The mask of `inst` (in a `width` x `height` image) cropped to its pixel bounding box; `None`
/// when it is empty.
pub fn instance_crop(inst: &Instance, width: u32, height: u32) -> Result<Option<Crop>> {
    match &inst.rle {
        Some(rle) => {
            if rle.size != [height, width] {
                return Err(EditError::geometry(inst.id, format!("RLE size {:?} but the image is {width}x{height}", rle.size)));
            }
            let runs = hotcoco::mask::rle_from_string(&rle.counts, height, width)
                .map_err(|e| EditError::geometry(inst.id, format!("bad RLE counts string: {e}")))?;
            crop_runs(&runs.counts, width, height).map_err(|m| EditError::geometry(inst.id, m))
        }
        None => Ok(crop_polygons(&inst.polygons, width, height)),
    }
}

fn crop_runs(counts: &[u32], width: u32, height: u32) -> std::result::Result<Option<Crop>, String> {
    let (w, h) = (width as u64, height as u64);
    // First pass: bounding box of the foreground runs (column-major positions).
    let (mut x0, mut y0, mut x1, mut y1) = (u64::MAX, u64::MAX, 0u64, 0u64);
    let mut pos = 0u64;
    for (k, &c) in counts.iter().enumerate() {
        let c = c as u64;
        if k % 2 == 1 && c > 0 {
            let (a, b) = (pos, pos + c - 1);
            let (ca, cb) = (a / h, b / h);
            x0 = x0.min(ca);
            x1 = x1.max(cb);
            if ca == cb {
                y0 = y0.min(a % h);
                y1 = y1.max(b % h);
            } else {
                // The run wraps: it covers row h-1 of column ca and row 0 of column cb.
                y0 = 0;
                y1 = h - 1;
            }
        }
        pos += c;
    }
    if pos != w * h {
        return Err(format!("RLE runs cover {pos} pixels, expected {}", w * h));
    }
    if x0 == u64::MAX {
        return Ok(None);
    }
    let (cw, ch) = ((x1 - x0 + 1) as u32, (y1 - y0 + 1) as u32);
    let mut mask = Mask::new(cw, ch);
    let mut pos = 0u64;
    for (k, &c) in counts.iter().enumerate() {
        let c = c as u64;
        if k % 2 == 1 {
            for p in pos..pos + c {
                let (col, row) = (p / h, p % h);
                mask.set((col - x0) as i64, row as i64 - y0 as i64, true);
            }
        }
        pos += c;
    }
    Ok(Some(Crop { x0: x0 as u32, y0: y0 as u32, mask }))
}

fn crop_polygons(polys: &[Polygon], width: u32, height: u32) -> Option<Crop> {
    let pts = || polys.iter().flat_map(|p| p.outer.iter());
    let min_x = pts().map(|v| v[0]).fold(f64::INFINITY, f64::min);
    let min_y = pts().map(|v| v[1]).fold(f64::INFINITY, f64::min);
    let max_x = pts().map(|v| v[0]).fold(f64::NEG_INFINITY, f64::max);
    let max_y = pts().map(|v| v[1]).fold(f64::NEG_INFINITY, f64::max);
    if !(min_x.is_finite() && max_x.is_finite()) {
        return None;
    }
    let x0 = min_x.floor().clamp(0.0, width as f64) as u32;
    let y0 = min_y.floor().clamp(0.0, height as f64) as u32;
    let x1 = max_x.ceil().clamp(0.0, width as f64) as u32;
    let y1 = max_y.ceil().clamp(0.0, height as f64) as u32;
    if x1 <= x0 || y1 <= y0 {
        return None;
    }
    let shift = |r: &Vec<[f64; 2]>| r.iter().map(|v| [v[0] - x0 as f64, v[1] - y0 as f64]).collect::<Vec<_>>();
    let shifted: Vec<Polygon> =
        polys.iter().map(|p| Polygon { outer: shift(&p.outer), holes: p.holes.iter().map(shift).collect() }).collect();
    let mask = rasterize_polygons(&shifted, x1 - x0, y1 - y0);
    (mask.area() > 0).then_some(Crop { x0, y0, mask })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::Class;
    use ksi_core::annotation::Source;

    fn check_against_full(inst: &Instance, w: u32, h: u32) {
        let full = inst.mask(w, h).expect("full");
        let crop = instance_crop(inst, w, h).expect("crop");
        match crop {
            None => assert_eq!(full.area(), 0),
            Some(c) => {
                assert_eq!(c.mask.area(), full.area(), "crop keeps every pixel");
                for r in 0..h {
                    for col in 0..w {
                        assert_eq!(c.contains(col, r), full.get(col as i64, r as i64), "pixel ({col}, {r})");
                    }
                }
                let b = full.bbox().expect("bbox");
                // Polygon crops start at the polygon's bounding box, which may be up to one pixel
                // before the first covered pixel; their contents are checked pixel by pixel above.
                assert!(
                    c.x0 as f64 <= b[0] && c.y0 as f64 <= b[1] && b[0] - c.x0 as f64 <= 1.0 && b[1] - c.y0 as f64 <= 1.0,
                    "crop starts at the bbox"
                );
            }
        }
    }

    #[test]
    fn rle_crops_match_the_full_decode() {
        let (w, h) = (23, 17);
        // Shapes: a blob, runs wrapping across columns, a single pixel, a full column, empty.
        let shapes: Vec<Box<dyn Fn(i64, i64) -> bool>> = vec![
            Box::new(|c, r| (c - 8).pow(2) + (r - 6).pow(2) < 20),
            Box::new(|c, r| (c == 4 && r > 10) || (c == 5 && r < 3)),
            Box::new(|c, r| c == 22 && r == 16),
            Box::new(|c, _| c == 0),
            Box::new(|c, r| (c * 7 + r * 3) % 11 < 3),
            Box::new(|_, _| false),
        ];
        for f in &shapes {
            let mut m = Mask::new(w, h);
            for r in 0..h as i64 {
                for c in 0..w as i64 {
                    m.set(c, r, f(c, r));
                }
            }
            check_against_full(&Instance::from_mask(1, Class::Trunk, None, Source::Manual, &m), w, h);
        }
    }

    #[test]
    fn polygon_crops_match_the_full_fill() {
        let mut inst = Instance::from_mask(2, Class::Pole, None, Source::Manual, &Mask::new(30, 20));
        inst.rle = None;
        inst.polygons = vec![
            Polygon {
                outer: vec![[2.3, 1.7], [15.2, 3.0], [12.0, 18.5], [1.0, 12.0]],
                holes: vec![vec![[5.0, 5.0], [9.0, 5.0], [7.0, 9.0]]],
            },
            Polygon { outer: vec![[20.0, 2.0], [29.5, 2.0], [29.5, 7.0]], holes: vec![] },
        ];
        check_against_full(&inst, 30, 20);
        let mut bad = Instance::from_mask(3, Class::Pole, None, Source::Manual, &Mask::new(30, 20));
        bad.rle.as_mut().expect("rle").size = [10, 10];
        assert!(instance_crop(&bad, 30, 20).is_err());
    }
}
