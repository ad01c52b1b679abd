//! Binary instance masks, COCO RLE and polygons with holes.
//!
//! Takes masks as rasters, RLE or polygons and converts between them. RLE encoding and the COCO
//! counts-string compression come from `hotcoco` (a pycocotools-compatible crate), so our strings
//! are byte-identical to pycocotools'. Polygon filling is written here because its pixel rule must
//! match the one documented below and COCO's own `frPyObjects` rule (5x upsampling) does not
//! handle holes.
//!
//! Polygon coordinates use the COCO/labelme continuous convention: (0, 0) is the top-left corner of
//! the image and pixel (col, row) covers [col, col+1) x [row, row+1). A pixel belongs to a polygon
//! when its centre (col + 0.5, row + 0.5) is inside (even-odd over the outer ring and its holes).
//! Keypoints use OpenCV's pixel-centre convention, so keypoint (u, v) falls in pixel
//! (round(u), round(v)).

use serde::{Deserialize, Serialize};

use crate::error::{CoreError, Result};

/// A binary mask of `width` x `height` pixels, stored row-major, one byte per pixel (0 or 1).
#[derive(Clone, PartialEq, Eq)]
pub struct Mask {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl std::fmt::Debug for Mask {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Mask({}x{}, area {})", self.width, self.height, self.area())
    }
}

impl Mask {
    /// An empty mask.
    pub fn new(width: u32, height: u32) -> Self {
        Self { width, height, data: vec![0; width as usize * height as usize] }
    }

    /// Wraps row-major bytes (nonzero = foreground).
    pub fn from_raw(width: u32, height: u32, data: Vec<u8>) -> Result<Self> {
        if data.len() != width as usize * height as usize {
            return Err(CoreError::Mask(format!("{} bytes for a {width}x{height} mask", data.len())));
        }
        let data = data.into_iter().map(|v| (v != 0) as u8).collect();
        Ok(Self { width, height, data })
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Row-major 0/1 bytes.
    pub fn as_raw(&self) -> &[u8] {
        &self.data
    }

    /// Whether pixel (col, row) is set; false outside the mask.
    pub fn get(&self, col: i64, row: i64) -> bool {
        if col < 0 || row < 0 || col >= self.width as i64 || row >= self.height as i64 {
            return false;
        }
        self.data[row as usize * self.width as usize + col as usize] != 0
    }

    /// Sets pixel (col, row); ignored outside the mask.
    pub fn set(&mut self, col: i64, row: i64, value: bool) {
        if col >= 0 && row >= 0 && col < self.width as i64 && row < self.height as i64 {
            self.data[row as usize * self.width as usize + col as usize] = value as u8;
        }
    }

    /// Number of foreground pixels.
    pub fn area(&self) -> u64 {
        self.data.iter().map(|&v| v as u64).sum()
    }

    /// Tight bounding box `[x, y, w, h]` in the continuous convention (COCO bbox), `None` if empty.
    pub fn bbox(&self) -> Option<[f64; 4]> {
        let w = self.width as usize;
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0usize, 0usize);
        for (i, &v) in self.data.iter().enumerate() {
            if v != 0 {
                let (x, y) = (i % w, i / w);
                x0 = x0.min(x);
                y0 = y0.min(y);
                x1 = x1.max(x);
                y1 = y1.max(y);
            }
        }
        (x0 != usize::MAX).then(|| [x0 as f64, y0 as f64, (x1 - x0 + 1) as f64, (y1 - y0 + 1) as f64])
    }

    /// Intersection over union with a mask of the same size (0 when both are empty).
    pub fn iou(&self, other: &Mask) -> Result<f64> {
        self.same_size(other)?;
        let (mut inter, mut uni) = (0u64, 0u64);
        for (a, b) in self.data.iter().zip(&other.data) {
            inter += (a & b) as u64;
            uni += (a | b) as u64;
        }
        Ok(if uni == 0 { 0.0 } else { inter as f64 / uni as f64 })
    }

    /// Sets every pixel that is set in `other`.
    pub fn union_with(&mut self, other: &Mask) -> Result<()> {
        self.same_size(other)?;
        for (a, b) in self.data.iter_mut().zip(&other.data) {
            *a |= b;
        }
        Ok(())
    }

