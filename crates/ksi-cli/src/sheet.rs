//! Contact sheets: one frame per session side by side, with the instance masks in the class
//! colours underneath, so a reader sees the months at a glance.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use image::{Rgb, RgbImage};
use ksi_core::Session;

/// Blends the class colours of an annotation file over an image.
pub fn overlay(session: &Session, frame: usize) -> Result<RgbImage> {
    let mut img = session.read_image(frame)?;
    if let Some(ann) = session.read_annotations(frame)? {
        let raster = ann.index_raster()?;
        let w = img.width() as usize;
        for (i, &k) in raster.iter().enumerate() {
            if k == 0 {
                continue;
            }
            let c = ann.instances[k as usize - 1].class.colour();
            let p = img.get_pixel_mut((i % w) as u32, (i / w) as u32);
            for (v, cc) in p.0.iter_mut().zip(c) {
                *v = ((*v as u16 * 2 + cc as u16 * 3) / 5) as u8;
            }
        }
    }
    Ok(img)
}

/// Writes a sheet: top row the images, bottom row the masks overlaid; columns are sessions.
/// `tile_width` resizes each tile (0 keeps the image size).
pub fn contact_sheet(sessions: &[PathBuf], frame: usize, tile_width: u32, out: &Path) -> Result<()> {
    let mut tiles = Vec::new();
    for dir in sessions {
        let s = Session::open(dir)?;
        let i = frame.min(s.len().saturating_sub(1));
        anyhow::ensure!(!s.is_empty(), "{}: session has no frames", dir.display());
        let (mut a, mut b) = (s.read_image(i)?, overlay(&s, i)?);
        if tile_width > 0 && tile_width != a.width() {
            let th = (a.height() as u64 * tile_width as u64 / a.width() as u64).max(1) as u32;
            a = image::imageops::resize(&a, tile_width, th, image::imageops::FilterType::Triangle);
            b = image::imageops::resize(&b, tile_width, th, image::imageops::FilterType::Triangle);
        }
        tiles.push((a, b));
    }
    let (tw, th) = (tiles[0].0.width(), tiles[0].0.height());
    let gap = 4;
    let mut sheet = RgbImage::from_pixel(tiles.len() as u32 * (tw + gap) - gap, th * 2 + gap, Rgb([255, 255, 255]));
    for (k, (a, b)) in tiles.iter().enumerate() {
        anyhow::ensure!(a.width() == tw && a.height() == th, "{}: frame size differs from the first session", sessions[k].display());
        image::imageops::replace(&mut sheet, a, (k as u32 * (tw + gap)) as i64, 0);
        image::imageops::replace(&mut sheet, b, (k as u32 * (tw + gap)) as i64, (th + gap) as i64);
    }
    let mut buf = Vec::new();
    sheet.write_to(&mut std::io::Cursor::new(&mut buf), image::ImageFormat::Png).context("encoding the sheet")?;
    ksi_core::io::write_atomic(out, &buf)?;
    Ok(())
}
