//! ROS 1 serialisation (little-endian, no alignment, `u32` length before strings and sequences,
//! no NUL terminator) of the handful of types ingest needs, decoded into and encoded from the
//! [`crate::ros`] structs (the ROS 1 `Header.seq` is dropped on reading and written as the
//! message's sequence number; `time` is `u32 sec, u32 nsec`), and each type's ROS 1 message
//! definition and MD5 sum ([`definition_text`], [`md5sum`]) as a bag's connection header needs
//! them (the MD5 computed as genmsg does: constants, then fields with nested types replaced by
//! their own MD5).
//!
//! Hand-written rather than `roslibrust_serde_rosmsg`: ROS 1 and ROS 2 spell these types the same
//! field for field except the header, so one small cursor reader maps them onto the structs we
//! already have (one set of structs for both encodings) and every read is bounds-checked, so a
//! corrupt length gives an error naming the byte, never a panic or a huge allocation.

use md5::{Digest, Md5};

use crate::ros::{
    CameraInfo, CompressedImage, Header, Image, NavSatFix, NavSatStatus, Odometry, Point, Pose, PoseStamped, PoseWithCovariance,
    Quaternion, RegionOfInterest, Time, Transform, TransformStamped, Twist, TwistWithCovariance, Vector3,
};
use crate::ros::{RosMessage, TfMessage};

/// A cursor over ROS 1 bytes.
pub struct Reader<'a> {
    buf: &'a [u8],
    pos: usize,
}

/// Decoding failed at this byte: what was being read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Ros1Error {
    /// Byte position in the message.
    pub pos: usize,
    /// What was being read.
    pub what: String,
}

impl std::fmt::Display for Ros1Error {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "truncated or corrupt at byte {}: {}", self.pos, self.what)
    }
}

type R<T> = std::result::Result<T, Ros1Error>;

impl<'a> Reader<'a> {
    /// Starts at byte 0.
    pub fn new(buf: &'a [u8]) -> Self {
        Self { buf, pos: 0 }
    }

    fn take(&mut self, n: usize, what: &str) -> R<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.buf.len());
        match end {
            Some(e) => {
                let s = &self.buf[self.pos..e];
                self.pos = e;
                Ok(s)
            }
            None => Err(Ros1Error { pos: self.pos, what: format!("{what} needs {n} bytes, {} left", self.buf.len() - self.pos) }),
        }
    }
    fn u8(&mut self, what: &str) -> R<u8> {
        Ok(self.take(1, what)?[0])
    }
    fn u16(&mut self, what: &str) -> R<u16> {
        Ok(u16::from_le_bytes(self.take(2, what)?.try_into().unwrap_or_default()))
    }
    fn u32(&mut self, what: &str) -> R<u32> {
        Ok(u32::from_le_bytes(self.take(4, what)?.try_into().unwrap_or_default()))
    }
    fn f64(&mut self, what: &str) -> R<f64> {
        Ok(f64::from_le_bytes(self.take(8, what)?.try_into().unwrap_or_default()))
    }
    fn string(&mut self, what: &str) -> R<String> {
        let n = self.u32(what)? as usize;
        Ok(String::from_utf8_lossy(self.take(n, what)?).into_owned())
    }
    fn bytes(&mut self, what: &str) -> R<Vec<u8>> {
        let n = self.u32(what)? as usize;
        Ok(self.take(n, what)?.to_vec())
    }
    fn f64s<const N: usize>(&mut self, what: &str) -> R<[f64; N]> {
        let mut a = [0.0; N];
        for v in a.iter_mut() {
            *v = self.f64(what)?;
        }
        Ok(a)
    }
    fn f64_seq(&mut self, what: &str) -> R<Vec<f64>> {
        let n = self.u32(what)? as usize;
        if n.saturating_mul(8) > self.buf.len() - self.pos {
            return Err(Ros1Error { pos: self.pos, what: format!("{what}: {n} doubles do not fit") });
        }
        (0..n).map(|_| self.f64(what)).collect()
    }
    fn time(&mut self) -> R<Time> {
        let sec = self.u32("stamp.sec")?;
        let nanosec = self.u32("stamp.nsec")?;
        Ok(Time { sec: i32::try_from(sec).unwrap_or(i32::MAX), nanosec })
    }
    fn header(&mut self) -> R<Header> {
        let _seq = self.u32("header.seq")?;
        let stamp = self.time()?;
        Ok(Header { stamp, frame_id: self.string("header.frame_id")? })
    }
    fn vec3(&mut self, what: &str) -> R<Vector3> {
        let [x, y, z] = self.f64s::<3>(what)?;
        Ok(Vector3 { x, y, z })
    }
    fn quat(&mut self, what: &str) -> R<Quaternion> {
        let [x, y, z, w] = self.f64s::<4>(what)?;
        Ok(Quaternion { x, y, z, w })
    }
}

