//! An instance's mask cropped to its bounding box, without materialising the full-image raster:
//! the GUI builds one overlay texture per instance from it and hit-tests clicks against it, so a
//! 1920x1080 frame with 200 instances costs 200 small crops instead of 200 full decodes.
//!
//! The decoding is ksi-core's (`Instance::mask_cropped`: RLE runs walked column by column with
//! only the part inside the box written; polygons filled on vertices shifted into the box), which
//! the map builder and the KSI encoder share.

use ksi_core::Instance;
use ksi_core::mask::Mask;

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
    let c = inst.mask_cropped(width, height).map_err(|e| EditError::geometry(inst.id, e.to_string()))?;
    Ok((!c.is_empty()).then_some(Crop { x0: c.x0, y0: c.y0, mask: c.mask }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::Class;
    use ksi_core::annotation::Source;
    use ksi_core::mask::Polygon;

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
                // Crops are tight: they start at the mask's bounding box.
                assert_eq!([c.x0 as f64, c.y0 as f64, c.mask.width() as f64, c.mask.height() as f64], b, "crop is the bbox");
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
