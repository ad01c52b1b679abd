//! ROS 2 (Humble) message types as serde structs, their CDR encoding and their `ros2msg` schemas.
//!
//! In: Rust message values (or CDR bytes). Out: CDR little-endian bytes with the 4-byte
//! encapsulation header, exactly what ROS 2 (`rmw_fastrtps`/`rmw_cyclonedds`) and MCAP's `cdr`
//! message encoding carry (or decoded values), plus the schema text MCAP stores for each type.
//!
//! CDR layout is driven by serde: struct fields in declaration order, primitives aligned to their
//! size (relative to the end of the encapsulation header), strings as `u32` length including the
//! NUL terminator, sequences (`Vec`) as `u32` count + elements, and fixed arrays (`[T; N]`) as
//! the bare elements with no count. Arrays longer than 32 elements go through [`fixed_array`]
//! because serde only implements its traits for `[T; N <= 32]`.

use nalgebra::{Isometry3, Quaternion as NaQuaternion, Translation3, UnitQuaternion};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

use crate::error::{RecordError, Result};

/// A ROS 2 message type: serde-encodable as CDR and described by a `ros2msg` definition.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// Full type name as MCAP schema names and rosbag2 spell it, e.g. `sensor_msgs/msg/Image`.
    const TYPE_NAME: &'static str;

    /// The `ros2msg` schema text: this type's definition followed by every dependency.
    fn schema_text() -> String {
        // Every implementor has a table entry (checked by the `every_type_has_a_schema` test).
        schema_text(Self::TYPE_NAME).unwrap_or_default()
    }
}

/// Encodes a message as CDR little-endian with the encapsulation header (MCAP `cdr` encoding).
pub fn encode<T: RosMessage>(msg: &T) -> Result<Vec<u8>> {
    cdr::serialize::<_, _, cdr::CdrLe>(msg, cdr::Infinite)
        .map_err(|e| RecordError::Cdr { what: T::TYPE_NAME.to_string(), message: e.to_string() })
}

/// Decodes a CDR message (either byte order, as the encapsulation header says).
///
/// Trailing bytes are ignored: some middlewares pad messages to a multiple of 4 bytes.
pub fn decode<T: RosMessage>(bytes: &[u8]) -> Result<T> {
    // Our own bounded decoder (see `cdr_de`): the `cdr` crate's zero-fills a corrupt string
    // length (up to 4 GiB) before it checks the bound.
    crate::cdr_de::from_bytes::<T>(bytes).map_err(|e| RecordError::Cdr { what: T::TYPE_NAME.to_string(), message: e.to_string() })
}

/// Serde helpers for fixed-size arrays longer than 32 elements (CDR: elements only, no count).
pub mod fixed_array {
    use std::fmt;
    use std::marker::PhantomData;

    use serde::de::{self, Deserialize, Deserializer, SeqAccess, Visitor};
    use serde::ser::{Serialize, SerializeTuple, Serializer};

    /// Serialises `[T; N]` as a serde tuple, which CDR writes without a length prefix.
    pub fn serialize<S: Serializer, T: Serialize, const N: usize>(a: &[T; N], s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(N)?;
        for x in a {
            t.serialize_element(x)?;
        }
        t.end()
    }

    /// Deserialises `[T; N]` from a serde tuple of exactly `N` elements.
    pub fn deserialize<'de, D, T, const N: usize>(d: D) -> Result<[T; N], D::Error>
    where
        D: Deserializer<'de>,
        T: Deserialize<'de> + Copy + Default,
    {
        struct ArrayVisitor<T, const N: usize>(PhantomData<T>);
        impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Visitor<'de> for ArrayVisitor<T, N> {
            type Value = [T; N];
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(f, "an array of {N} elements")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[T; N], A::Error> {
                let mut out = [T::default(); N];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq.next_element()?.ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                Ok(out)
            }
        }
        d.deserialize_tuple(N, ArrayVisitor::<T, N>(PhantomData))
    }
}

/// Serialises `uint8[]` payloads in one write instead of byte by byte (same CDR bytes as a
/// `u8` sequence: `u32` count + bytes, no padding). Decoding uses serde's sequence path, which
/// caps its up-front allocation, so a corrupt count cannot ask for gigabytes.
fn serialize_bytes<S: serde::Serializer>(v: &[u8], s: S) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_bytes(v)
}

