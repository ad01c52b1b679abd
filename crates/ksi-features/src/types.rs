//! Keypoint and descriptor containers shared by the extractors, the matcher and KSI enrichment.
//!
//! Descriptors are always one contiguous row-major N x D buffer so that matching and fusion can
//! run over rows without per-keypoint allocations.

/// A detected keypoint (the one keypoint type of the suite; the map stores x, y, size and
/// angle, and reads `response` back as 0).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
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
    pub fn descriptors_ref(&self) -> DescriptorsRef<'_> {
        DescriptorsRef::Float { dim: self.dim, data: &self.descriptors }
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
    pub fn descriptors_ref(&self) -> DescriptorsRef<'_> {
        DescriptorsRef::Binary { bytes: self.bytes, data: &self.descriptors }
    }
}

/// A borrowed N x D descriptor matrix of either kind, for code that handles both (matching).
#[derive(Debug, Clone, Copy)]
pub enum DescriptorsRef<'a> {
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

impl DescriptorsRef<'_> {
    /// Number of rows (0 when the row width is 0).
    pub fn rows(&self) -> usize {
        match *self {
            DescriptorsRef::Float { dim, data } => data.len().checked_div(dim).unwrap_or(0),
            DescriptorsRef::Binary { bytes, data } => data.len().checked_div(bytes).unwrap_or(0),
        }
    }
}

