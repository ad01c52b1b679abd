//! What the encoder network sees of an instance: the three input variants measured side by side.
//!
//! Takes one instance mask (decoded into its bounding box, [`CroppedMask`]) and, for the image
//! variant, the grey frame it was drawn on; gives the network input `channels() x side() x
//! side()` (row-major, channel-major), the same values at training and at inference:
//! - [`InputVariant::FullMask`] (the paper's): the full-image mask, area coverage resampled to
//!   128 x 128 ([`ksi_semantic::downsample_area_cropped`]); 1 channel. Position and size are in
//!   the grid, the shape at low resolution.
//! - [`InputVariant::MaskCrop`]: the mask's bounding box stretched to 32 x 32 (the shape at
//!   full resolution, independent of where the instance is), plus its normalised box
//!   (centre x, centre y, width, height as fractions of the image) as four constant planes; 5 ch.
//! - [`InputVariant::MaskImageCrop`]: as `MaskCrop`, plus the grey patch of the same box on the
//!   mask's pixels, standardised (zero mean, unit deviation over the mask; 0 off the mask) so
//!   lighting and month change it little; 6 channels.
//!
//! Constant planes keep the ONNX graph a single-input `Conv`/`Relu`/`Flatten`/`Gemm` chain that
//! `OnnxMaskEncoder` and any runtime load unchanged.

use ksi_core::CroppedMask;
use ksi_semantic::{ENCODER_SIDE, downsample_area_cropped};

use crate::{EncoderError, Result};

/// Side of the crop grid of the crop variants.
pub const CROP_SIDE: usize = 32;

/// The input an encoder is trained on and run with (recorded as `ksi.input_variant`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum InputVariant {
    /// The paper's full-image mask at 128 x 128.
    #[default]
    FullMask,
    /// The mask's box at 32 x 32 plus the normalised box.
    MaskCrop,
    /// The mask's box and the grey patch under it at 32 x 32, plus the normalised box.
    MaskImageCrop,
}

impl InputVariant {
    /// All variants, in table order.
    pub const ALL: [InputVariant; 3] = [InputVariant::FullMask, InputVariant::MaskCrop, InputVariant::MaskImageCrop];

    /// Side of the square input grid.
    pub fn side(self) -> usize {
        match self {
            Self::FullMask => ENCODER_SIDE as usize,
            Self::MaskCrop | Self::MaskImageCrop => CROP_SIDE,
        }
    }
    /// Input channels.
    pub fn channels(self) -> usize {
        match self {
            Self::FullMask => 1,
            Self::MaskCrop => 5,
            Self::MaskImageCrop => 6,
        }
    }
    /// Values of one input (`channels x side x side`).
    pub fn input_len(self) -> usize {
        self.channels() * self.side() * self.side()
    }
    /// Whether the variant reads the image.
    pub fn uses_image(self) -> bool {
        self == Self::MaskImageCrop
    }
    /// Name used on the command line and in the metadata.
    pub fn name(self) -> &'static str {
        match self {
            Self::FullMask => "full-mask",
            Self::MaskCrop => "mask-crop",
            Self::MaskImageCrop => "mask-image-crop",
        }
    }
    /// One-line description of the input convention (the `ksi.input` metadata).
    pub fn describe(self) -> String {
        match self {
            Self::FullMask => "full-image instance mask, area coverage resampled to 128x128, values 0..1".into(),
            Self::MaskCrop => format!(
                "channel 0: the mask's bounding box, area coverage resampled to {CROP_SIDE}x{CROP_SIDE}; channels 1-4: constant planes \
                 of the box centre x, centre y, width, height as fractions of the image"
            ),
            Self::MaskImageCrop => format!(
                "channel 0: the mask's bounding box, area coverage resampled to {CROP_SIDE}x{CROP_SIDE}; channel 1: the grey image in that \
                 box, area-resampled, standardised over the mask (zero mean, unit deviation, 0 off the mask); channels 2-5: constant \
                 planes of the box centre x, centre y, width, height as fractions of the image"
            ),
        }
    }
    /// Parses [`name`](InputVariant::name).
    pub fn parse(s: &str) -> Result<Self> {
        Self::ALL.into_iter().find(|v| v.name() == s).ok_or_else(|| EncoderError::Option {
            name: "input",
            message: format!("unknown input variant `{s}` (known: full-mask, mask-crop, mask-image-crop)"),
        })
    }
}

