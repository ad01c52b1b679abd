//! ROS 1 serialisation (little-endian, no alignment, `u32` length before strings and sequences,
//! no NUL terminator) of the handful of types ingest needs, decoded into the [`crate::ros`]
//! structs (the ROS 1 `Header.seq` is dropped; `time` is `u32 sec, u32 nsec`).
//!
//! Hand-written rather than `roslibrust_serde_rosmsg`: ROS 1 and ROS 2 spell these types the same
//! field for field except the header, so one small cursor reader maps them onto the structs we
//! already have (one set of structs for both encodings) and every read is bounds-checked, so a
//! corrupt length gives an error naming the byte, never a panic or a huge allocation.

use crate::ros::TfMessage;
use crate::ros::{
    CameraInfo, CompressedImage, Header, Image, NavSatFix, NavSatStatus, Odometry, Point, Pose, PoseWithCovariance, Quaternion,
    RegionOfInterest, Time, Transform, TransformStamped, Twist, TwistWithCovariance, Vector3,
};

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
