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
        check_rle_total(counts, width, height)?;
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

/// A mask stored only within its bounding box: `mask` holds columns `x0..x0 + mask.width()` and
/// rows `y0..y0 + mask.height()` of a `full_width` x `full_height` image; every pixel outside is
/// background. An empty mask is a 0 x 0 crop at (0, 0).
///
/// Trunk and pole masks cover a few percent of a frame, so code that only reads a mask
/// (rasterising several into an index image, resampling one for an encoder) works on the crop
/// and never allocates or scans the full frame.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CroppedMask {
    /// Left column of the crop in the image.
    pub x0: u32,
    /// Top row of the crop in the image.
    pub y0: u32,
    /// Width of the image the mask belongs to.
    pub full_width: u32,
    /// Height of the image the mask belongs to.
    pub full_height: u32,
    /// The crop (tight: its first and last rows and columns each hold a set pixel).
    pub mask: Mask,
}

impl CroppedMask {
    /// The crop of a full-image mask to its bounding box.
    pub fn from_mask(m: &Mask) -> Self {
        let (w, h) = (m.width as usize, m.height as usize);
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0usize, 0usize);
        for y in 0..h {
            let row = &m.data[y * w..(y + 1) * w];
            if row.iter().fold(0u8, |a, &v| a | v) == 0 {
                continue;
            }
            y0 = y0.min(y);
            y1 = y;
            if let Some(first) = row.iter().position(|&v| v != 0) {
                x0 = x0.min(first);
            }
            if let Some(last) = row.iter().rposition(|&v| v != 0) {
                x1 = x1.max(last);
            }
        }
        if y0 == usize::MAX {
            return Self::empty(m.width, m.height);
        }
        let (cw, ch) = (x1 - x0 + 1, y1 - y0 + 1);
        let mut data = Vec::with_capacity(cw * ch);
        for y in y0..=y1 {
            data.extend_from_slice(&m.data[y * w + x0..y * w + x1 + 1]);
        }
        Self {
            x0: x0 as u32,
            y0: y0 as u32,
            full_width: m.width,
            full_height: m.height,
            mask: Mask { width: cw as u32, height: ch as u32, data },
        }
    }

    /// An empty mask of a `full_width` x `full_height` image.
    pub fn empty(full_width: u32, full_height: u32) -> Self {
        Self { x0: 0, y0: 0, full_width, full_height, mask: Mask::new(0, 0) }
    }

    /// Whether no pixel is set.
    pub fn is_empty(&self) -> bool {
        self.mask.data.is_empty()
    }

    /// Number of foreground pixels.
    pub fn area(&self) -> u64 {
        self.mask.area()
    }

    /// The full-image mask.
    pub fn to_full(&self) -> Mask {
        let mut m = Mask::new(self.full_width, self.full_height);
        let (fw, cw) = (self.full_width as usize, self.mask.width as usize);
        for (r, row) in self.mask.data.chunks_exact(cw.max(1)).enumerate() {
            let start = (self.y0 as usize + r) * fw + self.x0 as usize;
            m.data[start..start + cw].copy_from_slice(row);
        }
        m
    }

    /// Calls `f(offset, row)` for each crop row: `offset` indexes the first crop pixel of that row
    /// in a row-major full-image buffer, `row` holds the crop row's 0/1 bytes.
    pub fn for_each_row(&self, mut f: impl FnMut(usize, &[u8])) {
        let (fw, cw) = (self.full_width as usize, self.mask.width as usize);
        if cw == 0 {
            return;
        }
        for (r, row) in self.mask.data.chunks_exact(cw).enumerate() {
            f((self.y0 as usize + r) * fw + self.x0 as usize, row);
        }
    }

    /// Sets `out[pixel] = value` on every foreground pixel of a row-major full-image buffer
    /// (`out.len()` must be `full_width * full_height`).
    pub fn paint<T: Copy>(&self, out: &mut [T], value: T) {
        debug_assert_eq!(out.len(), self.full_width as usize * self.full_height as usize);
        self.for_each_row(|start, row| {
            for (o, &v) in out[start..start + row.len()].iter_mut().zip(row) {
                if v != 0 {
                    *o = value;
                }
            }
        });
    }

    /// The even-odd fill of polygons (see [`rasterize_polygons`]), rasterised only within the
    /// polygons' bounding box and then cropped tight.
    pub fn from_polygons(polys: &[Polygon], width: u32, height: u32) -> Self {
        let finite =
            polys.iter().flat_map(|p| p.outer.iter().chain(p.holes.iter().flatten())).all(|v| v[0].is_finite() && v[1].is_finite());
        if !finite {
            // No box to trust (JSON cannot carry NaN, so only a caller can pass it): the full fill.
            return Self::from_mask(&rasterize_polygons(polys, width, height));
        }
        let pts = || polys.iter().flat_map(|p| p.outer.iter());
        let min_x = pts().map(|v| v[0]).fold(f64::INFINITY, f64::min);
        let min_y = pts().map(|v| v[1]).fold(f64::INFINITY, f64::min);
        let max_x = pts().map(|v| v[0]).fold(f64::NEG_INFINITY, f64::max);
        let max_y = pts().map(|v| v[1]).fold(f64::NEG_INFINITY, f64::max);
        if polys.iter().all(|p| p.outer.is_empty()) {
            return Self::empty(width, height);
        }
        let x0 = min_x.floor().clamp(0.0, width as f64) as u32;
        let y0 = min_y.floor().clamp(0.0, height as f64) as u32;
        let x1 = max_x.ceil().clamp(0.0, width as f64) as u32;
        let y1 = max_y.ceil().clamp(0.0, height as f64) as u32;
        if x1 <= x0 || y1 <= y0 {
            return Self::empty(width, height);
        }
        // Shifting the vertices by whole pixels keeps every pixel centre's inside test.
        let shift = |r: &Vec<[f64; 2]>| r.iter().map(|v| [v[0] - x0 as f64, v[1] - y0 as f64]).collect::<Vec<_>>();
        let shifted: Vec<Polygon> =
            polys.iter().map(|p| Polygon { outer: shift(&p.outer), holes: p.holes.iter().map(shift).collect() }).collect();
        let boxed = Self::from_mask(&rasterize_polygons(&shifted, x1 - x0, y1 - y0));
        if boxed.is_empty() {
            return Self::empty(width, height);
        }
        Self { x0: x0 + boxed.x0, y0: y0 + boxed.y0, full_width: width, full_height: height, mask: boxed.mask }
    }

    /// Mask from uncompressed COCO RLE counts, decoded straight into its bounding box (runs are
    /// column-major; the counts must sum to `width * height`).
    pub fn from_rle_counts(counts: &[u32], width: u32, height: u32) -> Result<Self> {
        check_rle_total(counts, width, height)?;
        let h = height as usize;
        // First pass: the bounding box of the foreground runs.
        let (mut x0, mut y0, mut x1, mut y1) = (usize::MAX, usize::MAX, 0usize, 0usize);
        let mut i = 0usize;
        for (k, &c) in counts.iter().enumerate() {
            let c = c as usize;
            if k % 2 == 1 && c > 0 {
                let (first, last) = (i, i + c - 1);
                let (ca, cb) = (first / h, last / h);
                x0 = x0.min(ca);
                x1 = x1.max(cb);
                if ca == cb {
                    y0 = y0.min(first % h);
                    y1 = y1.max(last % h);
                } else {
                    // A run over a column boundary reaches the last row of one column and the
                    // first row of the next.
                    y0 = 0;
                    y1 = h - 1;
                }
            }
            i += c;
        }
        if x0 == usize::MAX {
            return Ok(Self::empty(width, height));
        }
        let (cw, ch) = (x1 - x0 + 1, y1 - y0 + 1);
        let mut data = vec![0u8; cw * ch];
        let mut i = 0usize;
        for (k, &c) in counts.iter().enumerate() {
            if k % 2 == 1 {
                for j in i..i + c as usize {
                    let (x, y) = (j / h, j % h);
                    data[(y - y0) * cw + (x - x0)] = 1;
                }
            }
            i += c as usize;
        }
        Ok(Self {
            x0: x0 as u32,
            y0: y0 as u32,
            full_width: width,
            full_height: height,
            mask: Mask { width: cw as u32, height: ch as u32, data },
        })
    }
}