macro_rules! ros_message {
    ($t:ty, $name:literal) => {
        impl RosMessage for $t {
            const TYPE_NAME: &'static str = $name;
        }
    };
}

/// `builtin_interfaces/Time`: seconds and nanoseconds since the UNIX epoch (or sim start).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds within the second, 0..1e9.
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds; `None` when the seconds do not fit ROS's `int32` (after 2038-01-19).
    pub fn from_nanos(ns: u64) -> Option<Self> {
        let sec = i32::try_from(ns / 1_000_000_000).ok()?;
        Some(Self { sec, nanosec: (ns % 1_000_000_000) as u32 })
    }

    /// To nanoseconds; `None` for negative times or `nanosec >= 1e9`.
    pub fn to_nanos(&self) -> Option<u64> {
        let sec = u64::try_from(self.sec).ok()?;
        (self.nanosec < 1_000_000_000).then(|| sec * 1_000_000_000 + u64::from(self.nanosec))
    }
}

/// `std_msgs/Header`: time stamp and coordinate frame of the data.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Header {
    /// Acquisition time.
    pub stamp: Time,
    /// Frame the data is expressed in.
    pub frame_id: String,
}

/// `sensor_msgs/Image`: an uncompressed image.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Image {
    /// Stamp and optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding, e.g. `rgb8`, `16UC1`.
    pub encoding: String,
    /// 1 if multi-byte pixels are big-endian.
    pub is_bigendian: u8,
    /// Row length in bytes.
    pub step: u32,
    /// Pixel bytes, `step * height` of them.
    #[serde(serialize_with = "serialize_bytes")]
    pub data: Vec<u8>,
}

/// `sensor_msgs/CompressedImage`: a JPEG or PNG image.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct CompressedImage {
    /// Stamp and optical frame.
    pub header: Header,
    /// `jpeg` or `png` (image_transport also writes e.g. `rgb8; jpeg compressed bgr8`).
    pub format: String,
    /// Compressed bytes.
    #[serde(serialize_with = "serialize_bytes")]
    pub data: Vec<u8>,
}

/// `sensor_msgs/RegionOfInterest`: a sub-window of an image.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct RegionOfInterest {
    /// Leftmost column.
    pub x_offset: u32,
    /// Topmost row.
    pub y_offset: u32,
    /// Rows (0 = full image).
    pub height: u32,
    /// Columns (0 = full image).
    pub width: u32,
    /// Whether the ROI is to be rectified.
    pub do_rectify: bool,
}

/// `sensor_msgs/CameraInfo`: intrinsics and rectification of a camera.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CameraInfo {
    /// Stamp and optical frame.
    pub header: Header,
    /// Image rows.
    pub height: u32,
    /// Image columns.
    pub width: u32,
    /// `plumb_bob`, `rational_polynomial` or `equidistant`.
    pub distortion_model: String,
    /// Distortion coefficients (plumb_bob: k1, k2, t1, t2, k3).
    pub d: Vec<f64>,
    /// Intrinsic matrix, row-major 3x3.
    pub k: [f64; 9],
    /// Rectification rotation, row-major 3x3.
    pub r: [f64; 9],
    /// Projection matrix, row-major 3x4.
    pub p: [f64; 12],
    /// Horizontal binning (0 or 1 = none).
    pub binning_x: u32,
    /// Vertical binning (0 or 1 = none).
    pub binning_y: u32,
    /// Region of interest (all zero = full image).
    pub roi: RegionOfInterest,
}

/// `geometry_msgs/Point`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// z, metres.
    pub z: f64,
}

/// `geometry_msgs/Vector3`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    /// x component.
    pub x: f64,
    /// y component.
    pub y: f64,
    /// z component.
    pub z: f64,
}

/// `geometry_msgs/Quaternion` (x, y, z, w order on the wire).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// i component.
    pub x: f64,
    /// j component.
    pub y: f64,
    /// k component.
    pub z: f64,
    /// Real part.
    pub w: f64,
}

