//! Image and depth files: PNG/JPEG colour images and 16-bit millimetre depth PNGs, written
//! atomically, read with size checks. Decoding and encoding use the `image` crate.

use std::io::Cursor;
use std::path::Path;

use image::{ImageBuffer, ImageFormat, Luma, RgbImage};

use crate::error::{CoreError, Result};

/// Largest image side accepted before decoding (guards against decompression bombs).
pub const MAX_IMAGE_SIDE: u32 = 16384;

fn image_err(path: &Path, e: impl std::fmt::Display) -> CoreError {
    CoreError::Image { path: path.to_path_buf(), message: e.to_string() }
}

/// Reads width and height from the file header without decoding pixels.
pub fn image_size(path: &Path) -> Result<(u32, u32)> {
    let reader = image::ImageReader::open(path).map_err(|e| CoreError::io(path, e))?;
    let reader = reader.with_guessed_format().map_err(|e| CoreError::io(path, e))?;
    reader.into_dimensions().map_err(|e| image_err(path, e))
}

/// Decodes a colour image to RGB8, rejecting oversize headers before decoding.
pub fn read_rgb(path: &Path) -> Result<RgbImage> {
    let (w, h) = image_size(path)?;
    if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(image_err(path, format!("{w}x{h} exceeds the {MAX_IMAGE_SIDE} px limit")));
    }
    let img = image::open(path).map_err(|e| image_err(path, e))?;
    Ok(img.to_rgb8())
}

/// Encodes RGB8 pixels as PNG or JPEG (by extension) and writes them atomically.
pub fn write_rgb(path: &Path, width: u32, height: u32, rgb: &[u8], jpeg_quality: u8) -> Result<()> {
    let buf: RgbImage = ImageBuffer::from_raw(width, height, rgb.to_vec())
        .ok_or_else(|| image_err(path, format!("{} bytes for {width}x{height} RGB", rgb.len())))?;
    let mut out = Vec::new();
    let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("").to_ascii_lowercase();
    if ext == "jpg" || ext == "jpeg" {
        let enc = image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, jpeg_quality);
        buf.write_with_encoder(enc).map_err(|e| image_err(path, e))?;
    } else {
        buf.write_to(&mut Cursor::new(&mut out), ImageFormat::Png).map_err(|e| image_err(path, e))?;
    }
    crate::io::write_atomic(path, &out)
}

/// A z-depth image in millimetres (0 = no data), row-major.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct DepthImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// Millimetres per pixel, row-major.
    pub mm: Vec<u16>,
}

impl DepthImage {
    /// Depth in metres at (col, row), `None` outside or where no data.
    pub fn metres(&self, col: i64, row: i64) -> Option<f64> {
        if col < 0 || row < 0 || col >= self.width as i64 || row >= self.height as i64 {
            return None;
        }
        let v = self.mm[row as usize * self.width as usize + col as usize];
        (v != 0).then(|| v as f64 / 1000.0)
    }
}

/// Writes a 16-bit grayscale PNG of millimetres atomically.
pub fn write_depth(path: &Path, depth: &DepthImage) -> Result<()> {
    let buf: ImageBuffer<Luma<u16>, Vec<u16>> = ImageBuffer::from_raw(depth.width, depth.height, depth.mm.clone())
        .ok_or_else(|| image_err(path, format!("{} values for {}x{} depth", depth.mm.len(), depth.width, depth.height)))?;
    let mut out = Vec::new();
    buf.write_to(&mut Cursor::new(&mut out), ImageFormat::Png).map_err(|e| image_err(path, e))?;
    crate::io::write_atomic(path, &out)
}

/// Reads a 16-bit millimetre depth PNG; 8-bit or colour files are rejected.
pub fn read_depth(path: &Path) -> Result<DepthImage> {
    let (w, h) = image_size(path)?;
    if w > MAX_IMAGE_SIDE || h > MAX_IMAGE_SIDE {
        return Err(image_err(path, format!("{w}x{h} exceeds the {MAX_IMAGE_SIDE} px limit")));
    }
    let img = image::open(path).map_err(|e| image_err(path, e))?;
    match img {
        image::DynamicImage::ImageLuma16(b) => Ok(DepthImage { width: b.width(), height: b.height(), mm: b.into_raw() }),
        other => Err(image_err(path, format!("depth must be 16-bit grayscale PNG (millimetres), found {:?}", other.color()))),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn depth_round_trip_is_exact() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("d.png");
        let d = DepthImage { width: 3, height: 2, mm: vec![0, 1, 65535, 760, 12000, 5] };
        write_depth(&p, &d).expect("write");
        assert_eq!(read_depth(&p).expect("read"), d);
        assert_eq!(d.metres(1, 1), Some(12.0));
        assert_eq!(d.metres(0, 0), None);
    }

    #[test]
    fn rgb_png_round_trip_and_size() {
        let dir = tempfile::tempdir().expect("tmp");
        let p = dir.path().join("c.png");
        let px: Vec<u8> = (0..4 * 3 * 3).map(|i| i as u8).collect();
        write_rgb(&p, 4, 3, &px, 90).expect("write");
        assert_eq!(image_size(&p).expect("size"), (4, 3));
        assert_eq!(read_rgb(&p).expect("read").into_raw(), px);
        assert!(read_depth(&p).is_err());
    }
}
