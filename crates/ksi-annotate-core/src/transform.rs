//! View transforms between image pixels (continuous convention) and screen points.
//!
//! `screen = zoom * image + pan`. [`ScreenFromImage`] maps image -> screen, [`ImageFromScreen`]
//! the other way; each has `inverse()`. Screen units are whatever the GUI uses (egui points),
//! with y down like the image.

/// Smallest allowed zoom (screen units per image pixel).
pub const MIN_ZOOM: f64 = 1.0 / 64.0;
/// Largest allowed zoom.
pub const MAX_ZOOM: f64 = 256.0;

/// Image -> screen: `screen = zoom * image + pan`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScreenFromImage {
    /// Screen units per image pixel, in `[MIN_ZOOM, MAX_ZOOM]`.
    pub zoom: f64,
    /// Screen position of the image's top-left corner (image point (0, 0)).
    pub pan: [f64; 2],
}

/// Screen -> image: `image = (screen - pan) / zoom` (the inverse of a [`ScreenFromImage`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImageFromScreen {
    zoom: f64,
    pan: [f64; 2],
}

impl Default for ScreenFromImage {
    fn default() -> Self {
        Self::IDENTITY
    }
}

impl ScreenFromImage {
    /// Zoom 1, no pan.
    pub const IDENTITY: Self = Self { zoom: 1.0, pan: [0.0, 0.0] };

    /// A transform with the zoom clamped to `[MIN_ZOOM, MAX_ZOOM]`.
    pub fn new(zoom: f64, pan: [f64; 2]) -> Self {
        Self { zoom: clamp_zoom(zoom), pan }
    }

    /// The largest zoom showing the whole `image` (w, h) inside `view` (w, h), centred.
    pub fn fit(image: [f64; 2], view: [f64; 2]) -> Self {
        let zoom = clamp_zoom((view[0] / image[0].max(1e-9)).min(view[1] / image[1].max(1e-9)));
        let pan = [(view[0] - zoom * image[0]) / 2.0, (view[1] - zoom * image[1]) / 2.0];
        Self { zoom, pan }
    }

    /// Screen point of image point `p`.
    pub fn apply(&self, p: [f64; 2]) -> [f64; 2] {
        [self.zoom * p[0] + self.pan[0], self.zoom * p[1] + self.pan[1]]
    }

    /// Screen length of an image length (brush radius, handle size).
    pub fn scale_len(&self, image_len: f64) -> f64 {
        self.zoom * image_len
    }

    /// The inverse transform.
    pub fn inverse(&self) -> ImageFromScreen {
        ImageFromScreen { zoom: self.zoom, pan: self.pan }
    }

    /// Pans by a screen-space delta (mouse drag).
    pub fn pan_by(&self, delta: [f64; 2]) -> Self {
        Self { zoom: self.zoom, pan: [self.pan[0] + delta[0], self.pan[1] + delta[1]] }
    }

    /// Multiplies the zoom by `factor` (clamped) keeping the image point under screen point
    /// `cursor` where it is.
    pub fn zoom_about(&self, cursor: [f64; 2], factor: f64) -> Self {
        let fixed = self.inverse().apply(cursor);
        let zoom = clamp_zoom(self.zoom * factor);
        Self { zoom, pan: [cursor[0] - zoom * fixed[0], cursor[1] - zoom * fixed[1]] }
    }
}

impl ImageFromScreen {
    /// Image point (continuous convention) under screen point `s`.
    pub fn apply(&self, s: [f64; 2]) -> [f64; 2] {
        [(s[0] - self.pan[0]) / self.zoom, (s[1] - self.pan[1]) / self.zoom]
    }

    /// Image length of a screen length.
    pub fn scale_len(&self, screen_len: f64) -> f64 {
        screen_len / self.zoom
    }

    /// The pixel `(col, row)` under screen point `s`, `None` outside a `width` x `height` image.
    pub fn pixel(&self, s: [f64; 2], width: u32, height: u32) -> Option<(u32, u32)> {
        let [x, y] = self.apply(s);
        let (c, r) = (x.floor(), y.floor());
        (c >= 0.0 && r >= 0.0 && c < width as f64 && r < height as f64).then_some((c as u32, r as u32))
    }

    /// The inverse transform.
    pub fn inverse(&self) -> ScreenFromImage {
        ScreenFromImage { zoom: self.zoom, pan: self.pan }
    }
}

fn clamp_zoom(z: f64) -> f64 {
    if z.is_finite() { z.clamp(MIN_ZOOM, MAX_ZOOM) } else { 1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 2], b: [f64; 2]) -> bool {
        (a[0] - b[0]).abs() < 1e-9 && (a[1] - b[1]).abs() < 1e-9
    }

    #[test]
    fn round_trips() {
        let t = ScreenFromImage::new(2.5, [13.0, -7.25]);
        for p in [[0.0, 0.0], [639.5, 359.5], [-3.0, 12.125], [1e4, -1e3]] {
            assert!(close(t.inverse().apply(t.apply(p)), p), "{p:?}");
            assert!(close(t.apply(t.inverse().apply(p)), p), "{p:?}");
        }
        assert_eq!(t.inverse().inverse(), t);
        assert_eq!(t.apply([0.0, 0.0]), [13.0, -7.25]);
        assert_eq!(t.apply([2.0, 4.0]), [18.0, 2.75]);
        assert!((t.inverse().scale_len(t.scale_len(3.0)) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn zoom_about_cursor_keeps_the_point_fixed() {
        let mut t = ScreenFromImage::new(1.0, [40.0, 20.0]);
        let cursor = [317.0, 181.5];
        let fixed = t.inverse().apply(cursor);
        for f in [1.1, 1.1, 2.0, 0.3, 10.0, 1e6, 1e-9] {
            t = t.zoom_about(cursor, f);
            assert!(close(t.inverse().apply(cursor), fixed), "{f}: {:?} vs {fixed:?}", t.inverse().apply(cursor));
            assert!((MIN_ZOOM..=MAX_ZOOM).contains(&t.zoom));
        }
        let p = t.pan_by([5.0, -5.0]);
        assert!(close(p.apply(fixed), [cursor[0] + 5.0, cursor[1] - 5.0]));
    }

    #[test]
    fn fit_and_pixel_lookup() {
        let t = ScreenFromImage::fit([640.0, 360.0], [1280.0, 1000.0]);
        assert_eq!(t.zoom, 2.0);
        assert!(close(t.apply([0.0, 0.0]), [0.0, 140.0]));
        assert!(close(t.apply([640.0, 360.0]), [1280.0, 860.0]));
        let inv = t.inverse();
        assert_eq!(inv.pixel([0.5, 140.5], 640, 360), Some((0, 0)));
        assert_eq!(inv.pixel([3.9, 143.9], 640, 360), Some((1, 1)));
        assert_eq!(inv.pixel([0.5, 139.5], 640, 360), None);
        assert_eq!(inv.pixel([1280.0, 500.0], 640, 360), None);
    }
}