impl Default for Quaternion {
    /// The identity rotation, as in the ROS definition's defaults.
    fn default() -> Self {
        Self { x: 0.0, y: 0.0, z: 0.0, w: 1.0 }
    }
}

impl Quaternion {
    /// From a nalgebra unit quaternion.
    pub fn from_unit(q: &UnitQuaternion<f64>) -> Self {
        let q = q.quaternion();
        Self { x: q.i, y: q.j, z: q.k, w: q.w }
    }

    /// To a unit quaternion; `None` if non-finite or its norm is not within 1e-3 of 1.
    pub fn to_unit(&self) -> Option<UnitQuaternion<f64>> {
        let q = NaQuaternion::new(self.w, self.x, self.y, self.z);
        let n = q.norm();
        (n.is_finite() && (n - 1.0).abs() <= 1e-3).then(|| UnitQuaternion::from_quaternion(q))
    }
}

/// `geometry_msgs/Pose`: position and orientation.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    /// Position, metres.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// From an isometry (`parent_from_child`: the child's pose in the parent frame).
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        Self { position: Point { x: t.x, y: t.y, z: t.z }, orientation: Quaternion::from_unit(&iso.rotation) }
    }

    /// To an isometry; `None` if the orientation is not a unit quaternion or the position is not finite.
    pub fn to_isometry(&self) -> Option<Isometry3<f64>> {
        let p = self.position;
        let rot = self.orientation.to_unit()?;
        [p.x, p.y, p.z].iter().all(|v| v.is_finite()).then(|| Isometry3::from_parts(Translation3::new(p.x, p.y, p.z), rot))
    }
}

/// `geometry_msgs/PoseWithCovariance`: pose with 6x6 covariance (x, y, z, rot x, rot y, rot z).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6x6 covariance.
    #[serde(with = "fixed_array")]
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self { pose: Pose::default(), covariance: [0.0; 36] }
    }
}

/// `geometry_msgs/Twist`: linear and angular velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity, m/s.
    pub linear: Vector3,
    /// Angular velocity, rad/s.
    pub angular: Vector3,
}

/// `geometry_msgs/TwistWithCovariance`: twist with 6x6 covariance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Row-major 6x6 covariance.
    #[serde(with = "fixed_array")]
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self { twist: Twist::default(), covariance: [0.0; 36] }
    }
}

/// `geometry_msgs/Transform`: translation and rotation of a child frame in its parent.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    /// Translation, metres.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

impl Transform {
    /// From `parent_from_child`.
    pub fn from_isometry(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        Self { translation: Vector3 { x: t.x, y: t.y, z: t.z }, rotation: Quaternion::from_unit(&iso.rotation) }
    }

    /// To `parent_from_child`; `None` if the rotation is not a unit quaternion or the translation is not finite.
    pub fn to_isometry(&self) -> Option<Isometry3<f64>> {
        Pose { position: Point { x: self.translation.x, y: self.translation.y, z: self.translation.z }, orientation: self.rotation }
            .to_isometry()
    }
}

/// `geometry_msgs/TransformStamped`: one tf edge `header.frame_id` -> `child_frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: Transform,
}

/// `nav_msgs/Odometry`: pose in `header.frame_id`, twist in `child_frame_id`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    /// Stamp and parent (e.g. `map`, `odom`) frame.
    pub header: Header,
    /// Body frame, e.g. `base_link`.
    pub child_frame_id: String,
    /// Pose of the child frame in the parent frame.
    pub pose: PoseWithCovariance,
    /// Velocity of the child frame, expressed in the child frame.
    pub twist: TwistWithCovariance,
}

/// `sensor_msgs/NavSatStatus`: fix kind and satellite systems used.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct NavSatStatus {
    /// One of the `STATUS_*` constants.
    pub status: i8,
    /// Bit set of the `SERVICE_*` constants.
    pub service: u16,
}

impl NavSatStatus {
    /// No fix.
    pub const STATUS_NO_FIX: i8 = -1;
    /// Unaugmented fix.
    pub const STATUS_FIX: i8 = 0;
    /// Satellite-based augmentation.
    pub const STATUS_SBAS_FIX: i8 = 1;
    /// Ground-based augmentation (e.g. RTK).
    pub const STATUS_GBAS_FIX: i8 = 2;
    /// GPS.
    pub const SERVICE_GPS: u16 = 1;
    /// GLONASS.
    pub const SERVICE_GLONASS: u16 = 2;
    /// BeiDou (COMPASS).
    pub const SERVICE_COMPASS: u16 = 4;
    /// Galileo.
    pub const SERVICE_GALILEO: u16 = 8;
}