/// A grey frame borrowed as `(width, height, row-major pixels)`.
pub type GreyFrame<'a> = (u32, u32, &'a [u8]);

/// The network input of one instance (`variant.input_len()` values).
pub fn prepare_input(variant: InputVariant, mask: &CroppedMask, image: Option<GreyFrame<'_>>) -> Result<Vec<f32>> {
    let mut out = Vec::with_capacity(variant.input_len());
    prepare_into(variant, mask, image, &mut out)?;
    Ok(out)
}

/// [`prepare_input`] appended to `out`.
pub fn prepare_into(variant: InputVariant, mask: &CroppedMask, image: Option<GreyFrame<'_>>, out: &mut Vec<f32>) -> Result<()> {
    let side = variant.side();
    if variant == InputVariant::FullMask {
        out.extend(downsample_area_cropped(mask, ENCODER_SIDE, ENCODER_SIDE)?.0);
        return Ok(());
    }
    let (cw, ch) = (mask.mask.width(), mask.mask.height());
    let (fw, fh) = (mask.full_width.max(1) as f32, mask.full_height.max(1) as f32);
    let cells = side * side;
    let coverage = if cw == 0 || ch == 0 {
        vec![0f32; cells]
    } else {
        // The crop as its own "image", so the grid spans exactly the box.
        let own = CroppedMask { x0: 0, y0: 0, full_width: cw, full_height: ch, mask: mask.mask.clone() };
        downsample_area_cropped(&own, side as u32, side as u32)?.0
    };
    out.extend_from_slice(&coverage);
    if variant == InputVariant::MaskImageCrop {
        let (iw, ih, px) = image.ok_or_else(|| EncoderError::Option {
            name: "image",
            message: "the mask-image-crop encoder needs the grey image around each mask".into(),
        })?;
        if iw != mask.full_width || ih != mask.full_height || px.len() != iw as usize * ih as usize {
            return Err(EncoderError::Shape {
                what: format!("grey image for a {}x{} mask: pixels ({}x{} given)", mask.full_width, mask.full_height, iw, ih),
                expected: mask.full_width as usize * mask.full_height as usize,
                got: px.len(),
            });
        }
        out.extend(grey_patch(mask, px, iw as usize, &coverage, side));
    }
    let box_planes = [(mask.x0 as f32 + cw as f32 * 0.5) / fw, (mask.y0 as f32 + ch as f32 * 0.5) / fh, cw as f32 / fw, ch as f32 / fh];
    for v in box_planes {
        out.extend(std::iter::repeat_n(v, cells));
    }
    Ok(())
}

