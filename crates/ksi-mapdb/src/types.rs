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

/// One keypoint: position in pixels (OpenCV pixel centres), diameter in pixels and orientation
/// in degrees (OpenCV `KeyPoint::angle`, -1 when not computed). Stored as 4 x f32 LE.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Keypoint {
    /// Column, pixels.
    pub x: f32,
    /// Row, pixels.
    pub y: f32,
    /// Diameter, pixels.
    pub size: f32,
    /// Orientation, degrees.
    pub angle: f32,
}

/// Bytes per stored keypoint.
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
            Keypoint { x: f(0), y: f(4), size: f(8), angle: f(12) }
        })
        .collect()
}

/// Element type of a descriptor buffer.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DType {
    /// 32-bit float, little-endian (SIFT, KSI-enriched).
    F32,
    /// Bytes (binary descriptors such as ORB).
    U8,
}

impl DType {
    /// Name as stored (`f32`, `u8`).
    pub fn name(self) -> &'static str {
        match self {
            DType::F32 => "f32",
            DType::U8 => "u8",
        }
    }
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::F32 => 4,
            DType::U8 => 1,
        }
    }
    pub(crate) fn from_name(s: &str) -> Option<DType> {
        match s {
            "f32" => Some(DType::F32),
            "u8" => Some(DType::U8),
            _ => None,
        }
    }
}

/// A contiguous row-major descriptor buffer.
#[derive(Debug, Clone, PartialEq)]
pub enum DescriptorData {
    /// `count * dim` floats.
    F32(Vec<f32>),
    /// `count * dim` bytes.
    U8(Vec<u8>),
}

/// The descriptors of one image: `count` rows of `dim` elements, row k for keypoint k.
#[derive(Debug, Clone, PartialEq)]
pub struct Descriptors {
    /// Elements per row.
    pub dim: usize,
    /// The rows, contiguous.
    pub data: DescriptorData,
}

impl Descriptors {
    /// Float descriptors (`data.len()` must be a multiple of `dim`).
    pub fn f32(dim: usize, data: Vec<f32>) -> Self {
        Self { dim, data: DescriptorData::F32(data) }
    }
    /// Byte descriptors (`data.len()` must be a multiple of `dim`).
    pub fn u8(dim: usize, data: Vec<u8>) -> Self {
        Self { dim, data: DescriptorData::U8(data) }
    }
    /// Element type.
    pub fn dtype(&self) -> DType {
        match self.data {
            DescriptorData::F32(_) => DType::F32,
            DescriptorData::U8(_) => DType::U8,
        }
    }
    /// Number of elements.
    pub fn len_elements(&self) -> usize {
        match &self.data {
            DescriptorData::F32(v) => v.len(),
            DescriptorData::U8(v) => v.len(),
        }
    }
    /// Number of rows (`None` if `dim` is 0 or the length is not a multiple of `dim`).
    pub fn count(&self) -> Option<usize> {
        let n = self.len_elements();
        (self.dim > 0 && n.is_multiple_of(self.dim)).then_some(n / self.dim)
    }
    /// The float rows, if the buffer holds floats.
    pub fn as_f32(&self) -> Option<&[f32]> {
        match &self.data {
            DescriptorData::F32(v) => Some(v),
            DescriptorData::U8(_) => None,
        }
    }
    /// The byte rows, if the buffer holds bytes.
    pub fn as_u8(&self) -> Option<&[u8]> {
        match &self.data {
            DescriptorData::U8(v) => Some(v),
            DescriptorData::F32(_) => None,
        }
    }
    /// Row `k`'s floats.
    pub fn row_f32(&self, k: usize) -> Option<&[f32]> {
        self.as_f32().and_then(|v| v.get(k * self.dim..(k + 1) * self.dim))
    }

    pub(crate) fn encode(&self) -> Vec<u8> {
        match &self.data {
            DescriptorData::U8(v) => v.clone(),
            DescriptorData::F32(v) => {
                let mut out = Vec::with_capacity(v.len() * 4);
                for x in v {
                    out.extend_from_slice(&x.to_le_bytes());
                }
                out
            }
        }
    }

    pub(crate) fn decode(dim: usize, dtype: DType, bytes: Vec<u8>) -> Self {
        match dtype {
            DType::U8 => Self::u8(dim, bytes),
            DType::F32 => Self::f32(dim, bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()),
        }
    }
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
