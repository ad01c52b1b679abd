//! Optional down-scaling before extraction and the mapping of keypoints back.
//!
//! Takes a grayscale image and a longest-side limit; gives the (possibly) resized image and the
//! scale factors. Resampling is `image`'s triangle filter; the coordinate mapping follows the
//! pixel-centre convention: `x_in = (x_small + 0.5) * sx - 0.5`.

use image::GrayImage;
use image::imageops::{FilterType, resize};

use crate::Keypoint;

/// The image to extract from and how its coordinates relate to the input's.
pub(crate) struct Scaled<'a> {
    /// Either the input or a resized copy.
    pub image: std::borrow::Cow<'a, GrayImage>,
    /// Input width / working width.
    pub sx: f32,
    /// Input height / working height.
    pub sy: f32,
}

/// Shrinks `img` so its longest side is at most `max_side` (0 = leave as is; never enlarges).
pub(crate) fn limit_size(img: &GrayImage, max_side: u32) -> Scaled<'_> {
    let (w, h) = img.dimensions();
    let longest = w.max(h);
    if max_side == 0 || longest <= max_side || w == 0 || h == 0 {
        return Scaled { image: std::borrow::Cow::Borrowed(img), sx: 1.0, sy: 1.0 };
    }
    let s = max_side as f64 / longest as f64;
    let nw = ((w as f64 * s).round() as u32).max(1);
    let nh = ((h as f64 * s).round() as u32).max(1);
    let small = resize(img, nw, nh, FilterType::Triangle);
    Scaled { image: std::borrow::Cow::Owned(small), sx: w as f32 / nw as f32, sy: h as f32 / nh as f32 }
}

impl Scaled<'_> {
    /// Maps a keypoint found on the working image to input-image coordinates.
    pub fn to_input(&self, mut k: Keypoint) -> Keypoint {
        if self.sx != 1.0 || self.sy != 1.0 {
            k.x = (k.x + 0.5) * self.sx - 0.5;
            k.y = (k.y + 0.5) * self.sy - 0.5;
            k.size *= 0.5 * (self.sx + self.sy);
        }
        k
    }
}
