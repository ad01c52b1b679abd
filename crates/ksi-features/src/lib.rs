//! Keypoints and descriptors for the KSI suite.
//!
//! Takes grayscale images; gives keypoints (OpenCV pixel-centre convention: (0, 0) is the centre
//! of the top-left pixel, always in the coordinates of the *input* image, also when the
//! extractor works on a resized copy) and descriptors as one contiguous N x D matrix:
//! - [`sift`]: SIFT from `kornia-imgproc`, N x 128 `f32` ([`Features`]);
//! - [`orb`]: ORB (oriented FAST + rotated BRIEF, ORB-SLAM3 flavour) from `kornia-imgproc`,
//!   N x 32 bytes ([`BinaryFeatures`]).
//!
//! [`Descriptors`] is the owned, shape-checked N x D matrix every later stage (KSI, matching, the
//! map) passes around; [`DescriptorsRef`] its borrowed view.
//!
//! Both extractors come from `kornia-imgproc` (pure Rust, OpenCV-compatible); this crate only
//! adapts inputs (0..255 scale, optional down-scaling), validates sizes and maps keypoints back.

mod orb;
mod resize;
mod sift;
mod types;

pub use orb::{OrbOptions, orb};
pub use sift::{SiftOptions, sift};
pub use types::{BinaryFeatures, DType, Descriptors, DescriptorsRef, Features, Keypoint};

/// Errors of feature extraction.
#[derive(Debug, thiserror::Error)]
pub enum FeatureError {
    /// The image is unusable (empty or too small).
    #[error("image {width}x{height}: {message}")]
    Image {
        /// Width.
        width: u32,
        /// Height.
        height: u32,
        /// What is wrong.
        message: String,
    },
    /// A descriptor buffer is not a whole number of rows of a width >= 1.
    #[error("descriptors: {len} elements is not a whole number of rows of width {dim} (>= 1)")]
    Shape {
        /// Elements in the buffer.
        len: usize,
        /// Row width.
        dim: usize,
    },
    /// The extractor rejected its parameters or input.
    #[error("{0}")]
    Extractor(String),
}