/// Element type of a descriptor matrix.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DType {
    /// 32-bit float (SIFT, learned extractors, KSI-enriched), compared with L2.
    F32,
    /// Bytes of packed bits (ORB), compared with Hamming.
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
    /// Parses [`DType::name`].
    pub fn from_name(s: &str) -> Option<DType> {
        match s {
            "f32" => Some(DType::F32),
            "u8" => Some(DType::U8),
            _ => None,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
enum Data {
    F32(Vec<f32>),
    U8(Vec<u8>),
}

/// An owned N x D descriptor matrix, float or binary: one contiguous row-major buffer whose
/// length is always a whole number of rows of `dim >= 1` elements (the constructors check it,
/// the fields are private). Row k belongs to keypoint k.
#[derive(Debug, Clone, PartialEq)]
pub struct Descriptors {
    dim: usize,
    data: Data,
}

fn check_shape(dim: usize, len: usize) -> Result<(), crate::FeatureError> {
    if dim == 0 || !len.is_multiple_of(dim) {
        return Err(crate::FeatureError::Shape { len, dim });
    }
    Ok(())
}

impl Descriptors {
    /// Float rows of `dim` values (error unless `dim >= 1` and `data.len()` is a multiple of it).
    pub fn float(dim: usize, data: Vec<f32>) -> Result<Self, crate::FeatureError> {
        check_shape(dim, data.len())?;
        Ok(Self { dim, data: Data::F32(data) })
    }
    /// Binary rows of `bytes` bytes (error unless `bytes >= 1` and `data.len()` is a multiple).
    pub fn binary(bytes: usize, data: Vec<u8>) -> Result<Self, crate::FeatureError> {
        check_shape(bytes, data.len())?;
        Ok(Self { dim: bytes, data: Data::U8(data) })
    }
    /// No rows, of this type and width (`dim` is raised to 1 if 0).
    pub fn empty(dtype: DType, dim: usize) -> Self {
        let dim = dim.max(1);
        match dtype {
            DType::F32 => Self { dim, data: Data::F32(Vec::new()) },
            DType::U8 => Self { dim, data: Data::U8(Vec::new()) },
        }
    }
    /// Decodes a little-endian blob (`f32` rows or bytes) of `dim`-wide rows.
    pub fn from_le_bytes(dtype: DType, dim: usize, bytes: Vec<u8>) -> Result<Self, crate::FeatureError> {
        match dtype {
            DType::U8 => Self::binary(dim, bytes),
            DType::F32 => {
                if !bytes.len().is_multiple_of(4) {
                    return Err(crate::FeatureError::Shape { len: bytes.len(), dim: 4 * dim });
                }
                Self::float(dim, bytes.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
            }
        }
    }
    /// The little-endian blob [`from_le_bytes`](Self::from_le_bytes) reads.
    pub fn to_le_bytes(&self) -> Vec<u8> {
        match &self.data {
            Data::U8(v) => v.clone(),
            Data::F32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
        }
    }
    /// Elements per row (floats, or bytes).
    pub fn dim(&self) -> usize {
        self.dim
    }
    /// Element type.
    pub fn dtype(&self) -> DType {
        match self.data {
            Data::F32(_) => DType::F32,
            Data::U8(_) => DType::U8,
        }
    }
    /// Number of rows.
    pub fn rows(&self) -> usize {
        self.len_elements() / self.dim
    }
    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len_elements() == 0
    }
    /// Number of elements (`rows() * dim()`).
    pub fn len_elements(&self) -> usize {
        match &self.data {
            Data::F32(v) => v.len(),
            Data::U8(v) => v.len(),
        }
    }
    /// The float rows, if the matrix holds floats.
    pub fn as_f32(&self) -> Option<&[f32]> {
        match &self.data {
            Data::F32(v) => Some(v),
            Data::U8(_) => None,
        }
    }
    /// The byte rows, if the matrix holds bytes.
    pub fn as_u8(&self) -> Option<&[u8]> {
        match &self.data {
            Data::U8(v) => Some(v),
            Data::F32(_) => None,
        }
    }
    /// Row `k`'s floats (`None` past the end or for binary rows).
    pub fn row_f32(&self, k: usize) -> Option<&[f32]> {
        self.as_f32().and_then(|v| v.get(k * self.dim..(k + 1) * self.dim))
    }
    /// Row `k`'s bytes (`None` past the end or for float rows).
    pub fn row_u8(&self, k: usize) -> Option<&[u8]> {
        self.as_u8().and_then(|v| v.get(k * self.dim..(k + 1) * self.dim))
    }
    /// Borrowed view, for the matchers.
    pub fn view(&self) -> DescriptorsRef<'_> {
        match &self.data {
            Data::F32(v) => DescriptorsRef::Float { dim: self.dim, data: v },
            Data::U8(v) => DescriptorsRef::Binary { bytes: self.dim, data: v },
        }
    }
    /// The rows `rows`, in that order (error if one is out of range).
    pub fn select_rows(&self, rows: &[u32]) -> Result<Self, crate::FeatureError> {
        let n = self.rows();
        if let Some(&bad) = rows.iter().find(|&&r| r as usize >= n) {
            return Err(crate::FeatureError::Extractor(format!("row {bad} of {n} descriptor rows")));
        }
        let dim = self.dim;
        let pick = |r: &u32| (*r as usize * dim)..((*r as usize + 1) * dim);
        Ok(match &self.data {
            Data::F32(v) => Self { dim, data: Data::F32(rows.iter().flat_map(|r| v[pick(r)].iter().copied()).collect()) },
            Data::U8(v) => Self { dim, data: Data::U8(rows.iter().flat_map(|r| v[pick(r)].iter().copied()).collect()) },
        })
    }
    /// Rows of `other` (same type and width) appended (error otherwise).
    pub fn append(&mut self, other: &Descriptors) -> Result<(), crate::FeatureError> {
        if other.dim != self.dim || other.dtype() != self.dtype() {
            return Err(crate::FeatureError::Extractor(format!(
                "cannot append {} x {} rows to {} x {} rows",
                other.dtype().name(),
                other.dim,
                self.dtype().name(),
                self.dim
            )));
        }
        match (&mut self.data, &other.data) {
            (Data::F32(a), Data::F32(b)) => a.extend_from_slice(b),
            (Data::U8(a), Data::U8(b)) => a.extend_from_slice(b),
            _ => {}
        }
        Ok(())
    }
}

impl Features {
    /// The descriptors as an owned, checked matrix.
    pub fn to_descriptors(&self) -> Result<Descriptors, crate::FeatureError> {
        Descriptors::float(self.dim.max(1), self.descriptors.clone())
    }
}

impl BinaryFeatures {
    /// The descriptors as an owned, checked matrix.
    pub fn to_descriptors(&self) -> Result<Descriptors, crate::FeatureError> {
        Descriptors::binary(self.bytes.max(1), self.descriptors.clone())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn descriptors_enforce_their_shape_and_round_trip_through_bytes() {
        assert!(Descriptors::float(3, vec![0.0; 7]).is_err(), "7 is not a multiple of 3");
        assert!(Descriptors::float(0, vec![]).is_err(), "zero width");
        assert!(Descriptors::binary(32, vec![0; 31]).is_err());
        let d = Descriptors::float(2, vec![1.0, 2.0, 3.0, -4.5]).expect("2 x 2");
        assert_eq!((d.rows(), d.dim(), d.dtype()), (2, 2, DType::F32));
        assert_eq!(d.row_f32(1), Some(&[3.0, -4.5][..]));
        assert_eq!(d.row_f32(2), None);
        assert_eq!(Descriptors::from_le_bytes(DType::F32, 2, d.to_le_bytes()).expect("decode"), d);
        assert!(Descriptors::from_le_bytes(DType::F32, 2, vec![0; 12]).is_err(), "12 bytes = 3 floats, not 2-wide rows");
        let b = Descriptors::binary(2, vec![1, 2, 3, 4, 5, 6]).expect("3 x 2");
        assert_eq!(b.select_rows(&[2, 0]).expect("rows").as_u8(), Some(&[5, 6, 1, 2][..]));
        assert!(b.select_rows(&[3]).is_err());
        let mut e = Descriptors::empty(DType::U8, 2);
        e.append(&b).expect("same kind");
        assert_eq!(e, b);
        assert!(e.append(&d).is_err(), "float onto binary");
        assert_eq!(b.view().rows(), 3);
    }
}
