//! Keypoint and descriptor containers shared by the extractors, the matcher and KSI enrichment.
//!
//! Descriptors are always one contiguous row-major N x D buffer so that matching and fusion can
//! run over rows without per-keypoint allocations.

/// A detected keypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Keypoint {
    /// Column, pixels (pixel centres at integers).
    pub x: f32,
    /// Row, pixels.
    pub y: f32,
    /// Diameter of the support region, pixels.
    pub size: f32,
    /// Orientation, degrees.
    pub angle: f32,
    /// Detector response (0 where the extractor does not report one, e.g. ORB).
    pub response: f32,
}

/// Keypoints with float descriptors, `descriptors.len() == keypoints.len() * dim`.
#[derive(Debug, Clone, Default)]
pub struct Features {
    /// Keypoints.
    pub keypoints: Vec<Keypoint>,
    /// Row-major N x dim descriptors.
    pub descriptors: Vec<f32>,
    /// Descriptor dimension.
    pub dim: usize,
}

impl Features {
    /// Number of keypoints.
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }
    /// Descriptor of keypoint `i` (panics if `i >= len()`, like slice indexing).
    pub fn descriptor(&self, i: usize) -> &[f32] {
        &self.descriptors[i * self.dim..(i + 1) * self.dim]
    }
    /// Borrowed view of the descriptor matrix.
    pub fn descriptors_ref(&self) -> Descriptors<'_> {
        Descriptors::Float { dim: self.dim, data: &self.descriptors }
    }
}

/// Keypoints with binary descriptors, `descriptors.len() == keypoints.len() * bytes`.
#[derive(Debug, Clone, Default)]
pub struct BinaryFeatures {
    /// Keypoints.
    pub keypoints: Vec<Keypoint>,
    /// Pyramid octave of each keypoint (0 = full resolution of the extractor's input).
    pub octaves: Vec<u8>,
    /// Row-major N x bytes packed bit strings (bit k of a descriptor is bit k % 8 of byte k / 8).
    pub descriptors: Vec<u8>,
    /// Bytes per descriptor (32 for ORB: 256 bits).
    pub bytes: usize,
}

impl BinaryFeatures {
    /// Number of keypoints.
    pub fn len(&self) -> usize {
        self.keypoints.len()
    }
    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.keypoints.is_empty()
    }
    /// Descriptor of keypoint `i` (panics if `i >= len()`, like slice indexing).
    pub fn descriptor(&self, i: usize) -> &[u8] {
        &self.descriptors[i * self.bytes..(i + 1) * self.bytes]
    }
    /// Borrowed view of the descriptor matrix.
    pub fn descriptors_ref(&self) -> Descriptors<'_> {
        Descriptors::Binary { bytes: self.bytes, data: &self.descriptors }
    }
}

/// A borrowed N x D descriptor matrix of either kind, for code that handles both (matching).
#[derive(Debug, Clone, Copy)]
pub enum Descriptors<'a> {
    /// Real-valued descriptors compared with L2 distance.
    Float {
        /// Values per descriptor.
        dim: usize,
        /// Row-major N x dim values.
        data: &'a [f32],
    },
    /// Packed bit strings compared with Hamming distance.
    Binary {
        /// Bytes per descriptor.
        bytes: usize,
        /// Row-major N x bytes.
        data: &'a [u8],
    },
}

impl Descriptors<'_> {
    /// Number of rows (0 when the row width is 0).
    pub fn rows(&self) -> usize {
        match *self {
            Descriptors::Float { dim, data } => data.len().checked_div(dim).unwrap_or(0),
            Descriptors::Binary { bytes, data } => data.len().checked_div(bytes).unwrap_or(0),
        }
    }
}