    /// Clears every pixel that is set in `other`.
    pub fn subtract(&mut self, other: &Mask) -> Result<()> {
        self.same_size(other)?;
        for (a, b) in self.data.iter_mut().zip(&other.data) {
            *a &= 1 - b;
        }
        Ok(())
    }

    fn same_size(&self, other: &Mask) -> Result<()> {
        if (self.width, self.height) != (other.width, other.height) {
            return Err(CoreError::Mask(format!("size mismatch: {}x{} vs {}x{}", self.width, self.height, other.width, other.height)));
        }
        Ok(())
    }

    /// Column-major bytes, the order COCO RLE runs over.
    fn column_major(&self) -> Vec<u8> {
        let (w, h) = (self.width as usize, self.height as usize);
        let mut out = vec![0u8; w * h];
        for y in 0..h {
            for x in 0..w {
                out[x * h + y] = self.data[y * w + x];
            }
        }
        out
    }

    /// COCO compressed RLE of this mask.
    pub fn to_rle(&self) -> CocoRle {
        // Sizes come from a valid Mask, so hotcoco's length check cannot fail; fall back to an
        // all-background RLE rather than panicking if it ever did.
        let rle = hotcoco::mask::encode(&self.column_major(), self.height, self.width).unwrap_or_else(|_| hotcoco::types::Rle {
            h: self.height,
            w: self.width,
            counts: vec![self.width * self.height],
        });
        CocoRle { size: [self.height, self.width], counts: hotcoco::mask::rle_to_string(&rle) }
    }

    /// Run counts (uncompressed COCO RLE, column-major, starting with background).
    pub fn to_rle_counts(&self) -> Vec<u32> {
        let col = self.column_major();
        let mut counts = Vec::new();
        let (mut cur, mut run) = (0u8, 0u32);
        for v in col {
            if v != cur {
                counts.push(run);
                run = 0;
                cur = v;
            }
            run += 1;
        }
        counts.push(run);
        counts
    }

    /// Mask from uncompressed COCO RLE counts.
    pub fn from_rle_counts(counts: &[u32], width: u32, height: u32) -> Result<Mask> {
        let total: u64 = counts.iter().map(|&c| c as u64).sum();
        if total != width as u64 * height as u64 {
            return Err(CoreError::Mask(format!("RLE counts sum to {total}, expected {width}x{height}")));
        }
        let (w, h) = (width as usize, height as usize);
        let mut m = Mask::new(width, height);
        let mut i = 0usize;
        for (k, &c) in counts.iter().enumerate() {
            if k % 2 == 1 {
                for j in i..i + c as usize {
                    let (x, y) = (j / h, j % h);
                    m.data[y * w + x] = 1;
                }
            }
            i += c as usize;
        }
        Ok(m)
    }
}

/// Compresses uncompressed COCO run counts (column-major, starting with background) into the
/// pycocotools counts string.
pub fn rle_counts_to_string(counts: &[u32], height: u32, width: u32) -> String {
    hotcoco::mask::rle_to_string(&hotcoco::types::Rle { h: height, w: width, counts: counts.to_vec() })
}

/// COCO compressed RLE: `size` is `[height, width]`, `counts` the LEB128-like string.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct CocoRle {
    /// `[height, width]`, as in COCO.
    pub size: [u32; 2],
    /// Compressed counts string.
    pub counts: String,
}

impl CocoRle {
    /// Decodes to a raster, checking that the runs cover exactly `size`.
    pub fn decode(&self) -> Result<Mask> {
        let [h, w] = self.size;
        let rle = hotcoco::mask::rle_from_string(&self.counts, h, w).map_err(|e| CoreError::Mask(format!("bad RLE counts string: {e}")))?;
        Mask::from_rle_counts(&rle.counts, w, h)
    }
}

/// A polygon with holes in continuous pixel coordinates (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Polygon {
    /// Outer ring, vertices `[x, y]`, not repeated at the end.
    pub outer: Vec<[f64; 2]>,
    /// Hole rings.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub holes: Vec<Vec<[f64; 2]>>,
}

