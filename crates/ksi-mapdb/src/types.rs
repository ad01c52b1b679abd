//! Records stored in a map and the blob encodings.

use ksi_core::{Class, Pose};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

/// Row id of a camera (>= 1; also its COLMAP camera id).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct CameraId(pub i64);
/// Row id of an image (>= 1; also its COLMAP image id).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct ImageId(pub i64);
/// Row id of a 3D point (>= 1; also its COLMAP point id).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct PointId(pub i64);

impl std::fmt::Display for CameraId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}
impl std::fmt::Display for ImageId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}
impl std::fmt::Display for PointId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}", self.0)
    }
}

/// What a map was built from and with; stored in the `metadata` table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapMeta {
    /// Local feature type, e.g. `sift` or `orb`.
    pub feature_type: String,
    /// Descriptor dimension (elements per row; for u8 descriptors, bytes per row).
    pub descriptor_dim: usize,
    /// KSI parameters as the mapper chose them (JSON object).
    pub ksi_params: serde_json::Value,
    /// Identity of the mask encoder (name and weights hash); empty without KSI.
    pub encoder: String,
    /// The tool that built the map, e.g. `ksi-map 0.1.0`.
    pub tool_version: String,
    /// The session folder the map was built from.
    pub source_session: String,
}

pub use ksi_features::{DType, Descriptors, Keypoint};

/// Bytes per stored keypoint: x, y, size and angle as f32 LE (OpenCV pixel centres, diameter in
/// pixels, degrees with -1 when not computed). The detector response is not stored and reads
/// back as 0.
pub const KEYPOINT_BYTES: usize = 16;

pub(crate) fn encode_keypoints(kps: &[Keypoint]) -> Vec<u8> {
    let mut out = Vec::with_capacity(kps.len() * KEYPOINT_BYTES);
    for k in kps {
        for v in [k.x, k.y, k.size, k.angle] {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

pub(crate) fn decode_keypoints(bytes: &[u8]) -> Vec<Keypoint> {
    bytes
        .chunks_exact(KEYPOINT_BYTES)
        .map(|c| {
            let f = |i: usize| f32::from_le_bytes([c[i], c[i + 1], c[i + 2], c[i + 3]]);
            Keypoint { x: f(0), y: f(4), size: f(8), angle: f(12), response: 0.0 }
        })
        .collect()
}

/// A posed image to add to the map.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageRecord {
    /// Image path relative to the session folder (unique in the map).
    pub name: String,
    /// Timestamp, seconds (as in session.json).
    pub stamp: f64,
    /// Its camera.
    pub camera: CameraId,
    /// Camera-to-world pose.
    pub world_from_camera: Pose,
}

/// An image as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredImage {
    /// Row id.
    pub id: ImageId,
    /// The record.
    pub record: ImageRecord,
    /// Number of keypoints.
    pub num_keypoints: usize,
}

/// One observation of a 3D point: keypoint `keypoint` of image `image`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Observation {
    /// The image.
    pub image: ImageId,
    /// 0-based index into the image's keypoints.
    pub keypoint: u32,
}

/// A triangulated point with its track, to add to the map.
#[derive(Debug, Clone, PartialEq)]
pub struct Point3dRecord {
    /// World position, metres.
    pub xyz: Point3<f64>,
    /// Colour (sRGB).
    pub rgb: [u8; 3],
    /// Mean reprojection error, pixels.
    pub error: f64,
    /// Class of the instance the point lies on, if any.
    pub class: Option<Class>,
    /// Track id of that instance, if known.
    pub track_id: Option<u64>,
    /// The track (its length is stored as `track_length`).
    pub observations: Vec<Observation>,
}

/// A point as stored.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredPoint {
    /// Row id.
    pub id: PointId,
    /// The record, observations sorted by (image, keypoint).
    pub record: Point3dRecord,
}

/// The descriptors of many images in one buffer (see [`crate::MapDb::stacked_descriptors`]).
#[derive(Debug, Clone, PartialEq)]
pub struct StackedDescriptors {
    /// For each image, the rows of `descriptors` that are its keypoints 0..n, in order.
    pub images: Vec<(ImageId, std::ops::Range<usize>)>,
    /// All rows.
    pub descriptors: Descriptors,
}

impl StackedDescriptors {
    /// The (image, keypoint index) of stacked row `row`.
    pub fn locate(&self, row: usize) -> Option<(ImageId, u32)> {
        let i = self.images.partition_point(|(_, r)| r.end <= row);
        self.images.get(i).filter(|(_, r)| r.contains(&row)).map(|(id, r)| (*id, (row - r.start) as u32))
    }
}

/// The bag-of-visual-words vocabulary of a map (see `schemas/map.sql`).
#[derive(Debug, Clone, PartialEq)]
pub struct Vocabulary {
    /// Number of words.
    pub k: usize,
    /// Values per centre.
    pub dim: usize,
    /// Row-major `k` x `dim` centres.
    pub centres: Vec<f32>,
    /// Inverse document frequency of each word.
    pub idf: Vec<f32>,
}
