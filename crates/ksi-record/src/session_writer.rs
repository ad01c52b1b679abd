//! Writes a simulated or recorded session as a robot recording: a ROS 2 MCAP file (CDR
//! messages, `ros2msg` schemas) or, for a path ending in `.bag`, a ROS 1 bag (ROS 1 messages,
//! definitions and MD5 sums as `rosbag record` stores them; [`crate::bag_writer`]).
//!
//! In: the camera intrinsics, the camera's mounting on the robot (`base_from_camera`) and one
//! [`RecordedFrame`] per time step (RGB, optional depth, `world_from_camera`). Out: one `.mcap`
//! file that Foxglove, `ros2 bag play` (rosbag2 MCAP storage) and the ingest stage read, or one
//! `.bag` that `rosbag`, the PyPI `rosbags` reader and the ingest read, with:
//!
//! | topic | type | per frame |
//! | --- | --- | --- |
//! | `/camera/color/image_raw` or `.../compressed` | `sensor_msgs/Image` rgb8 or `CompressedImage` jpeg | 1 |
//! | `/camera/color/camera_info` | `sensor_msgs/CameraInfo` (plumb_bob, R = I) | 1 |
//! | `/camera/depth/image_raw` | `sensor_msgs/Image` 16UC1, millimetres (only with depth) | 1 |
//! | `/odometry/gt` ([`RecordingOptions::pose_topic`]) | `nav_msgs/Odometry` map -> base_link | 1 |
//! | `/odom` (with [`RecordingOptions::wheel_odometry`]) | `nav_msgs/Odometry` odom -> base_link | 1 |
//! | `/gps/fix` | `sensor_msgs/NavSatFix` of base_link (or the antenna) | 1, or 0 in a dropout |
//! | `/tf` | `tf2_msgs/TFMessage` map -> base_link | 1 |
//! | `/tf_static` | `tf2_msgs/TFMessage` base_link -> camera optical frame | once, at the first frame |
//! | `/local_xy_origin` | `geometry_msgs/PoseStamped` the map frame's datum | once, at the first frame |
//!
//! The world frame is taken as the `map` frame and as local ENU (x east, y north, z up) around
//! [`GeoOrigin`]. The ingest needs that datum to put the GNSS fixes into the map frame; it is
//! written twice: on `/local_xy_origin` in the convention of swri_transform_util and mapviz
//! (position.x = longitude, y = latitude, z = altitude), which both containers can carry, and in
//! an MCAP file also as a metadata record named [`DATUM_METADATA`] (`lat_deg`, `lon_deg`,
//! `alt_m`). A ROS 1 bag has no zstd: its chunks are lz4 unless [`Compression::None`].
//!
//! [`SessionWriter::write_frame`] writes the given pose on the pose topic and a fix at it
//! (what a ground-truth recording has). A robot-like recording ([`SessionWriter::write_robot_frame`])
//! carries what a robot's sensors report instead: the pose topic named like the robot's fused
//! RTK-GNSS/INS pose (`/odometry/gps`, as in the BLT recordings), drifting wheel odometry on
//! `/odom`, and consumer-grade GNSS fixes with their own noise and dropouts ([`RobotReadings`]).
//! The file is written to a hidden temporary sibling and renamed into place by
//! [`SessionWriter::finish`]; a writer dropped without `finish` deletes its temporary file,
//! so `path` never holds a half-written recording.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use ksi_core::camera::DistortionModel;
use ksi_core::{Camera, Pose};
use nalgebra::Vector3 as NaVector3;

use crate::bag_writer::{BagCompression, BagTopic, BagWriter};
use crate::error::{RecordError, Result};
pub use crate::geo::GeoOrigin;
use crate::ros::{self, RosMessage};
use crate::ros1::{self, AnyRosMessage};

