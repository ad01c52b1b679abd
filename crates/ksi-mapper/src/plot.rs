//! Minimal PNG drawing for the report: lines, dots and filled boxes on an `image::RgbImage`,
//! with a world-to-pixel mapping. Hand-written (Bresenham and a disc stamp): three figures do
//! not justify a plotting crate with a font stack; labels go in the HTML captions.

use image::{Rgb, RgbImage};

/// A canvas with data bounds mapped to its inner area (y up).
pub struct Canvas {
    /// The pixels.
    pub img: RgbImage,
    x0: f64,
    x1: f64,
    y0: f64,
    y1: f64,
    margin: f64,
}

impl Canvas {
    /// White canvas of `w` x `h` pixels showing data `x0..x1`, `y0..y1`. With `equal`, the
    /// bounds grow so one unit has the same length on both axes.
    pub fn new(w: u32, h: u32, mut x0: f64, mut x1: f64, mut y0: f64, mut y1: f64, equal: bool) -> Self {
        if x1 - x0 < 1e-9 {
            x1 = x0 + 1.0;
        }
        if y1 - y0 < 1e-9 {
            y1 = y0 + 1.0;
        }
        let margin = 30.0;
        if equal {
            let (iw, ih) = (w as f64 - 2.0 * margin, h as f64 - 2.0 * margin);
            let s = ((x1 - x0) / iw).max((y1 - y0) / ih);
            let (cx, cy) = ((x0 + x1) / 2.0, (y0 + y1) / 2.0);
            (x0, x1, y0, y1) = (cx - s * iw / 2.0, cx + s * iw / 2.0, cy - s * ih / 2.0, cy + s * ih / 2.0);
        }
        Self { img: RgbImage::from_pixel(w, h, Rgb([255, 255, 255])), x0, x1, y0, y1, margin }
    }

    /// Data to pixel coordinates.
    pub fn to_px(&self, x: f64, y: f64) -> (f64, f64) {
        let (w, h) = (self.img.width() as f64, self.img.height() as f64);
        let px = self.margin + (x - self.x0) / (self.x1 - self.x0) * (w - 2.0 * self.margin);
        let py = h - self.margin - (y - self.y0) / (self.y1 - self.y0) * (h - 2.0 * self.margin);
        (px, py)
    }

    /// A line in data coordinates.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), c: [u8; 3], width: i64) {
        let (pa, pb) = (self.to_px(a.0, a.1), self.to_px(b.0, b.1));
        line_px(&mut self.img, pa, pb, c, width);
    }

    /// A dot in data coordinates.
    pub fn dot(&mut self, p: (f64, f64), r: i64, c: [u8; 3]) {
        let q = self.to_px(p.0, p.1);
        disc(&mut self.img, q.0.round() as i64, q.1.round() as i64, r, c);
    }

    /// The frame around the data area and light grid lines every `step` data units.
    pub fn axes(&mut self, xstep: f64, ystep: f64) {
        let grey = [220, 220, 220];
        if xstep > 0.0 {
            let mut x = (self.x0 / xstep).ceil() * xstep;
            while x <= self.x1 {
                self.line((x, self.y0), (x, self.y1), grey, 1);
                x += xstep;
            }
        }
        if ystep > 0.0 {
            let mut y = (self.y0 / ystep).ceil() * ystep;
            while y <= self.y1 {
                self.line((self.x0, y), (self.x1, y), grey, 1);
                y += ystep;
            }
        }
        let k = [0, 0, 0];
        let (x0, x1, y0, y1) = (self.x0, self.x1, self.y0, self.y1);
        self.line((x0, y0), (x1, y0), k, 1);
        self.line((x0, y1), (x1, y1), k, 1);
        self.line((x0, y0), (x0, y1), k, 1);
        self.line((x1, y0), (x1, y1), k, 1);
    }
}

/// A filled disc of radius `r` pixels.
pub fn disc(img: &mut RgbImage, cx: i64, cy: i64, r: i64, c: [u8; 3]) {
    for dy in -r..=r {
        for dx in -r..=r {
            if dx * dx + dy * dy <= r * r {
                put(img, cx + dx, cy + dy, c);
            }
        }
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, Rgb(c));
    }
}

/// A line between pixel positions, `width` pixels thick (Bresenham with a square brush).
pub fn line_px(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), c: [u8; 3], width: i64) {
    if !(a.0.is_finite() && a.1.is_finite() && b.0.is_finite() && b.1.is_finite()) {
        return;
    }
    let (mut x0, mut y0, x1, y1) = (a.0.round() as i64, a.1.round() as i64, b.0.round() as i64, b.1.round() as i64);
    let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
    let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let mut err = dx + dy;
    let h = (width - 1) / 2;
    for _ in 0..=(dx - dy).min(100_000) {
        for oy in -h..=(width - 1 - h) {
            for ox in -h..=(width - 1 - h) {
                put(img, x0 + ox, y0 + oy, c);
            }
        }
        if x0 == x1 && y0 == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x0 += sx;
        }
        if e2 <= dx {
            err += dx;
            y0 += sy;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_and_dots_land_where_the_mapping_says() {
        let mut c = Canvas::new(200, 100, 0.0, 10.0, 0.0, 5.0, false);
        c.line((0.0, 0.0), (10.0, 5.0), [255, 0, 0], 1);
        let (px, py) = c.to_px(5.0, 2.5);
        assert_eq!(c.img.get_pixel(px.round() as u32, py.round() as u32).0, [255, 0, 0]);
        c.dot((2.0, 4.0), 2, [0, 0, 255]);
        let (qx, qy) = c.to_px(2.0, 4.0);
        assert_eq!(c.img.get_pixel(qx as u32, qy as u32).0, [0, 0, 255]);
        assert_eq!(c.img.get_pixel(0, 0).0, [255, 255, 255]);
    }
}