/// `sensor_msgs/NavSatFix`: WGS84 position of the antenna.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct NavSatFix {
    /// Stamp and antenna frame.
    pub header: Header,
    /// Fix status.
    pub status: NavSatStatus,
    /// Latitude, degrees, positive north.
    pub latitude: f64,
    /// Longitude, degrees, positive east.
    pub longitude: f64,
    /// Altitude above the WGS84 ellipsoid, metres.
    pub altitude: f64,
    /// Row-major 3x3 ENU position covariance, m^2.
    pub position_covariance: [f64; 9],
    /// One of the `COVARIANCE_TYPE_*` constants.
    pub position_covariance_type: u8,
}

impl NavSatFix {
    /// Covariance unknown.
    pub const COVARIANCE_TYPE_UNKNOWN: u8 = 0;
    /// Covariance approximated.
    pub const COVARIANCE_TYPE_APPROXIMATED: u8 = 1;
    /// Diagonal known.
    pub const COVARIANCE_TYPE_DIAGONAL_KNOWN: u8 = 2;
    /// Full covariance known.
    pub const COVARIANCE_TYPE_KNOWN: u8 = 3;
}

/// `geometry_msgs/PoseStamped`: a pose with a header. The suite writes and reads it on
/// `/local_xy_origin`, the origin convention of swri_transform_util and mapviz (position.x =
/// longitude, position.y = latitude, position.z = altitude, degrees and metres).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The pose.
    pub pose: Pose,
}

/// `tf2_msgs/TFMessage`: a batch of tf edges (`/tf`, `/tf_static`).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TfMessage {
    /// The edges.
    pub transforms: Vec<TransformStamped>,
}

ros_message!(Time, "builtin_interfaces/msg/Time");
ros_message!(Header, "std_msgs/msg/Header");
ros_message!(Image, "sensor_msgs/msg/Image");
ros_message!(CompressedImage, "sensor_msgs/msg/CompressedImage");
ros_message!(RegionOfInterest, "sensor_msgs/msg/RegionOfInterest");
ros_message!(CameraInfo, "sensor_msgs/msg/CameraInfo");
ros_message!(Point, "geometry_msgs/msg/Point");
ros_message!(Vector3, "geometry_msgs/msg/Vector3");
ros_message!(Quaternion, "geometry_msgs/msg/Quaternion");
ros_message!(Pose, "geometry_msgs/msg/Pose");
ros_message!(PoseWithCovariance, "geometry_msgs/msg/PoseWithCovariance");
ros_message!(Twist, "geometry_msgs/msg/Twist");
ros_message!(TwistWithCovariance, "geometry_msgs/msg/TwistWithCovariance");
ros_message!(Transform, "geometry_msgs/msg/Transform");
ros_message!(TransformStamped, "geometry_msgs/msg/TransformStamped");
ros_message!(Odometry, "nav_msgs/msg/Odometry");
ros_message!(NavSatStatus, "sensor_msgs/msg/NavSatStatus");
ros_message!(NavSatFix, "sensor_msgs/msg/NavSatFix");
ros_message!(TfMessage, "tf2_msgs/msg/TFMessage");
ros_message!(PoseStamped, "geometry_msgs/msg/PoseStamped");