/// Topic names written by [`SessionWriter`] (ROS 2 / realsense-ros style).
pub mod topics {
    /// Uncompressed colour image (`sensor_msgs/Image`, rgb8).
    pub const COLOR_RAW: &str = "/camera/color/image_raw";
    /// JPEG colour image (`sensor_msgs/CompressedImage`).
    pub const COLOR_COMPRESSED: &str = "/camera/color/image_raw/compressed";
    /// Colour intrinsics (`sensor_msgs/CameraInfo`).
    pub const COLOR_INFO: &str = "/camera/color/camera_info";
    /// Depth registered to the colour image (`sensor_msgs/Image`, 16UC1 millimetres).
    pub const DEPTH_RAW: &str = "/camera/depth/image_raw";
    /// Ground-truth odometry of base_link in map (`nav_msgs/Odometry`).
    pub const ODOMETRY_GT: &str = "/odometry/gt";
    /// A robot's fused RTK-GNSS/INS pose of base_link in map (`nav_msgs/Odometry`; the BLT name).
    pub const ODOMETRY_FUSED: &str = "/odometry/gps";
    /// Wheel odometry of base_link in the odom frame (`nav_msgs/Odometry`; drifts).
    pub const WHEEL_ODOMETRY: &str = "/odom";
    /// GNSS fix of base_link (`sensor_msgs/NavSatFix`).
    pub const GPS_FIX: &str = "/gps/fix";
    /// Dynamic transforms (`tf2_msgs/TFMessage`).
    pub const TF: &str = "/tf";
    /// Static transforms (`tf2_msgs/TFMessage`).
    pub const TF_STATIC: &str = "/tf_static";
    /// The map frame's datum (`geometry_msgs/PoseStamped`, swri_transform_util convention:
    /// position.x = longitude, y = latitude, z = altitude).
    pub const LOCAL_XY_ORIGIN: &str = "/local_xy_origin";
}

/// How colour frames are stored.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ImageFormat {
    /// `sensor_msgs/Image`, encoding `rgb8` (lossless, large).
    #[default]
    Raw,
    /// `sensor_msgs/CompressedImage`, format `jpeg`, at this quality (1..=100).
    Jpeg {
        /// JPEG quality, 1..=100.
        quality: u8,
    },
}

/// Chunk compression of the recording (a ROS 1 bag writes lz4 for either compressing choice).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Compression {
    /// Uncompressed chunks.
    None,
    /// zstd (the default; what rosbag2 and Foxglove write).
    #[default]
    Zstd,
    /// LZ4 (faster, larger).
    Lz4,
}

/// Frame names used in headers and tf.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameIds {
    /// Fixed world frame (`map`).
    pub map: String,
    /// Robot body frame (`base_link`, REP 103: x forward, y left, z up).
    pub base_link: String,
    /// Camera frame with OpenCV axes (`camera_optical_frame`).
    pub camera_optical: String,
}

impl Default for FrameIds {
    fn default() -> Self {
        Self { map: "map".into(), base_link: "base_link".into(), camera_optical: "camera_optical_frame".into() }
    }
}

/// Options of [`SessionWriter`], for either container.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingOptions {
    /// Raw rgb8 or JPEG colour frames.
    pub image_format: ImageFormat,
    /// Write `/camera/depth/image_raw`; every frame must then carry depth.
    pub with_depth: bool,
    /// Geodetic position of the world origin (world = local ENU) for `/gps/fix`.
    pub geo_origin: GeoOrigin,
    /// Camera mounting: camera optical frame -> base_link.
    pub base_from_camera: Pose,
    /// Frame names.
    pub frame_ids: FrameIds,
    /// Chunk compression.
    pub compression: Compression,
    /// Standard deviation (m) written in the NavSatFix covariance (diagonal, type KNOWN) by
    /// [`SessionWriter::write_frame`] (robot frames carry their own).
    pub gps_sigma_m: f64,
    /// Topic of the map -> base_link pose ([`topics::ODOMETRY_GT`] by default).
    pub pose_topic: String,
    /// Also write wheel odometry on [`topics::WHEEL_ODOMETRY`]; every frame must then be written
    /// with [`SessionWriter::write_robot_frame`].
    pub wheel_odometry: bool,
}

/// Name of the MCAP metadata record that holds the geodetic origin of the map frame.
pub const DATUM_METADATA: &str = "ksi.datum";

/// One GNSS fix as a receiver reports it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GnssReading {
    /// Antenna position in the world (map, local ENU) frame, metres.
    pub world_xyz: [f64; 3],
    /// Horizontal standard deviation the receiver claims, metres (vertical: twice that).
    pub sigma_m: f64,
}

