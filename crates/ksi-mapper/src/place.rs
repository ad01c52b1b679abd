//! Whole-image place descriptors for retrieval without a pose prior, beside the bag of words
//! ([`crate::vocab`]): which of them ranks the map images is [`Retrieval`].
//!
//! - **Layout** ([`layout_descriptor`]): where the stable objects are in the image. The masks'
//!   front-most instance per pixel, reduced to a coarse grid ([`LAYOUT_GRID`]) of the area share
//!   of each stable class ([`LAYOUT_CLASSES`]: trunk, pole, building, pipe), mean-removed and
//!   L2-normalised. Foliage, grass and light change from March to September; the trunks, posts,
//!   buildings and pipes and their arrangement in the view (the vineyard's irregular planting
//!   and post spacing, the buildings at the row ends) do not. The grid is coarse so that a query
//!   between two map images, or a little off the map's track, still falls into the same cells.
//! - **VLAD** ([`crate::vocab::vlad`]) over the plain descriptors with the vocabulary's words.
//!
//! Hand-written: a grid of class shares is a few lines over the instance raster that
//! `ksi-core` already gives.

use ksi_core::{Class, ImageAnnotations};

use crate::Result;

/// Columns and rows of the layout grid.
pub const LAYOUT_GRID: (usize, usize) = (8, 5);

/// The classes of the layout descriptor (the stable ones a vineyard robot sees).
pub const LAYOUT_CLASSES: [Class; 4] = [Class::Trunk, Class::Pole, Class::Building, Class::Pipe];

/// How a query's map images are ranked when no pose prior is given.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Retrieval {
    /// Bag of words (tf-idf over the vocabulary; the baseline).
    #[default]
    Bow,
    /// VLAD over the vocabulary's words.
    Vlad,
    /// The semantic layout of the stable classes (needs the query's masks).
    Layout,
}

impl Retrieval {
    /// Parses `bow`, `vlad` or `layout`.
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        match s.trim().to_ascii_lowercase().as_str() {
            "bow" => Ok(Self::Bow),
            "vlad" => Ok(Self::Vlad),
            "layout" => Ok(Self::Layout),
            o => Err(format!("`{o}`: expected bow, vlad or layout")),
        }
    }

    /// The name used on the command line and in tables.
    pub fn name(self) -> &'static str {
        match self {
            Self::Bow => "bow",
            Self::Vlad => "vlad",
            Self::Layout => "layout",
        }
    }
}

/// The layout descriptor of an image's annotations: `LAYOUT_CLASSES.len() x cols x rows` values
/// (class-major, then row-major cells), the share of each cell's pixels whose front-most
/// instance is of that class, mean-removed and L2-normalised (all zero without stable objects).
pub fn layout_descriptor(ann: &ImageAnnotations) -> Result<Vec<f32>> {
    let (w, h) = (ann.width as usize, ann.height as usize);
    let (gc, gr) = LAYOUT_GRID;
    let mut v = vec![0f32; LAYOUT_CLASSES.len() * gc * gr];
    if w == 0 || h == 0 {
        return Ok(v);
    }
    let raster = ann.index_raster()?;
    let slot: Vec<Option<usize>> = ann.instances.iter().map(|i| LAYOUT_CLASSES.iter().position(|&c| c == i.class)).collect();
    let col_cell: Vec<usize> = (0..w).map(|x| x * gc / w).collect();
    let mut counts = vec![0u32; v.len()];
    for (y, row) in raster.chunks_exact(w).enumerate() {
        let r = y * gr / h;
        for (x, &idx) in row.iter().enumerate() {
            if let Some(Some(c)) = idx.checked_sub(1).map(|i| slot[i as usize]) {
                counts[(c * gr + r) * gc + col_cell[x]] += 1;
            }
        }
    }
    // Pixels per cell (cells differ by one row or column when the size is not a multiple).
    let span = |n: usize, k: usize, i: usize| ((i + 1) * n).div_ceil(k) - (i * n).div_ceil(k);
    for c in 0..LAYOUT_CLASSES.len() {
        for r in 0..gr {
            for q in 0..gc {
                let k = (c * gr + r) * gc + q;
                v[k] = counts[k] as f32 / (span(w, gc, q) * span(h, gr, r)).max(1) as f32;
            }
        }
    }
    let mean = v.iter().sum::<f32>() / v.len() as f32;
    for x in &mut v {
        *x -= mean;
    }
    ksi_semantic::l2_normalize(&mut v);
    Ok(v)
}

