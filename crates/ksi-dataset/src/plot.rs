//! PNG plot of [`Stats`]: a grouped bar chart of instances per class (bars, in the class colours
//! from [`Class::colour`]) per month (groups), drawn with the `image` crate only.
//!
//! Layout (so callers and tests know the size): a group per month of six bars of [`BAR_W`]
//! pixels, groups [`GROUP_GAP`] apart, a [`MARGIN_L`] left margin, [`MARGIN_R`] right margin;
//! height [`HEIGHT`]. Labels (month names, the axis maximum, a legend) use a built-in 5x7 bitmap
//! font of digits and capital letters, so no font crate is needed. Text and axes are dark grey,
//! the background white; no class colour is used for anything but its bars and legend swatch.

use std::collections::BTreeSet;
use std::path::Path;

use image::{Rgb, RgbImage};
use ksi_core::Class;

use crate::error::{DatasetError, Result};
use crate::stats::Stats;

/// Bar width in pixels.
pub const BAR_W: u32 = 12;
/// Gap between month groups.
pub const GROUP_GAP: u32 = 24;
/// Left margin (axis labels).
pub const MARGIN_L: u32 = 48;
/// Right margin (legend).
pub const MARGIN_R: u32 = 96;
/// Image height.
pub const HEIGHT: u32 = 240;
const TOP: u32 = 20;
const BOTTOM: u32 = 24;
const INK: Rgb<u8> = Rgb([40, 40, 40]);

/// Months of the chart, in order (those with annotated images or class cells).
fn months(st: &Stats) -> Vec<String> {
    let set: BTreeSet<String> = st.images.keys().cloned().chain(st.cells.keys().map(|(_, m)| m.clone())).collect();
    set.into_iter().collect()
}

/// `(width, height)` of the chart of `st`.
pub fn stats_png_size(st: &Stats) -> (u32, u32) {
    let groups = months(st).len().max(1) as u32;
    (MARGIN_L + groups * (6 * BAR_W + GROUP_GAP) + MARGIN_R, HEIGHT)
}

/// Column bitmaps (bit 0 = top row) of the 5x7 glyphs.
fn glyph(c: char) -> Option<[u8; 5]> {
    Some(match c.to_ascii_uppercase() {
        '0' => [0x3E, 0x51, 0x49, 0x45, 0x3E],
        '1' => [0x00, 0x42, 0x7F, 0x40, 0x00],
        '2' => [0x42, 0x61, 0x51, 0x49, 0x46],
        '3' => [0x21, 0x41, 0x45, 0x4B, 0x31],
        '4' => [0x18, 0x14, 0x12, 0x7F, 0x10],
        '5' => [0x27, 0x45, 0x45, 0x45, 0x39],
        '6' => [0x3C, 0x4A, 0x49, 0x49, 0x30],
        '7' => [0x01, 0x71, 0x09, 0x05, 0x03],
        '8' => [0x36, 0x49, 0x49, 0x49, 0x36],
        '9' => [0x06, 0x49, 0x49, 0x29, 0x1E],
        'A' => [0x7E, 0x11, 0x11, 0x11, 0x7E],
        'B' => [0x7F, 0x49, 0x49, 0x49, 0x36],
        'C' => [0x3E, 0x41, 0x41, 0x41, 0x22],
        'D' => [0x7F, 0x41, 0x41, 0x22, 0x1C],
        'E' => [0x7F, 0x49, 0x49, 0x49, 0x41],
        'F' => [0x7F, 0x09, 0x09, 0x09, 0x01],
        'G' => [0x3E, 0x41, 0x49, 0x49, 0x7A],
        'H' => [0x7F, 0x08, 0x08, 0x08, 0x7F],
        'I' => [0x00, 0x41, 0x7F, 0x41, 0x00],
        'J' => [0x20, 0x40, 0x41, 0x3F, 0x01],
        'K' => [0x7F, 0x08, 0x14, 0x22, 0x41],
        'L' => [0x7F, 0x40, 0x40, 0x40, 0x40],
        'M' => [0x7F, 0x02, 0x0C, 0x02, 0x7F],
        'N' => [0x7F, 0x04, 0x08, 0x10, 0x7F],
        'O' => [0x3E, 0x41, 0x41, 0x41, 0x3E],
        'P' => [0x7F, 0x09, 0x09, 0x09, 0x06],
        'Q' => [0x3E, 0x41, 0x51, 0x21, 0x5E],
        'R' => [0x7F, 0x09, 0x19, 0x29, 0x46],
        'S' => [0x46, 0x49, 0x49, 0x49, 0x31],
        'T' => [0x01, 0x01, 0x7F, 0x01, 0x01],
        'U' => [0x3F, 0x40, 0x40, 0x40, 0x3F],
        'V' => [0x1F, 0x20, 0x40, 0x20, 0x1F],
        'W' => [0x3F, 0x40, 0x38, 0x40, 0x3F],
        'X' => [0x63, 0x14, 0x08, 0x14, 0x63],
        'Y' => [0x07, 0x08, 0x70, 0x08, 0x07],
        'Z' => [0x61, 0x51, 0x49, 0x45, 0x43],
        '-' => [0x08, 0x08, 0x08, 0x08, 0x08],
        _ => return None,
    })
}