/// What a robot's own sensors report at one frame, beside the image and the fused pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotReadings {
    /// Wheel odometry: the camera optical frame -> odom (drifts; only relative motion is right).
    pub odom_from_camera: Pose,
    /// The GNSS fix at this frame, `None` in a dropout (no message is written).
    pub gnss: Option<GnssReading>,
}

impl Default for RecordingOptions {
    /// Raw images, no depth, Bacchus origin, camera at base_link looking forward (x forward),
    /// zstd, 2 cm GPS sigma (an RTK-grade fix).
    fn default() -> Self {
        Self {
            image_format: ImageFormat::Raw,
            with_depth: false,
            geo_origin: GeoOrigin::default(),
            base_from_camera: Pose::from_parts(nalgebra::Translation3::identity(), ksi_core::pose::body_from_optical()),
            frame_ids: FrameIds::default(),
            compression: Compression::Zstd,
            gps_sigma_m: 0.02,
            pose_topic: topics::ODOMETRY_GT.into(),
            wheel_odometry: false,
        }
    }
}

/// One time step of a session.
#[derive(Debug, Clone, Copy)]
pub struct RecordedFrame<'a> {
    /// Time stamp, nanoseconds (UNIX time for recordings; sim time otherwise).
    pub stamp_ns: u64,
    /// Image width; must equal the camera's.
    pub width: u32,
    /// Image height; must equal the camera's.
    pub height: u32,
    /// RGB bytes, `width * height * 3`, row-major.
    pub rgb: &'a [u8],
    /// z-depth in millimetres, `width * height`, 0 = no data.
    pub depth_mm: Option<&'a [u16]>,
    /// Camera optical frame -> world.
    pub world_from_camera: Pose,
}

/// Writer and channel ids, or what was being set up when the mcap crate failed.
type SetupResult = std::result::Result<(mcap::Writer<BufWriter<File>>, Channels), (String, mcap::McapError)>;

/// The container being written.
enum Sink {
    /// An MCAP file, written to `tmp` until finished.
    Mcap { writer: Box<mcap::Writer<BufWriter<File>>>, tmp: PathBuf },
    /// A ROS 1 bag (the bag writer owns its temporary file).
    Bag(Box<BagWriter>),
}

/// Channel (MCAP) or connection (bag) ids per stream.
struct Channels {
    color: u16,
    info: u16,
    depth: Option<u16>,
    odom: u16,
    wheel: Option<u16>,
    gps: u16,
    tf: u16,
    tf_static: u16,
    origin: u16,
}

/// Streams a session into an MCAP file or a ROS 1 bag; see the module docs for topics and atomicity.
pub struct SessionWriter {
    /// `None` once finished or failed beyond repair.
    sink: Option<Sink>,
    path: PathBuf,
    opts: RecordingOptions,
    channels: Channels,
    camera_info: ros::CameraInfo,
    camera: Camera,
    frames: u64,
    /// Previous (stamp_ns, world_from_base) for the finite-difference twist.
    previous: Option<(u64, Pose)>,
}

/// Humble rosbag2 QoS for a latched topic, so `ros2 bag play` republishes `/tf_static` as
/// transient-local like `static_transform_publisher` does.
const TF_STATIC_QOS: &str = "- history: 1\n  depth: 1\n  reliability: 1\n  durability: 1\n  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n  avoid_ros_namespace_conventions: false\n";