fn check_rle_total(counts: &[u32], width: u32, height: u32) -> Result<()> {
    let total: u64 = counts.iter().map(|&c| c as u64).sum();
    if total != width as u64 * height as u64 {
        return Err(CoreError::Mask(format!("RLE counts sum to {total}, expected {width}x{height}")));
    }
    Ok(())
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

    /// Decodes into the mask's bounding box only (see [`CroppedMask`]).
    pub fn decode_cropped(&self) -> Result<CroppedMask> {
        let [h, w] = self.size;
        CroppedMask::from_rle_counts(&self.counts()?, w, h)
    }

    /// Foreground pixel count, from the runs alone (no raster), checking that they cover exactly
    /// `size`.
    pub fn area(&self) -> Result<u64> {
        let counts = self.counts()?;
        Ok(counts.iter().skip(1).step_by(2).map(|&c| c as u64).sum())
    }

    /// The uncompressed run counts, checked to cover exactly `size`.
    fn counts(&self) -> Result<Vec<u32>> {
        let [h, w] = self.size;
        let rle = hotcoco::mask::rle_from_string(&self.counts, h, w).map_err(|e| CoreError::Mask(format!("bad RLE counts string: {e}")))?;
        check_rle_total(&rle.counts, w, h)?;
        Ok(rle.counts)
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

/// Scanline even-odd fill at pixel centres. Each edge is visited only on the rows it spans
/// (edges bucketed by their first row, an active list per row), so the cost is O(edges + rows
/// crossed + filled pixels), not O(rows * edges): a many-vertex outline of a 4000 x 4000 image
/// fills in milliseconds. The crossing of an edge with a row is computed exactly as before, so
/// the fill is unchanged.
fn fill_rings(m: &mut Mask, rings: &[&[[f64; 2]]]) {
    let (w, h) = (m.width as usize, m.height as usize);
    // Row r samples y = r + 0.5; an edge with y0 <= y < y1 (either direction) crosses it.
    // Bucketing widens each edge's row range by one on both sides (a superset: the exact
    // crossing test below decides), so rounding in the range arithmetic cannot drop a row.
    let first_row = |y: f64| ((y - 0.5).ceil() - 1.0).max(0.0);
    let mut starts: Vec<Vec<(usize, [f64; 2], [f64; 2])>> = vec![Vec::new(); h];
    for ring in rings {
        let n = ring.len();
        if n < 3 {
            continue;
        }
        for i in 0..n {
            let (a, b) = (ring[i], ring[(i + 1) % n]);
            let (lo, hi) = if a[1] <= b[1] { (a[1], b[1]) } else { (b[1], a[1]) };
            if !(lo < hi) {
                continue; // horizontal (or NaN): never crosses a row centre
            }
            let r0 = first_row(lo);
            if !(r0 < h as f64) {
                continue;
            }
            // Last row whose centre is < hi (plus one, see above).
            let r1 = (hi - 0.5).ceil().min(h as f64 - 1.0);
            if r1 < r0 {
                continue;
            }
            starts[r0 as usize].push((r1 as usize, a, b));
        }
    }
    let mut active: Vec<(usize, [f64; 2], [f64; 2])> = Vec::new();
    let mut xs: Vec<f64> = Vec::new();
    for (row, new) in starts.iter_mut().enumerate() {
        active.retain(|e| e.0 >= row);
        active.append(new);
        if active.is_empty() {
            continue;
        }
        let y = row as f64 + 0.5;
        xs.clear();
        for &(_, [x0, y0], [x1, y1]) in &active {
            if (y0 <= y && y1 > y) || (y1 <= y && y0 > y) {
                xs.push(x0 + (y - y0) / (y1 - y0) * (x1 - x0));
            }
        }
        xs.sort_by(|a, b| a.total_cmp(b));
        for pair in xs.chunks_exact(2) {
            // Pixel col is inside when col + 0.5 lies in [pair[0], pair[1]).
            let c0 = (pair[0] - 0.5).ceil().max(0.0) as usize;
            let c1 = ((pair[1] - 0.5).ceil().min(w as f64)).max(0.0) as usize;
            if c0 < c1.min(w) {
                m.data[row * w + c0..row * w + c1.min(w)].fill(1);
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

    /// The even-odd rule at one pixel centre, straight from the definition.
    fn inside_brute(rings: &[&[[f64; 2]]], x: f64, y: f64) -> bool {
        let mut inside = false;
        for ring in rings {
            let n = ring.len();
            for i in 0..n {
                let ([x0, y0], [x1, y1]) = (ring[i], ring[(i + 1) % n]);
                if ((y0 <= y && y1 > y) || (y1 <= y && y0 > y)) && x < x0 + (y - y0) / (y1 - y0) * (x1 - x0) {
                    inside = !inside;
                }
            }
        }
        inside
    }

    #[test]
    fn bucketed_fill_matches_the_even_odd_rule() {
        // Random star-ish polygons (self-intersecting too), partly outside the image.
        let mut state = 12345u64;
        let mut rnd = || {
            state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..40 {
            let n = 3 + (rnd() * 30.0) as usize;
            let ring: Vec<[f64; 2]> = (0..n).map(|_| [rnd() * 50.0 - 5.0, rnd() * 40.0 - 5.0]).collect();
            let hole: Vec<[f64; 2]> = (0..4).map(|_| [rnd() * 40.0, rnd() * 30.0]).collect();
            let p = Polygon { outer: ring.clone(), holes: vec![hole.clone()] };
            let m = p.rasterize(41, 31);
            for r in 0..31 {
                for c in 0..41 {
                    let want = inside_brute(&[&ring, &hole], c as f64 + 0.5, r as f64 + 0.5);
                    assert_eq!(m.get(c, r), want, "pixel ({c}, {r})");
                }
            }
        }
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

    /// Masks that exercise the cropped decoder: single pixels at the corners, runs that cross
    /// column boundaries, a full and an empty mask, and pseudo-random blobs.
    fn crop_cases() -> Vec<Mask> {
        let (w, h) = (9u32, 7u32);
        let mut cases = vec![Mask::new(w, h), Mask::from_raw(w, h, vec![1; (w * h) as usize]).expect("full")];
        for (c, r) in [(0, 0), (8, 6), (8, 0), (0, 6), (4, 3)] {
            let mut m = Mask::new(w, h);
            m.set(c, r, true);
            cases.push(m);
        }
        // Column 2 rows 5..7 then column 3 rows 0..2: one column-major run over the boundary.
        let mut m = Mask::new(w, h);
        for (c, r) in [(2, 5), (2, 6), (3, 0), (3, 1)] {
            m.set(c, r, true);
        }
        cases.push(m);
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        for density in [5u64, 30, 60] {
            let mut m = Mask::new(w, h);
            for r in 1..6 {
                for c in 2..8 {
                    state = state.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                    m.set(c, r, (state >> 33) % 100 < density);
                }
            }
            cases.push(m);
        }
        cases
    }

    #[test]
    fn cropped_decode_matches_the_full_decode() {
        for (k, m) in crop_cases().into_iter().enumerate() {
            let rle = m.to_rle();
            let c = rle.decode_cropped().expect("cropped");
            assert_eq!(c.to_full(), m, "case {k}");
            assert_eq!(c, CroppedMask::from_mask(&m), "case {k}");
            assert_eq!((c.area(), rle.area().expect("area")), (m.area(), m.area()), "case {k}");
            assert_eq!(c.is_empty(), m.area() == 0, "case {k}");
            match m.bbox() {
                // The crop is tight: it is exactly the bounding box.
                Some([x, y, bw, bh]) => {
                    assert_eq!((c.x0 as f64, c.y0 as f64, c.mask.width() as f64, c.mask.height() as f64), (x, y, bw, bh), "case {k}")
                }
                None => assert_eq!((c.mask.width(), c.mask.height()), (0, 0)),
            }
            let mut painted = vec![0u16; 63];
            c.paint(&mut painted, 7);
            assert!(painted.iter().zip(m.as_raw()).all(|(&p, &v)| (p == 7) == (v != 0)), "case {k}");
        }
    }

    #[test]
    fn polygon_crops_match_the_full_fill() {
        let polys = vec![
            Polygon { outer: vec![[2.3, 1.7], [15.2, 3.0], [12.0, 18.5], [1.0, 12.0]], holes: vec![square(5.0, 5.0, 9.0, 9.0)] },
            Polygon { outer: vec![[20.0, 2.0], [29.5, 2.0], [29.5, 7.0]], holes: vec![] },
            // Partly outside the image.
            Polygon { outer: square(-4.0, 15.0, 3.0, 25.0), holes: vec![] },
        ];
        let full = rasterize_polygons(&polys, 30, 20);
        let c = CroppedMask::from_polygons(&polys, 30, 20);
        assert_eq!(c.to_full(), full);
        assert_eq!(c, CroppedMask::from_mask(&full), "tight, like the crop of the full fill");
        // Degenerate and empty inputs give the empty crop.
        assert!(CroppedMask::from_polygons(&[], 30, 20).is_empty());
        assert!(CroppedMask::from_polygons(&[Polygon { outer: square(40.0, 40.0, 50.0, 50.0), holes: vec![] }], 30, 20).is_empty());
        // A NaN vertex: whatever the scanline filler makes of it, the crop agrees with the full fill.
        let nan = [Polygon { outer: vec![[f64::NAN, 1.0], [2.0, 12.0], [13.0, 1.0], [9.0, 9.0]], holes: vec![] }];
        assert_eq!(CroppedMask::from_polygons(&nan, 30, 20).to_full(), rasterize_polygons(&nan, 30, 20));
    }

    #[test]
    fn bad_rle_is_an_error() {
        let r = CocoRle { size: [4, 4], counts: "04".into() };
        assert!(r.decode().is_err());
        assert!(r.decode_cropped().is_err());
        assert!(r.area().is_err());
        assert!(Mask::from_raw(3, 3, vec![0; 8]).is_err());
    }
}