/// Indices of the `k` rows of `db` most similar (dot product) to `q`, best first; rows of
/// another length (an image without this descriptor) rank last.
pub fn rank(db: &[Vec<f32>], q: &[f32], k: usize) -> Vec<usize> {
    let mut sims: Vec<(f32, usize)> = db
        .iter()
        .enumerate()
        .map(|(i, g)| (if g.len() == q.len() { g.iter().zip(q).map(|(a, b)| a * b).sum() } else { f32::NEG_INFINITY }, i))
        .collect();
    sims.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    sims.into_iter().take(k).map(|s| s.1).collect()
}

#[cfg(test)]
mod tests {
    use ksi_core::annotation::Source;
    use ksi_core::{Instance, Mask};

    use super::*;

    fn block(id: u32, class: Class, x0: i64, x1: i64, y0: i64, y1: i64) -> Instance {
        let mut m = Mask::new(80, 50);
        for y in y0..y1 {
            for x in x0..x1 {
                m.set(x, y, true);
            }
        }
        Instance::from_mask(id, class, Some(u64::from(id)), Source::Synthetic, &m)
    }

    #[test]
    fn layout_counts_class_shares_per_cell_and_tells_arrangements_apart() {
        let (gc, gr) = LAYOUT_GRID;
        let mut a = ImageAnnotations::new("a.png", 80, 50);
        // One cell (10 x 10 pixels) full of trunk, one half full of pole; a vehicle (it moves) is not counted.
        a.instances.push(block(1, Class::Trunk, 0, 10, 0, 10));
        a.instances.push(block(2, Class::Pole, 70, 80, 40, 45));
        a.instances.push(block(3, Class::Vehicle, 30, 50, 20, 30));
        let v = layout_descriptor(&a).expect("layout");
        assert_eq!(v.len(), 4 * gc * gr);
        assert!((v.iter().map(|x| x * x).sum::<f32>() - 1.0).abs() < 1e-5);
        let trunk0 = v[0];
        let pole = v[(gr + gr - 1) * gc + gc - 1];
        let rest = v[1];
        assert!(trunk0 > pole && pole > rest, "{trunk0} {pole} {rest}");
        assert!(((trunk0 - rest) / (pole - rest) - 2.0).abs() < 1e-4, "a full cell is twice a half one");
        // The same trunks shifted by a few pixels stay closer than another arrangement.
        let mut b = ImageAnnotations::new("b.png", 80, 50);
        b.instances.push(block(1, Class::Trunk, 2, 12, 0, 10));
        b.instances.push(block(2, Class::Pole, 68, 78, 40, 45));
        let mut c = ImageAnnotations::new("c.png", 80, 50);
        c.instances.push(block(1, Class::Trunk, 40, 50, 30, 40));
        c.instances.push(block(2, Class::Pole, 0, 10, 0, 5));
        let (vb, vc) = (layout_descriptor(&b).expect("b"), layout_descriptor(&c).expect("c"));
        let dot = |x: &[f32], y: &[f32]| x.iter().zip(y).map(|(p, q)| p * q).sum::<f32>();
        assert!(dot(&v, &vb) > 0.7 && dot(&v, &vc) < 0.1, "{} {}", dot(&v, &vb), dot(&v, &vc));
        assert_eq!(rank(&[vc.clone(), vb.clone(), Vec::new()], &v, 3), vec![1, 0, 2]);
        // Nothing stable in view: the zero vector.
        let mut d = ImageAnnotations::new("d.png", 80, 50);
        d.instances.push(block(1, Class::Vehicle, 0, 10, 0, 10));
        assert!(layout_descriptor(&d).expect("d").iter().all(|&x| x == 0.0));
        assert_eq!(Retrieval::parse("Layout"), Ok(Retrieval::Layout));
        assert!(Retrieval::parse("netvlad").is_err());
    }
}