impl SessionWriter {
    /// Starts a recording at `path` (written to a temporary sibling until [`Self::finish`]).
    pub fn create(path: &Path, camera: &Camera, opts: RecordingOptions) -> Result<Self> {
        let opt_err = |option: &str, message: String| RecordError::Options { path: path.to_path_buf(), option: option.into(), message };
        if let ImageFormat::Jpeg { quality } = opts.image_format
            && !(1..=100).contains(&quality)
        {
            return Err(opt_err("image_format", format!("JPEG quality {quality} is not in 1..=100")));
        }
        if opts.pose_topic.is_empty() || opts.pose_topic == topics::WHEEL_ODOMETRY || opts.pose_topic == topics::GPS_FIX {
            return Err(opt_err("pose_topic", format!("`{}` is empty or taken by another stream", opts.pose_topic)));
        }
        if !(opts.gps_sigma_m.is_finite() && opts.gps_sigma_m >= 0.0) {
            return Err(opt_err("gps_sigma_m", format!("{} is not a finite non-negative number", opts.gps_sigma_m)));
        }
        let g = opts.geo_origin;
        if !(g.lat_deg.abs() <= 90.0 && g.lon_deg.abs() <= 180.0 && g.alt_m.is_finite()) {
            return Err(opt_err("geo_origin", format!("{g:?} is not a valid WGS84 position")));
        }
        let camera_info = camera_info(camera, &opts.frame_ids.camera_optical).map_err(|message| opt_err("camera", message))?;

        let writer = |sink: Sink, channels: Channels| Self {
            sink: Some(sink),
            path: path.to_path_buf(),
            opts: opts.clone(),
            channels,
            camera_info: camera_info.clone(),
            camera: camera.clone(),
            frames: 0,
            previous: None,
        };
        if path.extension().is_some_and(|e| e == "bag") {
            let compression = if opts.compression == Compression::None { BagCompression::None } else { BagCompression::Lz4 };
            let mut bag = BagWriter::create(path, compression)?;
            let mut add = |topic: &str, type_name: &str, latching: bool| -> Result<u16> {
                let short = ros::short_name(type_name);
                let (Some(md5sum), Some(message_definition)) = (ros1::md5sum(&short), ros1::definition_text(&short)) else {
                    return Err(opt_err("topics", format!("no ROS 1 definition of {short}")));
                };
                let id = bag.add_topic(BagTopic { topic: topic.into(), msg_type: short, md5sum, message_definition, latching });
                Ok(id as u16)
            };
            let channels = Channels {
                color: match opts.image_format {
                    ImageFormat::Raw => add(topics::COLOR_RAW, ros::Image::TYPE_NAME, false)?,
                    ImageFormat::Jpeg { .. } => add(topics::COLOR_COMPRESSED, ros::CompressedImage::TYPE_NAME, false)?,
                },
                info: add(topics::COLOR_INFO, ros::CameraInfo::TYPE_NAME, false)?,
                depth: if opts.with_depth { Some(add(topics::DEPTH_RAW, ros::Image::TYPE_NAME, false)?) } else { None },
                odom: add(&opts.pose_topic, ros::Odometry::TYPE_NAME, false)?,
                wheel: if opts.wheel_odometry { Some(add(topics::WHEEL_ODOMETRY, ros::Odometry::TYPE_NAME, false)?) } else { None },
                gps: add(topics::GPS_FIX, ros::NavSatFix::TYPE_NAME, false)?,
                tf: add(topics::TF, ros::TfMessage::TYPE_NAME, false)?,
                tf_static: add(topics::TF_STATIC, ros::TfMessage::TYPE_NAME, true)?,
                origin: add(topics::LOCAL_XY_ORIGIN, ros::PoseStamped::TYPE_NAME, true)?,
            };
            return Ok(writer(Sink::Bag(Box::new(bag)), channels));
        }

        let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        fs::create_dir_all(dir).map_err(|e| RecordError::io(dir, e))?;
        let tmp = ksi_core::io::temp_path(path);
        let file = File::create(&tmp).map_err(|e| RecordError::io(&tmp, e))?;
        let compression = match opts.compression {
            Compression::None => None,
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
        };
        // From here on a failure must delete the temp file: build the struct only after the
        // channels exist, and clean up by hand before.
        let setup = (|| -> SetupResult {
            let mut w = mcap::WriteOptions::new()
                .profile("ros2")
                .library(concat!("ksi-record/", env!("CARGO_PKG_VERSION")))
                .compression(compression)
                .create(BufWriter::new(file))
                .map_err(|e| ("writing the header".to_string(), e))?;
            let mut add = |topic: &str, schema: (&str, String), metadata: BTreeMap<String, String>| {
                let ctx = |what: &str| format!("adding {what} for topic {topic}");
                let schema_id = w.add_schema(schema.0, "ros2msg", schema.1.as_bytes()).map_err(|e| (ctx("schema"), e))?;
                w.add_channel(schema_id, topic, "cdr", &metadata).map_err(|e| (ctx("channel"), e))
            };
            let none = BTreeMap::new;
            let color = match opts.image_format {
                ImageFormat::Raw => add(topics::COLOR_RAW, schema::<ros::Image>(), none())?,
                ImageFormat::Jpeg { .. } => add(topics::COLOR_COMPRESSED, schema::<ros::CompressedImage>(), none())?,
            };
            let info = add(topics::COLOR_INFO, schema::<ros::CameraInfo>(), none())?;
            let depth = if opts.with_depth { Some(add(topics::DEPTH_RAW, schema::<ros::Image>(), none())?) } else { None };
            let odom = add(&opts.pose_topic, schema::<ros::Odometry>(), none())?;
            let wheel = if opts.wheel_odometry { Some(add(topics::WHEEL_ODOMETRY, schema::<ros::Odometry>(), none())?) } else { None };
            let gps = add(topics::GPS_FIX, schema::<ros::NavSatFix>(), none())?;
            let tf = add(topics::TF, schema::<ros::TfMessage>(), none())?;
            let latched = || BTreeMap::from([("offered_qos_profiles".to_string(), TF_STATIC_QOS.to_string())]);
            let tf_static = add(topics::TF_STATIC, schema::<ros::TfMessage>(), latched())?;
            let origin = add(topics::LOCAL_XY_ORIGIN, schema::<ros::PoseStamped>(), latched())?;
            let datum = mcap::records::Metadata {
                name: DATUM_METADATA.into(),
                metadata: BTreeMap::from([
                    ("lat_deg".to_string(), format!("{:.10}", g.lat_deg)),
                    ("lon_deg".to_string(), format!("{:.10}", g.lon_deg)),
                    ("alt_m".to_string(), format!("{:.4}", g.alt_m)),
                ]),
            };
            w.write_metadata(&datum).map_err(|e| ("writing the datum metadata".to_string(), e))?;
            Ok((w, Channels { color, info, depth, odom, wheel, gps, tf, tf_static, origin }))
        })();
        match setup {
            Ok((w, channels)) => Ok(writer(Sink::Mcap { writer: Box::new(w), tmp }, channels)),
            Err((context, e)) => {
                let _ = fs::remove_file(&tmp);
                Err(RecordError::mcap(path, context, e))
            }
        }
    }

