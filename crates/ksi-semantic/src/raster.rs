//! Which classes are semantic, and the instance-id raster keypoints are looked up in.
//!
//! Takes an image size and a row-major `u32` buffer (0 = no instance, k + 1 = instance k); gives
//! checked per-pixel lookups. [`SemanticImage`](crate::SemanticImage) builds one from
//! annotations; any other producer (e.g. a segmentation network) can use [`InstanceRaster::from_raw`].

use ksi_core::Class;

use crate::{Result, SemanticError};

/// A set of classes whose instances enrich keypoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct ClassSet([bool; 6]);

impl Default for ClassSet {
    /// The paper's choice: [`Class::semantic_by_default`] (trunk and building).
    fn default() -> Self {
        let mut s = [false; 6];
        for c in Class::ALL {
            s[c.index()] = c.semantic_by_default();
        }
        Self(s)
    }
}

impl ClassSet {
    /// No class.
    pub fn none() -> Self {
        Self([false; 6])
    }
    /// Every class.
    pub fn all() -> Self {
        Self([true; 6])
    }
    /// Exactly these classes.
    pub fn of(classes: &[Class]) -> Self {
        let mut s = Self::none();
        for &c in classes {
            s.0[c.index()] = true;
        }
        s
    }
    /// Whether `class` is in the set.
    pub fn contains(&self, class: Class) -> bool {
        self.0[class.index()]
    }
    /// The classes in the set, in index order.
    pub fn classes(&self) -> Vec<Class> {
        Class::ALL.into_iter().filter(|c| self.contains(*c)).collect()
    }
}

/// Row-major instance-id raster: 0 = no instance, `k + 1` = instance `k`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InstanceRaster {
    width: u32,
    height: u32,
    data: Vec<u32>,
}

impl InstanceRaster {
    /// Wraps a buffer, checking its length (e.g. from `ImageAnnotations::index_raster`).
    pub fn from_raw(width: u32, height: u32, data: Vec<u32>) -> Result<Self> {
        if data.len() != width as usize * height as usize {
            return Err(SemanticError::RasterSize { len: data.len(), width, height });
        }
        Ok(Self { width, height, data })
    }
    /// An all-zero raster.
    pub fn empty(width: u32, height: u32) -> Self {
        Self { width, height, data: vec![0; width as usize * height as usize] }
    }
    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Row-major values.
    pub fn as_raw(&self) -> &[u32] {
        &self.data
    }
    /// Mutable row-major values (callers keep the 0 / k + 1 convention).
    pub fn as_raw_mut(&mut self) -> &mut [u32] {
        &mut self.data
    }
    /// Value at (col, row); 0 outside the image.
    #[inline]
    pub fn get(&self, col: i64, row: i64) -> u32 {
        if col < 0 || row < 0 || col >= self.width as i64 || row >= self.height as i64 {
            return 0;
        }
        self.data[row as usize * self.width as usize + col as usize]
    }
    /// Largest value present (the number of instances it refers to, at least).
    pub fn max_value(&self) -> u32 {
        self.data.iter().copied().max().unwrap_or(0)
    }
}