/// ROS 2 Humble `.msg` definitions (comments dropped, fields, constants and defaults kept), keyed
/// by `pkg/Name`. Nested types are written package-qualified so that every parser resolves them
/// without guessing the package.
const DEFINITIONS: &[(&str, &str)] = &[
    ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n"),
    ("std_msgs/Header", "builtin_interfaces/Time stamp\nstring frame_id\n"),
    (
        "sensor_msgs/Image",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\nuint8 is_bigendian\nuint32 step\nuint8[] data\n",
    ),
    ("sensor_msgs/CompressedImage", "std_msgs/Header header\nstring format\nuint8[] data\n"),
    ("sensor_msgs/RegionOfInterest", "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n"),
    (
        "sensor_msgs/CameraInfo",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] d\n\
         float64[9] k\nfloat64[9] r\nfloat64[12] p\nuint32 binning_x\nuint32 binning_y\n\
         sensor_msgs/RegionOfInterest roi\n",
    ),
    ("geometry_msgs/Point", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n"),
    ("geometry_msgs/Quaternion", "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n"),
    ("geometry_msgs/Pose", "geometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"),
    ("geometry_msgs/PoseWithCovariance", "geometry_msgs/Pose pose\nfloat64[36] covariance\n"),
    ("geometry_msgs/PoseStamped", "std_msgs/Header header\ngeometry_msgs/Pose pose\n"),
    ("geometry_msgs/Twist", "geometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular\n"),
    ("geometry_msgs/TwistWithCovariance", "geometry_msgs/Twist twist\nfloat64[36] covariance\n"),
    ("geometry_msgs/Transform", "geometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation\n"),
    ("geometry_msgs/TransformStamped", "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/Transform transform\n"),
    (
        "nav_msgs/Odometry",
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
         geometry_msgs/TwistWithCovariance twist\n",
    ),
    (
        "sensor_msgs/NavSatStatus",
        "int8 STATUS_NO_FIX=-1\nint8 STATUS_FIX=0\nint8 STATUS_SBAS_FIX=1\nint8 STATUS_GBAS_FIX=2\n\
         int8 status\nuint16 SERVICE_GPS=1\nuint16 SERVICE_GLONASS=2\nuint16 SERVICE_COMPASS=4\n\
         uint16 SERVICE_GALILEO=8\nuint16 service\n",
    ),
    (
        "sensor_msgs/NavSatFix",
        "std_msgs/Header header\nsensor_msgs/NavSatStatus status\nfloat64 latitude\nfloat64 longitude\n\
         float64 altitude\nfloat64[9] position_covariance\nuint8 COVARIANCE_TYPE_UNKNOWN=0\n\
         uint8 COVARIANCE_TYPE_APPROXIMATED=1\nuint8 COVARIANCE_TYPE_DIAGONAL_KNOWN=2\n\
         uint8 COVARIANCE_TYPE_KNOWN=3\nuint8 position_covariance_type\n",
    ),
    ("tf2_msgs/TFMessage", "geometry_msgs/TransformStamped[] transforms\n"),
];

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "float32", "float64", "string",
    "wstring",
];

/// The separator rosbag2 and mcap-ros2-support put between definitions in one schema.
const SEPARATOR: &str = "================================================================================";

/// `pkg/msg/Name` or `pkg/Name` -> `pkg/Name`.
pub(crate) fn short_name(type_name: &str) -> String {
    type_name.replacen("/msg/", "/", 1)
}

pub(crate) fn definition(short: &str) -> Option<&'static str> {
    DEFINITIONS.iter().find(|(n, _)| *n == short).map(|(_, d)| *d)
}

/// Non-primitive field types of a definition, as `pkg/Name`, in field order.
fn dependencies(short: &str, def: &str) -> Vec<String> {
    let pkg = short.split('/').next().unwrap_or_default();
    def.lines()
        .filter_map(|line| {
            let line = line.split('#').next().unwrap_or_default().trim();
            let ty = line.split_whitespace().next()?;
            // Constants (`TYPE NAME=VALUE`) are always primitive; skip them by their `=`.
            if line.contains('=') && !line.contains("<=") {
                return None;
            }
            let base = ty.split(['[', '<']).next().unwrap_or(ty);
            if PRIMITIVES.contains(&base) {
                return None;
            }
            Some(if base.contains('/') { short_name(base) } else { format!("{pkg}/{base}") })
        })
        .collect()
}