    /// Number of frames written so far.
    pub fn frames_written(&self) -> u64 {
        self.frames
    }

    /// Appends one frame: colour, camera info, optional depth, the pose, a GPS fix at it, and tf.
    pub fn write_frame(&mut self, f: &RecordedFrame) -> Result<()> {
        self.write_any_frame(f, None)
    }

    /// Appends one frame of a robot-like recording: as [`Self::write_frame`], but the GNSS fix
    /// (or its absence) and the wheel odometry come from `robot`, not from the pose.
    pub fn write_robot_frame(&mut self, f: &RecordedFrame, robot: &RobotReadings) -> Result<()> {
        self.write_any_frame(f, Some(robot))
    }

    fn write_any_frame(&mut self, f: &RecordedFrame, robot: Option<&RobotReadings>) -> Result<()> {
        let index = self.frames;
        let frame_err = |message: String| RecordError::Frame { path: self.path.clone(), index, message };
        if (f.width, f.height) != (self.camera.width, self.camera.height) {
            return Err(frame_err(format!(
                "size {}x{} differs from the camera's {}x{}",
                f.width, f.height, self.camera.width, self.camera.height
            )));
        }
        let pixels = f.width as usize * f.height as usize;
        if f.rgb.len() != pixels * 3 {
            return Err(frame_err(format!("rgb has {} bytes, expected {}", f.rgb.len(), pixels * 3)));
        }
        let depth = match (self.opts.with_depth, f.depth_mm) {
            (true, None) => {
                return Err(frame_err("with_depth is set but the frame has no depth_mm".into()));
            }
            (true, Some(d)) if d.len() != pixels => {
                return Err(frame_err(format!("depth_mm has {} values, expected {pixels}", d.len())));
            }
            (true, Some(d)) => Some(d),
            (false, _) => None,
        };
        if self.channels.wheel.is_some() && robot.is_none() {
            return Err(frame_err("wheel_odometry is set: frames must be written with write_robot_frame".into()));
        }
        if let Some(r) = robot {
            let o = &r.odom_from_camera;
            if !o.translation.vector.iter().chain(o.rotation.coords.iter()).all(|v| v.is_finite()) {
                return Err(frame_err("odom_from_camera is not finite".into()));
            }
            if let Some(g) = &r.gnss
                && !(g.world_xyz.iter().all(|v| v.is_finite()) && g.sigma_m.is_finite() && g.sigma_m > 0.0)
            {
                return Err(frame_err(format!("GNSS reading {g:?} is not finite or its sigma is not positive")));
            }
        }
        let stamp = ros::Time::from_nanos(f.stamp_ns)
            .ok_or_else(|| frame_err(format!("stamp_ns {} does not fit ROS Time (int32 seconds)", f.stamp_ns)))?;
        let world_from_base = f.world_from_camera * self.opts.base_from_camera.inverse();
        let t = world_from_base.translation.vector;
        if !t.iter().chain(f.world_from_camera.rotation.coords.iter()).all(|v| v.is_finite()) {
            return Err(frame_err("world_from_camera is not finite".into()));
        }
        let ids = self.opts.frame_ids.clone();
        let header = |frame_id: &str| ros::Header { stamp, frame_id: frame_id.to_string() };

        // Everything that can fail on the input (JPEG encoding included) happens before the
        // first message is written, so a rejected frame leaves no partial frame in the file.
        let jpeg = match self.opts.image_format {
            ImageFormat::Raw => None,
            ImageFormat::Jpeg { quality } => {
                let mut data = Vec::new();
                image::codecs::jpeg::JpegEncoder::new_with_quality(&mut data, quality)
                    .encode(f.rgb, f.width, f.height, image::ExtendedColorType::Rgb8)
                    .map_err(|source| RecordError::Jpeg { path: self.path.clone(), index, err: source })?;
                Some(data)
            }
        };

        if index == 0 {
            let tf_static = ros::TfMessage {
                transforms: vec![ros::TransformStamped {
                    header: header(&ids.base_link),
                    child_frame_id: ids.camera_optical.clone(),
                    transform: ros::Transform::from_isometry(&self.opts.base_from_camera),
                }],
            };
            self.put(self.channels.tf_static, f.stamp_ns, &tf_static)?;
            let g = self.opts.geo_origin;
            let origin = ros::PoseStamped {
                header: header(&ids.map),
                pose: ros::Pose {
                    position: ros::Point { x: g.lon_deg, y: g.lat_deg, z: g.alt_m },
                    orientation: ros::Quaternion::default(),
                },
            };
            self.put(self.channels.origin, f.stamp_ns, &origin)?;
        }

        match self.opts.image_format {
            ImageFormat::Raw => {
                let img = raw_image(header(&ids.camera_optical), f, "rgb8", 3, f.rgb.to_vec());
                self.put(self.channels.color, f.stamp_ns, &img)?;
            }
            ImageFormat::Jpeg { .. } => {
                let data = jpeg.unwrap_or_default();
                let img = ros::CompressedImage { header: header(&ids.camera_optical), format: "jpeg".into(), data };
                self.put(self.channels.color, f.stamp_ns, &img)?;
            }
        }

        let mut info = self.camera_info.clone();
        info.header.stamp = stamp;
        self.put(self.channels.info, f.stamp_ns, &info)?;

        if let (Some(channel), Some(d)) = (self.channels.depth, depth) {
            let img = raw_image(header(&ids.camera_optical), f, "16UC1", 2, d.iter().flat_map(|v| v.to_le_bytes()).collect());
            self.put(channel, f.stamp_ns, &img)?;
        }

        let odom = ros::Odometry {
            header: header(&ids.map),
            child_frame_id: ids.base_link.clone(),
            pose: ros::PoseWithCovariance { pose: ros::Pose::from_isometry(&world_from_base), covariance: [0.0; 36] },
            twist: ros::TwistWithCovariance { twist: self.twist(f.stamp_ns, &world_from_base), covariance: [0.0; 36] },
        };
        self.put(self.channels.odom, f.stamp_ns, &odom)?;

        if let (Some(channel), Some(r)) = (self.channels.wheel, robot) {
            let odom_from_base = r.odom_from_camera * self.opts.base_from_camera.inverse();
            let wheel = ros::Odometry {
                header: header("odom"),
                child_frame_id: ids.base_link.clone(),
                pose: ros::PoseWithCovariance { pose: ros::Pose::from_isometry(&odom_from_base), covariance: [0.0; 36] },
                twist: ros::TwistWithCovariance::default(),
            };
            self.put(channel, f.stamp_ns, &wheel)?;
        }

        // A ground-truth frame has its fix at the pose; a robot frame has its receiver's, or none.
        let fix = match robot {
            None => Some((t, self.opts.gps_sigma_m, ids.base_link.clone())),
            Some(r) => r.gnss.map(|g| (NaVector3::from(g.world_xyz), g.sigma_m, "gps_antenna".to_string())),
        };
        if let Some((xyz, sigma, frame)) = fix {
            let (latitude, longitude, altitude) = self.opts.geo_origin.enu_to_geodetic(&xyz);
            let (var, var_z) = (sigma * sigma, 4.0 * sigma * sigma);
            let fix = ros::NavSatFix {
                header: header(&frame),
                status: ros::NavSatStatus { status: ros::NavSatStatus::STATUS_FIX, service: ros::NavSatStatus::SERVICE_GPS },
                latitude,
                longitude,
                altitude,
                position_covariance: [var, 0.0, 0.0, 0.0, var, 0.0, 0.0, 0.0, if robot.is_some() { var_z } else { var }],
                position_covariance_type: ros::NavSatFix::COVARIANCE_TYPE_KNOWN,
            };
            self.put(self.channels.gps, f.stamp_ns, &fix)?;
        }

        let tf = ros::TfMessage {
            transforms: vec![ros::TransformStamped {
                header: header(&ids.map),
                child_frame_id: ids.base_link.clone(),
                transform: ros::Transform::from_isometry(&world_from_base),
            }],
        };
        self.put(self.channels.tf, f.stamp_ns, &tf)?;

        self.previous = Some((f.stamp_ns, world_from_base));
        self.frames += 1;
        Ok(())
    }