/// A type decodable from ROS 1 bytes.
pub trait Ros1Decode: Sized {
    /// Reads one value.
    fn read(r: &mut Reader<'_>) -> R<Self>;
}

/// Decodes a whole message (trailing bytes are ignored, as for CDR).
pub fn decode<T: Ros1Decode>(bytes: &[u8]) -> R<T> {
    T::read(&mut Reader::new(bytes))
}

impl Ros1Decode for Image {
    fn read(r: &mut Reader<'_>) -> R<Self> {
        Ok(Image {
            header: r.header()?,
            height: r.u32("height")?,
            width: r.u32("width")?,
            encoding: r.string("encoding")?,
            is_bigendian: r.u8("is_bigendian")?,
            step: r.u32("step")?,
            data: r.bytes("data")?,
        })
    }
}

impl Ros1Decode for CompressedImage {
    fn read(r: &mut Reader<'_>) -> R<Self> {
        Ok(CompressedImage { header: r.header()?, format: r.string("format")?, data: r.bytes("data")? })
    }
}

impl Ros1Decode for CameraInfo {
    fn read(r: &mut Reader<'_>) -> R<Self> {
        Ok(CameraInfo {
            header: r.header()?,
            height: r.u32("height")?,
            width: r.u32("width")?,
            distortion_model: r.string("distortion_model")?,
            d: r.f64_seq("D")?,
            k: r.f64s::<9>("K")?,
            r: r.f64s::<9>("R")?,
            p: r.f64s::<12>("P")?,
            binning_x: r.u32("binning_x")?,
            binning_y: r.u32("binning_y")?,
            roi: RegionOfInterest {
                x_offset: r.u32("roi")?,
                y_offset: r.u32("roi")?,
                height: r.u32("roi")?,
                width: r.u32("roi")?,
                do_rectify: r.u8("roi")? != 0,
            },
        })
    }
}

impl Ros1Decode for Odometry {
    fn read(r: &mut Reader<'_>) -> R<Self> {
        let header = r.header()?;
        let child_frame_id = r.string("child_frame_id")?;
        let p = r.vec3("pose.position")?;
        let pose = Pose { position: Point { x: p.x, y: p.y, z: p.z }, orientation: r.quat("pose.orientation")? };
        let pose = PoseWithCovariance { pose, covariance: r.f64s::<36>("pose.covariance")? };
        let twist = Twist { linear: r.vec3("twist.linear")?, angular: r.vec3("twist.angular")? };
        let twist = TwistWithCovariance { twist, covariance: r.f64s::<36>("twist.covariance")? };
        Ok(Odometry { header, child_frame_id, pose, twist })
    }
}

impl Ros1Decode for NavSatFix {
    fn read(r: &mut Reader<'_>) -> R<Self> {
        Ok(NavSatFix {
            header: r.header()?,
            status: NavSatStatus { status: r.u8("status.status")? as i8, service: r.u16("status.service")? },
            latitude: r.f64("latitude")?,
            longitude: r.f64("longitude")?,
            altitude: r.f64("altitude")?,
            position_covariance: r.f64s::<9>("position_covariance")?,
            position_covariance_type: r.u8("position_covariance_type")?,
        })
    }
}

impl Ros1Decode for TfMessage {
    fn read(r: &mut Reader<'_>) -> R<Self> {
        let n = r.u32("transforms")? as usize;
        // Each edge takes at least 12 + 4 + 4 + 56 bytes: cap before allocating.
        if n.saturating_mul(76) > r.buf.len() - r.pos {
            return Err(Ros1Error { pos: r.pos, what: format!("transforms: {n} edges do not fit") });
        }
        let mut transforms = Vec::with_capacity(n);
        for _ in 0..n {
            let header = r.header()?;
            let child_frame_id = r.string("child_frame_id")?;
            let transform = Transform { translation: r.vec3("translation")?, rotation: r.quat("rotation")? };
            transforms.push(TransformStamped { header, child_frame_id, transform });
        }
        Ok(TfMessage { transforms })
    }
}

impl Ros1Decode for PoseStamped {
    fn read(r: &mut Reader<'_>) -> R<Self> {
        let header = r.header()?;
        let p = r.vec3("pose.position")?;
        Ok(PoseStamped { header, pose: Pose { position: Point { x: p.x, y: p.y, z: p.z }, orientation: r.quat("pose.orientation")? } })
    }
}

/// Appends ROS 1 bytes to a buffer; `seq` is written into every `Header.seq`.
pub struct Writer {
    buf: Vec<u8>,
    seq: u32,
}

impl Writer {
    fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    fn u16(&mut self, v: u16) {
        self.buf.extend(v.to_le_bytes());
    }
    fn u32(&mut self, v: u32) {
        self.buf.extend(v.to_le_bytes());
    }
    fn f64(&mut self, v: f64) {
        self.buf.extend(v.to_le_bytes());
    }
    fn len(&mut self, n: usize) {
        // Messages here are far below 4 GiB; a longer field could not be written in ROS 1 at all.
        self.u32(u32::try_from(n).unwrap_or(u32::MAX));
    }
    fn string(&mut self, s: &str) {
        self.len(s.len());
        self.buf.extend(s.as_bytes());
    }
    fn bytes(&mut self, b: &[u8]) {
        self.len(b.len());
        self.buf.extend(b);
    }
    fn f64s(&mut self, a: &[f64]) {
        a.iter().for_each(|v| self.f64(*v));
    }
    fn header(&mut self, h: &Header) {
        self.u32(self.seq);
        self.u32(h.stamp.sec.max(0) as u32);
        self.u32(h.stamp.nanosec);
        self.string(&h.frame_id);
    }
    fn vec3(&mut self, v: &Vector3) {
        self.f64s(&[v.x, v.y, v.z]);
    }
    fn pose(&mut self, p: &Pose) {
        let (t, q) = (&p.position, &p.orientation);
        self.f64s(&[t.x, t.y, t.z, q.x, q.y, q.z, q.w]);
    }
}

/// A type encodable as ROS 1 bytes.
pub trait Ros1Encode {
    /// Appends the value.
    fn write(&self, w: &mut Writer);
}

/// Encodes a whole message with header sequence number `seq`.
pub fn encode<T: Ros1Encode>(msg: &T, seq: u32) -> Vec<u8> {
    let mut w = Writer { buf: Vec::new(), seq };
    msg.write(&mut w);
    w.buf
}

impl Ros1Encode for Image {
    fn write(&self, w: &mut Writer) {
        w.header(&self.header);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.bytes(&self.data);
    }
}

impl Ros1Encode for CompressedImage {
    fn write(&self, w: &mut Writer) {
        w.header(&self.header);
        w.string(&self.format);
        w.bytes(&self.data);
    }
}

impl Ros1Encode for CameraInfo {
    fn write(&self, w: &mut Writer) {
        w.header(&self.header);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.len(self.d.len());
        w.f64s(&self.d);
        w.f64s(&self.k);
        w.f64s(&self.r);
        w.f64s(&self.p);
        w.u32(self.binning_x);
        w.u32(self.binning_y);
        let roi = &self.roi;
        [roi.x_offset, roi.y_offset, roi.height, roi.width].into_iter().for_each(|v| w.u32(v));
        w.u8(roi.do_rectify as u8);
    }
}

impl Ros1Encode for Odometry {
    fn write(&self, w: &mut Writer) {
        w.header(&self.header);
        w.string(&self.child_frame_id);
        w.pose(&self.pose.pose);
        w.f64s(&self.pose.covariance);
        w.vec3(&self.twist.twist.linear);
        w.vec3(&self.twist.twist.angular);
        w.f64s(&self.twist.covariance);
    }
}

impl Ros1Encode for NavSatFix {
    fn write(&self, w: &mut Writer) {
        w.header(&self.header);
        w.u8(self.status.status as u8);
        w.u16(self.status.service);
        w.f64s(&[self.latitude, self.longitude, self.altitude]);
        w.f64s(&self.position_covariance);
        w.u8(self.position_covariance_type);
    }
}

impl Ros1Encode for TfMessage {
    fn write(&self, w: &mut Writer) {
        w.len(self.transforms.len());
        for t in &self.transforms {
            w.header(&t.header);
            w.string(&t.child_frame_id);
            w.vec3(&t.transform.translation);
            let q = &t.transform.rotation;
            w.f64s(&[q.x, q.y, q.z, q.w]);
        }
    }
}

impl Ros1Encode for PoseStamped {
    fn write(&self, w: &mut Writer) {
        w.header(&self.header);
        w.pose(&self.pose);
    }
}

/// The ROS 1 (Noetic) `.msg` definitions that differ from the ROS 2 ones in [`crate::ros`]
/// (comments dropped, nested types package-qualified): the header has `seq` and a `time`,
/// `CameraInfo` spells its matrices `D`, `K`, `R`, `P`, and ROS 1 has no field defaults. Every
/// other type reads the same in both.
const ROS1_DEFINITIONS: &[(&str, &str)] = &[
    ("std_msgs/Header", "uint32 seq\ntime stamp\nstring frame_id\n"),
    (
        "sensor_msgs/CameraInfo",
        "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\nfloat64[] D\n\
         float64[9] K\nfloat64[9] R\nfloat64[12] P\nuint32 binning_x\nuint32 binning_y\n\
         sensor_msgs/RegionOfInterest roi\n",
    ),
    ("geometry_msgs/Quaternion", "float64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"),
];

/// The types this module encodes and decodes, with their dependencies.
const TYPES: &[&str] = &[
    "std_msgs/Header",
    "sensor_msgs/Image",
    "sensor_msgs/CompressedImage",
    "sensor_msgs/RegionOfInterest",
    "sensor_msgs/CameraInfo",
    "geometry_msgs/Point",
    "geometry_msgs/Vector3",
    "geometry_msgs/Quaternion",
    "geometry_msgs/Pose",
    "geometry_msgs/PoseStamped",
    "geometry_msgs/PoseWithCovariance",
    "geometry_msgs/Twist",
    "geometry_msgs/TwistWithCovariance",
    "geometry_msgs/Transform",
    "geometry_msgs/TransformStamped",
    "nav_msgs/Odometry",
    "sensor_msgs/NavSatStatus",
    "sensor_msgs/NavSatFix",
    "tf2_msgs/TFMessage",
];

const BUILTINS: &[&str] = &[
    "bool", "byte", "char", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64", "float32", "float64", "string",
    "time", "duration",
];

const SEPARATOR: &str = "================================================================================";

fn definition(short: &str) -> Option<&'static str> {
    match ROS1_DEFINITIONS.iter().find(|(n, _)| *n == short) {
        Some((_, d)) => Some(d),
        None => TYPES.contains(&short).then(|| crate::ros::definition(short)).flatten(),
    }
}