/// The `ros2msg` schema text of a type (`pkg/msg/Name` or `pkg/Name`): its definition followed by
/// each transitive dependency as `====...====\nMSG: pkg/Name\n<definition>`, as rosbag2 writes it.
/// `None` if this module does not know the type or one of its dependencies.
pub fn schema_text(type_name: &str) -> Option<String> {
    let top = short_name(type_name);
    let mut text = definition(&top)?.to_string();
    let mut seen = vec![top.clone()];
    let mut stack: Vec<String> = dependencies(&top, definition(&top)?).into_iter().rev().collect();
    while let Some(dep) = stack.pop() {
        if seen.contains(&dep) {
            continue;
        }
        let def = definition(&dep)?;
        text.push_str(SEPARATOR);
        text.push_str("\nMSG: ");
        text.push_str(&dep);
        text.push('\n');
        text.push_str(def);
        stack.extend(dependencies(&dep, def).into_iter().rev());
        seen.push(dep);
    }
    Some(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn round_trip<T: RosMessage + PartialEq + std::fmt::Debug>(msg: &T) -> Vec<u8> {
        let bytes = encode(msg).expect("encode");
        assert_eq!(&bytes[..4], &[0, 1, 0, 0], "CDR_LE encapsulation header");
        let back: T = decode(&bytes).expect("decode");
        assert_eq!(&back, msg, "{}", T::TYPE_NAME);
        bytes
    }

    fn header() -> Header {
        Header { stamp: Time { sec: 1, nanosec: 2 }, frame_id: "ab".into() }
    }

    #[test]
    fn nav_sat_fix_byte_layout_matches_hand_computed_cdr() {
        let mut cov = [0.0; 9];
        cov[0] = 1.5;
        cov[8] = -2.0;
        let msg = NavSatFix {
            header: header(),
            status: NavSatStatus { status: NavSatStatus::STATUS_FIX, service: NavSatStatus::SERVICE_GPS },
            latitude: 53.25,
            longitude: -0.5,
            altitude: 30.0,
            position_covariance: cov,
            position_covariance_type: NavSatFix::COVARIANCE_TYPE_KNOWN,
        };
        let bytes = round_trip(&msg);
        let mut want = vec![0u8, 1, 0, 0]; // encapsulation CDR_LE, options 0
        want.extend(1i32.to_le_bytes()); // payload 0: stamp.sec
        want.extend(2u32.to_le_bytes()); // 4: stamp.nanosec
        want.extend(3u32.to_le_bytes()); // 8: frame_id length incl. NUL
        want.extend(b"ab\0"); // 12..15
        want.push(0); // 15: status.status (int8)
        want.extend(1u16.to_le_bytes()); // 16: status.service (2-aligned)
        want.extend([0u8; 6]); // 18..24: pad to 8 for float64
        want.extend(53.25f64.to_le_bytes()); // 24
        want.extend((-0.5f64).to_le_bytes()); // 32
        want.extend(30.0f64.to_le_bytes()); // 40
        for c in cov {
            want.extend(c.to_le_bytes()); // 48..120: fixed array, no length prefix
        }
        want.push(3); // 120: position_covariance_type
        assert_eq!(bytes, want);
    }

    #[test]
    fn odometry_covariance_is_a_fixed_array_of_36() {
        let mut msg = Odometry { header: header(), child_frame_id: "base_link".into(), ..Default::default() };
        msg.pose.covariance[35] = 7.0;
        msg.twist.covariance[0] = 0.25;
        msg.pose.pose.position.x = 1.0;
        let bytes = round_trip(&msg);
        // Header 15 bytes, child_frame_id at 16 (4 + 10) -> 30, pad to 32, then 7 + 36 + 6 + 36
        // float64s with no counts in between.
        assert_eq!(bytes.len(), 4 + 32 + (7 + 36 + 6 + 36) * 8);
        let last = bytes.len() - 36 * 8 - 6 * 8 - 8;
        assert_eq!(&bytes[last..last + 8], &7.0f64.to_le_bytes());
    }

    #[test]
    fn every_message_round_trips() {
        let img = Image {
            header: header(),
            height: 2,
            width: 1,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: 3,
            data: vec![1, 2, 3, 4, 5, 6],
        };
        let bytes = round_trip(&img);
        // u8 payload written in one go has the same layout as a u8 sequence: count + bytes.
        assert_eq!(&bytes[bytes.len() - 10..], &[6, 0, 0, 0, 1, 2, 3, 4, 5, 6]);
        round_trip(&CompressedImage { header: header(), format: "jpeg".into(), data: vec![9; 5] });
        let mut info = CameraInfo {
            header: header(),
            height: 6,
            width: 8,
            distortion_model: "plumb_bob".into(),
            d: vec![0.1, 0.0, 0.0, 0.0, 0.0],
            binning_x: 1,
            roi: RegionOfInterest { x_offset: 1, do_rectify: true, ..Default::default() },
            ..Default::default()
        };
        info.k[0] = 5.0;
        info.p[11] = 3.0;
        round_trip(&info);
        let iso = Isometry3::new(nalgebra::Vector3::new(1.0, 2.0, 3.0), nalgebra::Vector3::new(0.1, -0.2, 0.3));
        let tf = TransformStamped { header: header(), child_frame_id: "base_link".into(), transform: Transform::from_isometry(&iso) };
        round_trip(&TfMessage { transforms: vec![tf.clone(), tf] });
        round_trip(&Pose::from_isometry(&iso));
        round_trip(&Twist { linear: Vector3 { x: 1.0, y: 0.0, z: 0.0 }, angular: Vector3::default() });
        round_trip(&Time { sec: -5, nanosec: 7 });
        round_trip(&NavSatStatus { status: -1, service: 9 });
        let back = Pose::from_isometry(&iso).to_isometry().expect("unit");
        assert!((back.to_homogeneous() - iso.to_homogeneous()).norm() < 1e-12);
    }

    #[test]
    fn truncated_and_corrupt_bytes_give_errors() {
        let bytes = encode(&Image { data: vec![0; 100], ..Default::default() }).expect("encode");
        assert!(decode::<Image>(&bytes[..bytes.len() - 1]).is_err());
        let mut huge = bytes.clone();
        let n = huge.len();
        huge[n - 104..n - 100].copy_from_slice(&u32::MAX.to_le_bytes()); // data count
        assert!(decode::<Image>(&huge).is_err());
        assert!(decode::<Image>(&[]).is_err());
    }

    #[test]
    fn time_conversions() {
        assert_eq!(Time::from_nanos(1_500_000_001), Some(Time { sec: 1, nanosec: 500_000_001 }));
        assert_eq!(Time::from_nanos(u64::MAX), None);
        assert_eq!(Time { sec: 3, nanosec: 4 }.to_nanos(), Some(3_000_000_004));
        assert_eq!(Time { sec: -1, nanosec: 0 }.to_nanos(), None);
    }

    #[test]
    fn every_type_has_a_schema_with_all_dependencies() {
        fn check<T: RosMessage>() -> String {
            let s = schema_text(T::TYPE_NAME).unwrap_or_else(|| panic!("no schema for {}", T::TYPE_NAME));
            assert_eq!(s, T::schema_text());
            s
        }
        check::<Time>();
        check::<Header>();
        check::<Image>();
        check::<CompressedImage>();
        check::<RegionOfInterest>();
        check::<CameraInfo>();
        check::<Point>();
        check::<Vector3>();
        check::<Quaternion>();
        check::<Pose>();
        check::<PoseWithCovariance>();
        check::<Twist>();
        check::<TwistWithCovariance>();
        check::<Transform>();
        check::<TransformStamped>();
        check::<NavSatStatus>();
        check::<NavSatFix>();
        check::<PoseStamped>();
        let odom = check::<Odometry>();
        for dep in [
            "std_msgs/Header",
            "builtin_interfaces/Time",
            "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/Pose",
            "geometry_msgs/Point",
            "geometry_msgs/Quaternion",
            "geometry_msgs/TwistWithCovariance",
            "geometry_msgs/Twist",
            "geometry_msgs/Vector3",
        ] {
            assert_eq!(odom.matches(&format!("\n{SEPARATOR}\nMSG: {dep}\n")).count(), 1, "{dep} in {odom}");
        }
        let tf = check::<TfMessage>();
        assert!(tf.starts_with("geometry_msgs/TransformStamped[] transforms\n"), "{tf}");
        assert_eq!(tf.matches("MSG: ").count(), 6, "{tf}");
        for (name, def) in DEFINITIONS {
            for dep in dependencies(name, def) {
                assert!(definition(&dep).is_some(), "{name} needs {dep}");
            }
        }
    }
}