    /// Body-frame velocity by backward difference from the previous frame (zero for the first
    /// frame or a non-increasing stamp): ground truth has no noise, so no covariance is claimed.
    fn twist(&self, stamp_ns: u64, world_from_base: &Pose) -> ros::Twist {
        let Some((prev_ns, prev)) = self.previous.filter(|(ns, _)| *ns < stamp_ns) else {
            return ros::Twist::default();
        };
        let dt = (stamp_ns - prev_ns) as f64 * 1e-9;
        let delta = prev.inverse() * world_from_base; // previous body -> current body
        let v: NaVector3<f64> = delta.translation.vector / dt;
        let w: NaVector3<f64> = delta.rotation.scaled_axis() / dt;
        ros::Twist { linear: ros::Vector3 { x: v.x, y: v.y, z: v.z }, angular: ros::Vector3 { x: w.x, y: w.y, z: w.z } }
    }

    fn put<T: AnyRosMessage>(&mut self, channel: u16, stamp_ns: u64, msg: &T) -> Result<()> {
        let context = || format!("frame {}: writing a {} message", self.frames, T::TYPE_NAME);
        match self.sink.as_mut() {
            Some(Sink::Mcap { writer, .. }) => {
                let data = ros::encode(msg)?;
                let header = mcap::records::MessageHeader {
                    channel_id: channel,
                    // Per-channel sequence numbers are optional in MCAP; the frame index is just as useful.
                    sequence: self.frames as u32,
                    log_time: stamp_ns,
                    publish_time: stamp_ns,
                };
                writer.write_to_known_channel(&header, &data).map_err(|e| RecordError::mcap(&self.path, context(), e))
            }
            Some(Sink::Bag(bag)) => bag.write(u32::from(channel), stamp_ns, &ros1::encode(msg, self.frames as u32)),
            None => Err(RecordError::mcap(&self.path, "writing after finish", mcap::McapError::AttemptedWriteAfterFailure)),
        }
    }