impl Polygon {
    /// Even-odd fill of this polygon (outer ring and holes) into a new mask.
    pub fn rasterize(&self, width: u32, height: u32) -> Mask {
        let mut m = Mask::new(width, height);
        let rings: Vec<&[[f64; 2]]> = std::iter::once(self.outer.as_slice()).chain(self.holes.iter().map(|h| h.as_slice())).collect();
        fill_rings(&mut m, &rings);
        m
    }
}

/// Union of the even-odd fills of several polygons (multi-part instances).
pub fn rasterize_polygons(polys: &[Polygon], width: u32, height: u32) -> Mask {
    let mut m = Mask::new(width, height);
    for p in polys {
        let part = p.rasterize(width, height);
        for (a, b) in m.data.iter_mut().zip(&part.data) {
            *a |= b;
        }
    }
    m
}

/// Scanline even-odd fill at pixel centres.
fn fill_rings(m: &mut Mask, rings: &[&[[f64; 2]]]) {
    let (w, h) = (m.width as usize, m.height as usize);
    let mut xs: Vec<f64> = Vec::new();
    for row in 0..h {
        let y = row as f64 + 0.5;
        xs.clear();
        for ring in rings {
            let n = ring.len();
            if n < 3 {
                continue;
            }
            for i in 0..n {
                let [x0, y0] = ring[i];
                let [x1, y1] = ring[(i + 1) % n];
                if (y0 <= y && y1 > y) || (y1 <= y && y0 > y) {
                    xs.push(x0 + (y - y0) / (y1 - y0) * (x1 - x0));
                }
            }
        }
        xs.sort_by(|a, b| a.total_cmp(b));
        for pair in xs.chunks_exact(2) {
            // Pixel col is inside when col + 0.5 lies in [pair[0], pair[1]).
            let c0 = (pair[0] - 0.5).ceil().max(0.0) as usize;
            let c1 = ((pair[1] - 0.5).ceil().min(w as f64)).max(0.0) as usize;
            for col in c0..c1.min(w) {
                m.data[row * w + col] = 1;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(x0: f64, y0: f64, x1: f64, y1: f64) -> Vec<[f64; 2]> {
        vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
    }

    #[test]
    fn polygon_with_hole_fills_ring_only() {
        let p = Polygon { outer: square(2.0, 2.0, 12.0, 12.0), holes: vec![square(5.0, 5.0, 9.0, 9.0)] };
        let m = p.rasterize(16, 16);
        assert_eq!(m.area(), 100 - 16);
        assert!(m.get(2, 2) && m.get(11, 11) && !m.get(12, 12) && !m.get(6, 6));
        assert_eq!(m.bbox(), Some([2.0, 2.0, 10.0, 10.0]));
    }

    #[test]
    fn rle_round_trip_matches_counts() {
        let mut m = Mask::new(7, 5);
        for (c, r) in [(0, 0), (1, 0), (3, 2), (6, 4), (6, 3)] {
            m.set(c, r, true);
        }
        let rle = m.to_rle();
        assert_eq!(rle.size, [5, 7]);
        assert_eq!(rle.decode().expect("decode"), m);
        let counts = m.to_rle_counts();
        assert_eq!(counts.iter().sum::<u32>(), 35);
        // Column-major: pixel (0,0) is set, so the first background run is empty.
        assert_eq!(counts[0], 0);
        assert_eq!(Mask::from_rle_counts(&counts, 7, 5).expect("counts"), m);
    }

    #[test]
    fn known_pycocotools_string() {
        // pycocotools: encode(asfortranarray(ones((2,2),uint8)))['counts'] == b'04'
        let m = Mask::from_raw(2, 2, vec![1; 4]).expect("mask");
        assert_eq!(m.to_rle().counts, "04");
    }

    #[test]
    fn bad_rle_is_an_error() {
        let r = CocoRle { size: [4, 4], counts: "04".into() };
        assert!(r.decode().is_err());
        assert!(Mask::from_raw(3, 3, vec![0; 8]).is_err());
    }
}