fn rect(img: &mut RgbImage, x0: i64, y0: i64, w: i64, h: i64, c: Rgb<u8>) {
    let (iw, ih) = (img.width() as i64, img.height() as i64);
    for y in y0.max(0)..(y0 + h).min(ih) {
        for x in x0.max(0)..(x0 + w).min(iw) {
            img.put_pixel(x as u32, y as u32, c);
        }
    }
}

/// Draws `text` with its top-left corner at (x, y); unknown characters are blanks. Returns the
/// x after the text.
fn text(img: &mut RgbImage, x: i64, y: i64, s: &str, c: Rgb<u8>) -> i64 {
    let mut cx = x;
    for ch in s.chars() {
        if let Some(g) = glyph(ch) {
            for (dx, col) in g.iter().enumerate() {
                for dy in 0..7 {
                    if col >> dy & 1 == 1 {
                        rect(img, cx + dx as i64, y + dy, 1, 1, c);
                    }
                }
            }
        }
        cx += 6;
    }
    cx
}

/// Renders the chart of `st` (size [`stats_png_size`]).
pub fn stats_image(st: &Stats) -> RgbImage {
    let (w, h) = stats_png_size(st);
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let ms = months(st);
    let max = st.cells.values().map(|c| c.instances).max().unwrap_or(0).max(1);
    let base = (h - BOTTOM) as i64;
    let plot_h = (h - BOTTOM - TOP) as f64;
    // Axes.
    rect(&mut img, MARGIN_L as i64 - 4, TOP as i64, 1, plot_h as i64 + 1, INK);
    rect(&mut img, MARGIN_L as i64 - 4, base, (w - MARGIN_L - MARGIN_R) as i64 + 4, 1, INK);
    let label = max.to_string();
    text(&mut img, MARGIN_L as i64 - 8 - 6 * label.len() as i64, TOP as i64 - 3, &label, INK);
    text(&mut img, MARGIN_L as i64 - 14, base - 3, "0", INK);
    rect(&mut img, MARGIN_L as i64 - 7, TOP as i64, 3, 1, INK);
    for (g, m) in ms.iter().enumerate() {
        let gx = (MARGIN_L + g as u32 * (6 * BAR_W + GROUP_GAP)) as i64;
        for c in Class::ALL {
            let n = st.cells.get(&(c, m.clone())).map_or(0, |s| s.instances);
            let bh = ((n as f64 / max as f64) * plot_h).round() as i64;
            let bh = if n > 0 { bh.max(1) } else { 0 };
            rect(&mut img, gx + (c.index() as u32 * BAR_W) as i64, base - bh, BAR_W as i64 - 1, bh, Rgb(c.colour()));
        }
        let short: String = m.chars().take(3).collect();
        text(&mut img, gx + (6 * BAR_W as i64 - 6 * short.chars().count() as i64) / 2, base + 8, &short, INK);
    }
    // Legend.
    let lx = (w - MARGIN_R + 8) as i64;
    for c in Class::ALL {
        let ly = TOP as i64 + 14 * c.index() as i64;
        rect(&mut img, lx, ly, 8, 8, Rgb(c.colour()));
        text(&mut img, lx + 12, ly, c.name(), INK);
    }
    img
}

/// Writes the chart of `st` to `path` as PNG (atomically).
pub fn stats_png(st: &Stats, path: &Path) -> Result<()> {
    let img = stats_image(st);
    let mut bytes = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
        .map_err(|e| DatasetError::io(path, std::io::Error::other(e)))?;
    Ok(ksi_core::io::write_atomic(path, &bytes)?)
}