    /// Writes the summary and index, fsyncs and renames the file into place.
    pub fn finish(mut self) -> Result<()> {
        let (mut w, tmp) = match self.sink.take() {
            Some(Sink::Mcap { writer, tmp }) => (*writer, tmp),
            Some(Sink::Bag(bag)) => return (*bag).finish(),
            None => return Err(RecordError::mcap(&self.path, "finish", mcap::McapError::AttemptedWriteAfterFailure)),
        };
        // Any error below removes the temporary file before returning.
        let done = (|| {
            w.finish().map_err(|e| RecordError::mcap(&self.path, "writing the summary section", e))?;
            let file = w.into_inner().into_inner().map_err(|e| RecordError::io(&tmp, e.into_error()))?;
            persist(file, &tmp, &self.path)
        })();
        if done.is_err() {
            let _ = fs::remove_file(&tmp);
        }
        done
    }
}

/// Makes a finished temporary file the recording at `path`: fsync, rename, and fsync of the
/// folder so the rename itself is durable (not all filesystems allow syncing a folder, and the
/// file is complete either way, so that failure is ignored).
pub(crate) fn persist(file: File, tmp: &Path, path: &Path) -> Result<()> {
    file.sync_all().map_err(|e| RecordError::io(tmp, e))?;
    drop(file);
    fs::rename(tmp, path).map_err(|e| RecordError::io(path, e))?;
    if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty())
        && let Ok(d) = File::open(dir)
    {
        let _ = d.sync_all();
    }
    Ok(())
}