/// One line of a definition: `(type, name, Some(value))` for a constant, `(type, name, None)` for a field.
fn parse_line(line: &str) -> Option<(&str, &str, Option<&str>)> {
    let line = line.trim();
    let (ty, rest) = line.split_once(' ')?;
    match rest.split_once('=') {
        Some((name, value)) => Some((ty, name.trim(), Some(value.trim()))),
        None => Some((ty, rest.trim(), None)),
    }
}

fn base_type(ty: &str) -> &str {
    ty.split('[').next().unwrap_or(ty)
}

/// The ROS 1 MD5 sum of a type (`pkg/msg/Name` or `pkg/Name`), as genmsg computes it; `None` if
/// this module does not know the type or a dependency.
pub fn md5sum(type_name: &str) -> Option<String> {
    let short = crate::ros::short_name(type_name);
    let def = definition(&short)?;
    let lines: Vec<_> = def.lines().filter_map(parse_line).collect();
    let mut text = String::new();
    for (ty, name, value) in &lines {
        if let Some(v) = value {
            text.push_str(&format!("{ty} {name}={v}\n"));
        }
    }
    for (ty, name, value) in &lines {
        if value.is_some() {
            continue;
        }
        if BUILTINS.contains(&base_type(ty)) {
            text.push_str(&format!("{ty} {name}\n"));
        } else {
            text.push_str(&format!("{} {name}\n", md5sum(base_type(ty))?));
        }
    }
    let digest = Md5::digest(text.trim_end().as_bytes());
    Some(digest.iter().map(|b| format!("{b:02x}")).collect())
}