/// Grey values of the mask's box, area-averaged per cell of a `side` x `side` grid, standardised
/// over the cells the mask covers (weighted by coverage); 0 where coverage is 0.
fn grey_patch(mask: &CroppedMask, px: &[u8], stride: usize, coverage: &[f32], side: usize) -> Vec<f32> {
    let (cw, ch) = (mask.mask.width() as usize, mask.mask.height() as usize);
    let mut grid = vec![0f32; side * side];
    if cw == 0 || ch == 0 {
        return grid;
    }
    let (x0, y0) = (mask.x0 as usize, mask.y0 as usize);
    for gy in 0..side {
        let (ya, yb) = (gy * ch / side, ((gy + 1) * ch).div_ceil(side).max(gy * ch / side + 1).min(ch));
        for gx in 0..side {
            let (xa, xb) = (gx * cw / side, ((gx + 1) * cw).div_ceil(side).max(gx * cw / side + 1).min(cw));
            let (mut sum, mut n) = (0f32, 0f32);
            for y in ya..yb {
                let row = &px[(y0 + y) * stride + x0..(y0 + y) * stride + x0 + cw];
                for &p in &row[xa..xb] {
                    sum += p as f32;
                    n += 1.0;
                }
            }
            grid[gy * side + gx] = if n > 0.0 { sum / n / 255.0 } else { 0.0 };
        }
    }
    let wsum: f32 = coverage.iter().sum();
    if wsum <= 0.0 {
        return vec![0f32; side * side];
    }
    let mean = grid.iter().zip(coverage).map(|(g, w)| g * w).sum::<f32>() / wsum;
    let var = grid.iter().zip(coverage).map(|(g, w)| w * (g - mean).powi(2)).sum::<f32>() / wsum;
    // One grey level keeps a flat patch (a dark trunk under the canopy) from being amplified
    // into noise, small enough that another month's light (a patch half as bright) changes the
    // standardised values by under 0.05 (0.02 changed them by up to 0.16).
    let inv = 1.0 / (var.sqrt() + 1.0 / 255.0);
    grid.iter().zip(coverage).map(|(g, &w)| if w > 0.0 { (g - mean) * inv } else { 0.0 }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use ksi_core::Mask;

    fn bar(w: u32, h: u32, x0: u32, x1: u32, y0: u32, y1: u32) -> CroppedMask {
        let mut m = Mask::new(w, h);
        for y in y0..y1 {
            for x in x0..x1 {
                m.set(x as i64, y as i64, true);
            }
        }
        CroppedMask::from_mask(&m)
    }

    #[test]
    fn crop_input_is_independent_of_position_except_the_box_planes() {
        let a = prepare_input(InputVariant::MaskCrop, &bar(200, 100, 10, 20, 5, 85), None).expect("a");
        let b = prepare_input(InputVariant::MaskCrop, &bar(200, 100, 150, 160, 12, 92), None).expect("b");
        assert_eq!(a.len(), InputVariant::MaskCrop.input_len());
        let cells = CROP_SIDE * CROP_SIDE;
        // Same shape, other place: the coverage channel is identical, the box centre differs.
        assert_eq!(a[..cells], b[..cells]);
        assert!(a[..cells].iter().all(|&v| (v - 1.0).abs() < 1e-6), "a full box covers every cell");
        assert!((a[cells] - 15.0 / 200.0).abs() < 1e-6, "centre x {}", a[cells]);
        assert!((b[cells] - 155.0 / 200.0).abs() < 1e-6);
        assert!((a[4 * cells] - 0.8).abs() < 1e-6, "height fraction {}", a[4 * cells]);
    }

    #[test]
    fn image_variant_standardises_the_patch_and_needs_the_image() {
        let m = bar(64, 48, 8, 40, 4, 44);
        let e = prepare_input(InputVariant::MaskImageCrop, &m, None).expect_err("no image");
        assert!(e.to_string().contains("grey image"), "{e}");
        // A horizontal ramp: brighter to the right.
        let px: Vec<u8> = (0..48).flat_map(|_| (0..64u32).map(|x| (x * 4) as u8)).collect();
        let v = prepare_input(InputVariant::MaskImageCrop, &m, Some((64, 48, &px))).expect("image");
        let cells = CROP_SIDE * CROP_SIDE;
        let g = &v[cells..2 * cells];
        let mean: f32 = g.iter().sum::<f32>() / cells as f32;
        assert!(mean.abs() < 1e-3, "mean {mean}");
        assert!(g[CROP_SIDE - 1] > 1.0 && g[0] < -1.0, "ramp kept: {} .. {}", g[0], g[CROP_SIDE - 1]);
        // The same ramp twice as bright (another month's light) gives the same channel.
        let px2: Vec<u8> = px.iter().map(|&p| p / 2).collect();
        let v2 = prepare_input(InputVariant::MaskImageCrop, &m, Some((64, 48, &px2))).expect("image");
        let diff = g.iter().zip(&v2[cells..2 * cells]).map(|(a, b)| (a - b).abs()).fold(0f32, f32::max);
        assert!(diff < 0.1, "max diff {diff}");
        let e = prepare_input(InputVariant::MaskImageCrop, &m, Some((32, 48, &px))).expect_err("size");
        assert!(e.to_string().contains("32x48"), "{e}");
    }

    #[test]
    fn full_mask_is_the_papers_grid() {
        let m = bar(256, 144, 30, 50, 10, 100);
        let v = prepare_input(InputVariant::FullMask, &m, None).expect("full");
        assert_eq!(v, ksi_semantic::downsample_area(&m.to_full(), 128, 128).expect("grid"));
        assert_eq!(InputVariant::parse("mask-crop").expect("parse"), InputVariant::MaskCrop);
        assert!(InputVariant::parse("crop").is_err());
    }
}