impl Drop for SessionWriter {
    fn drop(&mut self) {
        // Not finished: discard without writing a summary, and delete the partial file (a bag
        // writer deletes its own when dropped).
        if let Some(Sink::Mcap { writer, tmp }) = self.sink.take() {
            drop((*writer).into_inner());
            let _ = fs::remove_file(&tmp);
        }
    }
}

/// An uncompressed `sensor_msgs/Image` of frame `f`'s size (little-endian rows, no padding).
fn raw_image(header: ros::Header, f: &RecordedFrame, encoding: &str, bytes_per_pixel: u32, data: Vec<u8>) -> ros::Image {
    ros::Image {
        header,
        height: f.height,
        width: f.width,
        encoding: encoding.into(),
        is_bigendian: 0,
        step: f.width * bytes_per_pixel,
        data,
    }
}

fn schema<T: RosMessage>() -> (&'static str, String) {
    (T::TYPE_NAME, T::schema_text())
}

/// `sensor_msgs/CameraInfo` of a camera: plumb_bob (5 zeros when undistorted), K, R = I, P = [K | 0].
pub fn camera_info(camera: &Camera, frame_id: &str) -> std::result::Result<ros::CameraInfo, String> {
    let c = camera;
    if ![c.fx, c.fy, c.cx, c.cy].iter().all(|v| v.is_finite()) || c.fx <= 0.0 || c.fy <= 0.0 {
        return Err(format!("intrinsics fx={} fy={} cx={} cy={} are not valid", c.fx, c.fy, c.cx, c.cy));
    }
    let d = match c.distortion.model {
        DistortionModel::None => vec![0.0; 5],
        DistortionModel::PlumbBob => {
            if c.distortion.coeffs.len() > 5 {
                return Err(format!("plumb_bob takes 5 coefficients, got {}", c.distortion.coeffs.len()));
            }
            let mut d = c.distortion.coeffs.clone();
            d.resize(5, 0.0);
            d
        }
    };
    Ok(ros::CameraInfo {
        header: ros::Header { stamp: ros::Time::default(), frame_id: frame_id.to_string() },
        height: c.height,
        width: c.width,
        distortion_model: "plumb_bob".into(),
        d,
        k: [c.fx, 0.0, c.cx, 0.0, c.fy, c.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0],
        binning_x: 0,
        binning_y: 0,
        roi: ros::RegionOfInterest::default(),
    })
}