/// The full ROS 1 message definition of a type as `rosbag record` stores it in the connection
/// header: its definition, then each transitive dependency after a `====` line and `MSG: pkg/Name`.
pub fn definition_text(type_name: &str) -> Option<String> {
    let top = crate::ros::short_name(type_name);
    let mut text = definition(&top)?.to_string();
    let mut seen = vec![top.clone()];
    let deps = |def: &str| -> Vec<String> {
        def.lines()
            .filter_map(parse_line)
            .filter(|(ty, _, v)| v.is_none() && !BUILTINS.contains(&base_type(ty)))
            .map(|(ty, _, _)| base_type(ty).to_string())
            .collect()
    };
    let mut stack: Vec<String> = deps(definition(&top)?).into_iter().rev().collect();
    while let Some(dep) = stack.pop() {
        if seen.contains(&dep) {
            continue;
        }
        let def = definition(&dep)?;
        text.push_str(&format!("{SEPARATOR}\nMSG: {dep}\n{def}"));
        stack.extend(deps(def).into_iter().rev());
        seen.push(dep);
    }
    Some(text)
}

/// A message type both encodings can carry: what the session writer takes.
pub trait AnyRosMessage: RosMessage + Ros1Encode {}
impl<T: RosMessage + Ros1Encode> AnyRosMessage for T {}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ros::{RosMessage, short_name};

    fn round_trip<T: RosMessage + Ros1Encode + Ros1Decode + PartialEq + std::fmt::Debug>(msg: &T) {
        let bytes = encode(msg, 7);
        assert_eq!(&decode::<T>(&bytes).expect("decode"), msg, "{}", T::TYPE_NAME);
        for cut in [0, bytes.len() / 2, bytes.len().saturating_sub(1)] {
            assert!(decode::<T>(&bytes[..cut]).is_err(), "{} cut at {cut}", T::TYPE_NAME);
        }
    }

    #[test]
    fn every_type_round_trips_through_ros1_bytes() {
        let h = Header { stamp: Time { sec: 5, nanosec: 9 }, frame_id: "camera".into() };
        round_trip(&Image { header: h.clone(), height: 1, width: 2, encoding: "rgb8".into(), is_bigendian: 0, step: 6, data: vec![1; 6] });
        round_trip(&CompressedImage { header: h.clone(), format: "jpeg".into(), data: vec![0xFF, 0xD8, 3] });
        let mut info = CameraInfo {
            header: h.clone(),
            height: 3,
            width: 4,
            distortion_model: "plumb_bob".into(),
            d: vec![0.1; 5],
            ..Default::default()
        };
        info.k[2] = 1.5;
        info.p[11] = -2.0;
        info.roi.do_rectify = true;
        round_trip(&info);
        let mut odo = Odometry { header: h.clone(), child_frame_id: "base_link".into(), ..Default::default() };
        odo.pose.covariance[35] = 4.0;
        odo.twist.twist.angular.z = 0.5;
        round_trip(&odo);
        round_trip(&NavSatFix {
            header: h.clone(),
            status: NavSatStatus { status: -1, service: 2 },
            latitude: 53.2,
            longitude: -0.5,
            altitude: 30.0,
            position_covariance: [0.25; 9],
            position_covariance_type: 3,
        });
        let tf = TransformStamped { header: h.clone(), child_frame_id: "a".into(), transform: Transform::default() };
        round_trip(&TfMessage { transforms: vec![tf.clone(), tf] });
        round_trip(&PoseStamped { header: h, pose: Pose::default() });
    }

    #[test]
    fn header_layout_has_seq_then_unsigned_time() {
        let bytes =
            encode(&PoseStamped { header: Header { stamp: Time { sec: 1, nanosec: 2 }, frame_id: "ab".into() }, ..Default::default() }, 9);
        assert_eq!(&bytes[..18], &[9, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 2, 0, 0, 0, b'a', b'b']);
        assert_eq!(bytes.len(), 18 + 7 * 8);
    }

    /// The MD5 sums ROS 1 Noetic ships (`rosmsg md5 <type>`): a wrong definition or a wrong
    /// algorithm changes them, and `rosbag play` would refuse the connection.
    #[test]
    fn md5_sums_are_the_ones_ros1_publishes() {
        for (t, want) in [
            ("std_msgs/Header", "2176decaecbce78abc3b96ef049fabed"),
            ("sensor_msgs/Image", "060021388200f6f0f447d0fcd9c64743"),
            ("sensor_msgs/CompressedImage", "8f7a12909da2c9d3332d540a0977563f"),
            ("sensor_msgs/CameraInfo", "c9a58c1b0b154e0e6da7578cb991d214"),
            ("nav_msgs/Odometry", "cd5e73d190d741a2f92e81eda573aca7"),
            ("sensor_msgs/NavSatFix", "2d3a8cd499b9b4a0249fb98fd05cfa48"),
            ("tf2_msgs/TFMessage", "94810edda583a504dfda3829e70d7eec"),
            ("geometry_msgs/PoseStamped", "d3812c3cbc69362b77dc0b19b345f8f5"),
        ] {
            assert_eq!(md5sum(t).as_deref(), Some(want), "{t}");
        }
        for name in TYPES {
            assert!(md5sum(name).is_some() && definition_text(name).is_some(), "{name}");
            assert!(!definition(name).is_some_and(|d| d.contains("builtin_interfaces")), "{name}: a ROS 2 type in ROS 1");
        }
        let odom = definition_text(&short_name(Odometry::TYPE_NAME)).expect("odometry");
        assert!(odom.starts_with("std_msgs/Header header\n") && odom.contains("\nMSG: geometry_msgs/Quaternion\n"), "{odom}");
        assert_eq!(odom.matches("MSG: ").count(), 8, "{odom}");
    }
}
