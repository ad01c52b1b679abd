//! Recording ingest: MCAP (ROS 2 CDR, or ROS 1 encoding inside MCAP) and ROS 1 `.bag` files ->
//! [`RecordingInfo`] (topics, types, counts, time span, rates) and -> a `ksi_core` session folder.
//!
//! In: a recording, topic names (defaults: the BLT dataset's, then the topics our simulator
//! writes, see [`crate::mcap_writer::topics`]), subsampling and tolerance options. Out: a session
//! folder (`images/`, `depth/`, `poses.tum`, then `session.json` last) and an [`IngestSummary`].
//!
//! How a frame is made: every colour message on the image topic is a candidate, stamped with its
//! **header stamp** (the record/log time only when the header stamp is zero). The robot pose
//! `world_from_base` comes from `nav_msgs/Odometry` (its pose, in the odometry's parent frame)
//! or, without odometry, from `sensor_msgs/NavSatFix` converted to the local ENU frame of the
//! first fix (heading from the direction of travel, no roll/pitch). It is interpolated to the
//! image stamp (`ksi_core::pose::interpolate`: lerp + slerp) within `pose_tolerance_s` of the
//! trajectory's ends and across gaps of at most `max_pose_gap_s`; images without a pose are
//! dropped and counted. `world_from_camera = world_from_base * base_from_camera`, where
//! `base_from_camera` is the tf chain (`/tf_static`, then first-seen `/tf` edges) from the base
//! frame (odometry `child_frame_id`) to the image's `header.frame_id`; without one, the option
//! [`IngestOptions::base_from_camera`] or the bare optical rotation at the base origin is used,
//! and the summary says so. Depth is matched to each kept image by nearest header stamp.
//!
//! Two passes over the file: the first decodes everything but the pixels' destinations (camera
//! info, poses, tf, image and depth stamps), the second decodes and writes the kept images.
//! Images are written atomically as they come; `poses.tum` and then `session.json` are written
//! at the very end, so an interrupted or failed ingest leaves no folder that looks complete.

use std::collections::{BTreeMap, HashMap};
use std::fmt;
use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use ksi_core::camera::{Distortion, DistortionModel};
use ksi_core::image_io::DepthImage;
use ksi_core::session::{Frame, SessionMeta, SessionSource};
use ksi_core::{Camera, Pose, Session, StampedPose};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::bag::BagFile;
use crate::error::{RecordError, Result};
use crate::geo::GeoOrigin;
use crate::mcap_reader::McapFile;
use crate::mcap_writer::topics;
use crate::ros::{self, RosMessage};
use crate::ros1::{self, Ros1Decode};

/// BLT (Bacchus Long Term) colour topic.
pub const BLT_IMAGE: &str = "/front/zed_node/rgb/image_rect_color/compressed";
/// BLT camera info topic.
pub const BLT_CAMERA_INFO: &str = "/front/zed_node/rgb/camera_info";
/// BLT depth topic (image_transport compressedDepth).
pub const BLT_DEPTH: &str = "/depth_republish/compressedDepth";
/// BLT odometry topic.
pub const BLT_ODOMETRY: &str = "/odometry/gps";

const IMAGE_CANDIDATES: &[&str] = &[BLT_IMAGE, topics::COLOR_RAW, topics::COLOR_COMPRESSED];
const INFO_CANDIDATES: &[&str] = &[BLT_CAMERA_INFO, topics::COLOR_INFO];
const DEPTH_CANDIDATES: &[&str] = &[BLT_DEPTH, topics::DEPTH_RAW];
const ODOM_CANDIDATES: &[&str] = &[BLT_ODOMETRY, topics::ODOMETRY_GT];
const GPS_CANDIDATES: &[&str] = &[topics::GPS_FIX, "/fix", "/gps/fix"];

// ---------------------------------------------------------------------------------------------
// Opening either format

/// Container format of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordingFormat {
    /// MCAP (usually ROS 2 CDR).
    Mcap,
    /// ROS 1 bag v2.0.
    Bag,
}

impl fmt::Display for RecordingFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Mcap => "MCAP",
            Self::Bag => "ROS 1 bag v2.0",
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Encoding {
    Cdr,
    Ros1,
}

/// One undecoded message.
struct RawMsg<'a> {
    topic: &'a str,
    /// `pkg/Name` (the `/msg/` of ROS 2 names removed).
    type_name: String,
    encoding: Encoding,
    log_time: u64,
    /// 0-based index of the message within its topic.
    index: u64,
    data: &'a [u8],
}

enum Recording {
    Mcap(McapFile),
    Bag(BagFile),
}

fn norm_type(t: &str) -> String {
    t.replacen("/msg/", "/", 1)
}

impl Recording {
    fn open(path: &Path) -> Result<Self> {
        let mut magic = [0u8; 8];
        {
            use std::io::Read;
            let mut f = std::fs::File::open(path).map_err(|e| RecordError::io(path, e))?;
            let n = f.read(&mut magic).map_err(|e| RecordError::io(path, e))?;
            if n < 8 {
                return Err(RecordError::Ingest { path: path.into(), message: format!("only {n} bytes: not an MCAP or bag file") });
            }
        }
        if &magic == b"\x89MCAP0\r\n" {
            Ok(Self::Mcap(McapFile::open(path)?))
        } else if magic.starts_with(b"#ROSBAG") {
            Ok(Self::Bag(BagFile::open(path)?))
        } else {
            Err(RecordError::Ingest { path: path.into(), message: "neither an MCAP file nor a ROS 1 bag (unknown magic bytes)".into() })
        }
    }

    fn format(&self) -> RecordingFormat {
        match self {
            Self::Mcap(_) => RecordingFormat::Mcap,
            Self::Bag(_) => RecordingFormat::Bag,
        }
    }

    fn path(&self) -> &Path {
        match self {
            Self::Mcap(m) => m.path(),
            Self::Bag(b) => b.path(),
        }
    }

    /// Calls `f` for every message in file order.
    fn for_each(&self, mut f: impl FnMut(RawMsg<'_>) -> Result<()>) -> Result<()> {
        let mut counts: HashMap<String, u64> = HashMap::new();
        let mut next_index = |topic: &str| {
            let c = counts.entry(topic.to_string()).or_insert(0);
            *c += 1;
            *c - 1
        };
        match self {
            Self::Mcap(m) => {
                let mut last = None;
                for (n, msg) in m.stream()?.enumerate() {
                    let msg = msg.map_err(|e| {
                        let ctx = match last {
                            Some(t) => format!("reading after {n} messages (last log time {t} ns)"),
                            None => format!("reading after {n} messages"),
                        };
                        RecordError::mcap(m.path(), ctx, e)
                    })?;
                    last = Some(msg.log_time);
                    let encoding = match msg.channel.message_encoding.as_str() {
                        "cdr" => Encoding::Cdr,
                        "ros1" => Encoding::Ros1,
                        _ => continue, // json, protobuf, ...: not ROS, never a candidate topic
                    };
                    let type_name = norm_type(msg.channel.schema.as_ref().map(|s| s.name.as_str()).unwrap_or(""));
                    let index = next_index(&msg.channel.topic);
                    f(RawMsg { topic: &msg.channel.topic, type_name, encoding, log_time: msg.log_time, index, data: &msg.data })?;
                }
                Ok(())
            }
            Self::Bag(b) => b.visit(
                |_| Ok(()),
                |c, m| {
                    let index = next_index(&c.topic);
                    f(RawMsg {
                        topic: &c.topic,
                        type_name: norm_type(&c.msg_type),
                        encoding: Encoding::Ros1,
                        log_time: m.time_ns,
                        index,
                        data: m.data,
                    })
                },
            ),
        }
    }
}

fn decode<T: RosMessage + Ros1Decode>(path: &Path, m: &RawMsg<'_>) -> Result<T> {
    let want = norm_type(T::TYPE_NAME);
    let what = || format!("{}: topic {}: message {} (log time {} ns)", path.display(), m.topic, m.index, m.log_time);
    if m.type_name != want {
        return Err(RecordError::Topic {
            path: path.into(),
            topic: m.topic.into(),
            message: format!("message {} has type `{}`, expected `{want}`", m.index, m.type_name),
        });
    }
    match m.encoding {
        Encoding::Cdr => ros::decode::<T>(m.data).map_err(|e| match e {
            RecordError::Cdr { what: w, message } => RecordError::Cdr { what: format!("{}: {w}", what()), message },
            other => other,
        }),
        Encoding::Ros1 => {
            ros1::decode::<T>(m.data).map_err(|e| RecordError::Ros1 { what: format!("{}: {want}", what()), message: e.to_string() })
        }
    }
}

// ---------------------------------------------------------------------------------------------
// info

/// One topic of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Message type as stored (`sensor_msgs/msg/Image` or `sensor_msgs/Image`).
    pub msg_type: String,
    /// Message encoding (`cdr`, `ros1`).
    pub encoding: String,
    /// Number of messages.
    pub count: u64,
    /// First log time, ns.
    pub first_ns: Option<u64>,
    /// Last log time, ns.
    pub last_ns: Option<u64>,
}

impl TopicInfo {
    /// Mean rate, Hz: `(count - 1) / (last - first)`; `None` with fewer than two messages or no span.
    pub fn rate_hz(&self) -> Option<f64> {
        let (a, b) = (self.first_ns?, self.last_ns?);
        (self.count >= 2 && b > a).then(|| (self.count - 1) as f64 / ((b - a) as f64 * 1e-9))
    }
}

/// A recording at a glance.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingInfo {
    /// File described.
    pub path: PathBuf,
    /// Container format.
    pub format: RecordingFormat,
    /// Topics sorted by name.
    pub topics: Vec<TopicInfo>,
    /// Messages over all topics.
    pub message_count: u64,
    /// Earliest log time, ns.
    pub start_ns: Option<u64>,
    /// Latest log time, ns.
    pub end_ns: Option<u64>,
}

impl RecordingInfo {
    /// Duration in seconds (0 without messages).
    pub fn duration_s(&self) -> f64 {
        match (self.start_ns, self.end_ns) {
            (Some(a), Some(b)) => (b.saturating_sub(a)) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// The info of a topic.
    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.topic == name)
    }
}

fn fmt_time(ns: Option<u64>) -> String {
    ns.map_or("-".into(), |t| format!("{}.{:09}", t / 1_000_000_000, t % 1_000_000_000))
}

impl fmt::Display for RecordingInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} ({})", self.path.display(), self.format)?;
        writeln!(
            f,
            "{} messages on {} topics, {:.3} s ({} .. {})",
            self.message_count,
            self.topics.len(),
            self.duration_s(),
            fmt_time(self.start_ns),
            fmt_time(self.end_ns)
        )?;
        let tw = self.topics.iter().map(|t| t.topic.len()).max().unwrap_or(5).max(5);
        let yw = self.topics.iter().map(|t| t.msg_type.len()).max().unwrap_or(4).max(4);
        writeln!(f, "{:<tw$}  {:<yw$}  {:>8}  {:>9}  encoding", "topic", "type", "messages", "rate (Hz)")?;
        for t in &self.topics {
            let rate = t.rate_hz().map_or("-".to_string(), |r| format!("{r:.2}"));
            writeln!(f, "{:<tw$}  {:<yw$}  {:>8}  {:>9}  {}", t.topic, t.msg_type, t.count, rate, t.encoding)?;
        }
        Ok(())
    }
}

/// Topics, types, counts, time span and rates of an MCAP file or ROS 1 bag (full scan: every
/// chunk is decompressed, so corruption anywhere is reported).
pub fn info(path: &Path) -> Result<RecordingInfo> {
    let rec = Recording::open(path)?;
    let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
    match &rec {
        Recording::Mcap(m) => {
            let s = m.summarize()?;
            for c in s.channels {
                let e = topics.entry(c.topic.clone()).or_insert_with(|| TopicInfo {
                    topic: c.topic.clone(),
                    msg_type: c.schema_name.clone().unwrap_or_default(),
                    encoding: c.message_encoding.clone(),
                    count: 0,
                    first_ns: None,
                    last_ns: None,
                });
                e.count += c.message_count;
                e.first_ns = min_opt(e.first_ns, c.first_log_time);
                e.last_ns = max_opt(e.last_ns, c.last_log_time);
            }
        }
        Recording::Bag(b) => {
            let mut conns = Vec::new();
            b.visit(
                |c| {
                    conns.push(c.clone());
                    Ok(())
                },
                |c, m| {
                    let e = topics.entry(c.topic.clone()).or_insert_with(|| TopicInfo {
                        topic: c.topic.clone(),
                        msg_type: c.msg_type.clone(),
                        encoding: "ros1".into(),
                        count: 0,
                        first_ns: None,
                        last_ns: None,
                    });
                    e.count += 1;
                    e.first_ns = min_opt(e.first_ns, Some(m.time_ns));
                    e.last_ns = max_opt(e.last_ns, Some(m.time_ns));
                    Ok(())
                },
            )?;
            // Connections without messages.
            for c in conns {
                topics.entry(c.topic.clone()).or_insert_with(|| TopicInfo {
                    topic: c.topic.clone(),
                    msg_type: c.msg_type.clone(),
                    encoding: "ros1".into(),
                    count: 0,
                    first_ns: None,
                    last_ns: None,
                });
            }
        }
    }
    let topics: Vec<TopicInfo> = topics.into_values().collect();
    Ok(RecordingInfo {
        path: path.into(),
        format: rec.format(),
        message_count: topics.iter().map(|t| t.count).sum(),
        start_ns: topics.iter().filter_map(|t| t.first_ns).min(),
        end_ns: topics.iter().filter_map(|t| t.last_ns).max(),
        topics,
    })
}

fn min_opt(a: Option<u64>, b: Option<u64>) -> Option<u64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

fn max_opt(a: Option<u64>, b: Option<u64>) -> Option<u64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, b) => a.or(b),
    }
}

/// [`info`] as the table the CLI prints.
pub fn info_cmd(path: &Path) -> Result<String> {
    Ok(info(path)?.to_string())
}

// ---------------------------------------------------------------------------------------------
// ingest options and summary

/// Topic names; `None` = defaults (BLT names, then our simulator's).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct TopicOverrides {
    /// Colour images (`sensor_msgs/Image` or `CompressedImage`).
    pub image: Option<String>,
    /// `sensor_msgs/CameraInfo`.
    pub camera_info: Option<String>,
    /// Depth (`Image` 16UC1/32FC1 or `CompressedImage` compressedDepth); `Some("")` disables depth.
    pub depth: Option<String>,
    /// `nav_msgs/Odometry`.
    pub odometry: Option<String>,
    /// `sensor_msgs/NavSatFix` (used when no odometry topic has messages).
    pub gps: Option<String>,
    /// Dynamic tf (`/tf`).
    pub tf: Option<String>,
    /// Static tf (`/tf_static`).
    pub tf_static: Option<String>,
}

/// Options of [`ingest`].
#[derive(Debug, Clone, PartialEq)]
pub struct IngestOptions {
    /// Topic names.
    pub topics: TopicOverrides,
    /// Keep every `stride`-th image that has a pose (1 = all).
    pub stride: usize,
    /// Keep an image only when the camera moved at least this far (m) since the last kept one (0 = off).
    pub min_distance: f64,
    /// How far (s) outside the pose trajectory an image may be and still get its end pose.
    pub pose_tolerance_s: f64,
    /// Largest gap (s) between two poses that is interpolated across.
    pub max_pose_gap_s: f64,
    /// Largest stamp difference (s) between an image and the depth matched to it.
    pub depth_tolerance_s: f64,
    /// Camera mounting used when tf has no chain base -> camera (else the optical rotation at the base origin).
    pub base_from_camera: Option<Pose>,
    /// Body frame of the robot when the odometry does not name one (`base_link`).
    pub base_frame: String,
    /// Session name (default: the recording's file stem).
    pub name: Option<String>,
    /// Lower-case month name for session.json.
    pub month: Option<String>,
    /// Replace an existing session at the output folder.
    pub overwrite: bool,
    /// Show a progress bar on stderr.
    pub progress: bool,
}

impl Default for IngestOptions {
    fn default() -> Self {
        Self {
            topics: TopicOverrides::default(),
            stride: 1,
            min_distance: 0.0,
            pose_tolerance_s: 0.1,
            max_pose_gap_s: 1.0,
            depth_tolerance_s: 0.05,
            base_from_camera: None,
            base_frame: "base_link".into(),
            name: None,
            month: None,
            overwrite: false,
            progress: false,
        }
    }
}

/// What [`ingest`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct IngestSummary {
    /// Recording read.
    pub recording: PathBuf,
    /// Session folder written.
    pub session: PathBuf,
    /// Container format.
    pub format: RecordingFormat,
    /// Colour topic used.
    pub image_topic: String,
    /// Camera info topic used.
    pub camera_info_topic: String,
    /// Depth topic used, if any.
    pub depth_topic: Option<String>,
    /// Pose topic used and its kind (`odometry` or `gps`).
    pub pose_topic: String,
    /// Colour messages seen.
    pub images_seen: usize,
    /// Frames written.
    pub frames: usize,
    /// Images dropped for want of a pose within tolerance.
    pub dropped_no_pose: usize,
    /// Images skipped by stride / min_distance.
    pub skipped_subsample: usize,
    /// Frames with depth.
    pub depth_frames: usize,
    /// Camera mounting used.
    pub base_from_camera: Pose,
    /// Where the mounting came from (`tf base_link -> ...`, `option`, `identity optical rotation`).
    pub extrinsic_source: String,
    /// Things worth knowing (fallbacks taken, data skipped).
    pub notes: Vec<String>,
}

impl fmt::Display for IngestSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} ({}) -> {}", self.recording.display(), self.format, self.session.display())?;
        writeln!(f, "  image        {}", self.image_topic)?;
        writeln!(f, "  camera_info  {}", self.camera_info_topic)?;
        writeln!(f, "  depth        {}", self.depth_topic.as_deref().unwrap_or("-"))?;
        writeln!(f, "  poses        {}", self.pose_topic)?;
        writeln!(f, "  extrinsic    {}", self.extrinsic_source)?;
        writeln!(
            f,
            "  {} images: {} frames written ({} with depth), {} without pose, {} skipped by subsampling",
            self.images_seen, self.frames, self.depth_frames, self.dropped_no_pose, self.skipped_subsample
        )?;
        for n in &self.notes {
            writeln!(f, "  note: {n}")?;
        }
        Ok(())
    }
}

// ---------------------------------------------------------------------------------------------
// pixel conversion

/// Converts a raw `sensor_msgs/Image` to RGB8.
pub fn image_to_rgb(img: &ros::Image) -> std::result::Result<Vec<u8>, String> {
    let (w, h) = (img.width as usize, img.height as usize);
    let bpp = match img.encoding.as_str() {
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" => 4,
        "mono8" | "8UC1" => 1,
        "mono16" | "16UC1" => 2,
        e => return Err(format!("image encoding `{e}` is not supported (rgb8, bgr8, rgba8, bgra8, mono8, mono16)")),
    };
    check_layout(img, bpp)?;
    let mut out = Vec::with_capacity(w * h * 3);
    for r in 0..h {
        let row = &img.data[r * img.step as usize..][..w * bpp];
        for px in row.chunks_exact(bpp) {
            match img.encoding.as_str() {
                "rgb8" | "rgba8" => out.extend_from_slice(&px[..3]),
                "bgr8" | "bgra8" => out.extend_from_slice(&[px[2], px[1], px[0]]),
                "mono8" | "8UC1" => out.extend_from_slice(&[px[0]; 3]),
                _ => {
                    let v = if img.is_bigendian != 0 { px[0] } else { px[1] };
                    out.extend_from_slice(&[v; 3]);
                }
            }
        }
    }
    Ok(out)
}

fn check_layout(img: &ros::Image, bpp: usize) -> std::result::Result<(), String> {
    let (w, h) = (img.width as usize, img.height as usize);
    if (img.step as usize) < w * bpp {
        return Err(format!("step {} < width {w} * {bpp} bytes", img.step));
    }
    let need = (img.step as usize).saturating_mul(h.saturating_sub(1)) + w * bpp;
    if h > 0 && img.data.len() < need {
        return Err(format!("{} data bytes for {w}x{h} with step {} (need {need})", img.data.len(), img.step));
    }
    Ok(())
}

/// Converts a raw depth `sensor_msgs/Image` (16UC1 mm or 32FC1 m) to millimetres.
pub fn depth_image_to_mm(img: &ros::Image) -> std::result::Result<Vec<u16>, String> {
    let (w, h) = (img.width as usize, img.height as usize);
    let bpp = match img.encoding.as_str() {
        "16UC1" | "mono16" => 2,
        "32FC1" => 4,
        e => return Err(format!("depth encoding `{e}` is not supported (16UC1, 32FC1)")),
    };
    check_layout(img, bpp)?;
    let be = img.is_bigendian != 0;
    let mut out = Vec::with_capacity(w * h);
    for r in 0..h {
        let row = &img.data[r * img.step as usize..][..w * bpp];
        for px in row.chunks_exact(bpp) {
            out.push(if bpp == 2 {
                let b = [px[0], px[1]];
                if be { u16::from_be_bytes(b) } else { u16::from_le_bytes(b) }
            } else {
                let b = [px[0], px[1], px[2], px[3]];
                metres_to_mm(f64::from(if be { f32::from_be_bytes(b) } else { f32::from_le_bytes(b) }))
            });
        }
    }
    Ok(out)
}

fn metres_to_mm(m: f64) -> u16 {
    let mm = (m * 1000.0).round();
    if mm.is_finite() && mm > 0.0 && mm <= 65535.0 { mm as u16 } else { 0 }
}

fn guarded_decode(data: &[u8]) -> std::result::Result<image::DynamicImage, String> {
    let reader = image::ImageReader::new(std::io::Cursor::new(data)).with_guessed_format().map_err(|e| e.to_string())?;
    let (w, h) = reader.into_dimensions().map_err(|e| e.to_string())?;
    if w > ksi_core::image_io::MAX_IMAGE_SIDE || h > ksi_core::image_io::MAX_IMAGE_SIDE {
        return Err(format!("{w}x{h} exceeds the {} px limit", ksi_core::image_io::MAX_IMAGE_SIDE));
    }
    image::load_from_memory(data).map_err(|e| e.to_string())
}

/// Decodes a `CompressedImage` (JPEG or PNG) to (width, height, RGB8).
pub fn compressed_to_rgb(img: &ros::CompressedImage) -> std::result::Result<(u32, u32, Vec<u8>), String> {
    let d = guarded_decode(&img.data).map_err(|e| format!("format `{}`: {e}", img.format))?;
    let rgb = d.to_rgb8();
    Ok((rgb.width(), rgb.height(), rgb.into_raw()))
}

/// Decodes image_transport `compressedDepth` (12-byte ConfigHeader `i32 format, f32 quantA,
/// f32 quantB`, then a 16-bit PNG) or a plain 16-bit PNG depth to (width, height, millimetres).
/// `32FC1; compressedDepth` stores inverse depth: `depth_m = quantA / (v - quantB)`.
pub fn compressed_depth_to_mm(img: &ros::CompressedImage) -> std::result::Result<(u32, u32, Vec<u16>), String> {
    let fmt = img.format.as_str();
    if fmt.contains("rvl") {
        return Err(format!("compressedDepth format `{fmt}` (RVL) is not supported, only PNG"));
    }
    let (payload, inv) = if fmt.contains("compressedDepth") {
        if img.data.len() < 12 {
            return Err(format!("compressedDepth payload has {} bytes, shorter than its 12-byte header", img.data.len()));
        }
        let qa = f32::from_le_bytes(img.data[4..8].try_into().unwrap_or_default());
        let qb = f32::from_le_bytes(img.data[8..12].try_into().unwrap_or_default());
        (&img.data[12..], fmt.starts_with("32FC1").then_some((f64::from(qa), f64::from(qb))))
    } else {
        (&img.data[..], None)
    };
    let d = guarded_decode(payload).map_err(|e| format!("format `{fmt}`: {e}"))?;
    let (w, h) = (d.width(), d.height());
    let raw = match d {
        image::DynamicImage::ImageLuma16(b) => b.into_raw(),
        other => return Err(format!("format `{fmt}`: depth PNG is {:?}, expected 16-bit grey", other.color())),
    };
    let mm = match inv {
        None => raw,
        Some((qa, qb)) => raw.iter().map(|&v| if v == 0 { 0 } else { metres_to_mm(qa / (f64::from(v) - qb)) }).collect(),
    };
    Ok((w, h, mm))
}

// ---------------------------------------------------------------------------------------------
// tf

#[derive(Default)]
struct TfTree {
    /// child -> (parent, parent_from_child)
    edges: HashMap<String, (String, Isometry3<f64>)>,
}

impl TfTree {
    fn add(&mut self, msg: &ros::TfMessage, replace: bool) {
        for t in &msg.transforms {
            let (parent, child) = (t.header.frame_id.trim_start_matches('/'), t.child_frame_id.trim_start_matches('/'));
            if let Some(iso) = t.transform.to_isometry()
                && (replace || !self.edges.contains_key(child))
            {
                self.edges.insert(child.to_string(), (parent.to_string(), iso));
            }
        }
    }

    /// Chain from `frame` up to its root: (frame name, root_from_frame) for every ancestor.
    fn ancestors(&self, frame: &str) -> Vec<(String, Isometry3<f64>)> {
        let mut out = vec![(frame.to_string(), Isometry3::identity())];
        let mut cur = frame.to_string();
        let mut acc = Isometry3::identity(); // cur_from_frame
        while let Some((parent, p_from_c)) = self.edges.get(&cur) {
            if out.iter().any(|(n, _)| n == parent) || out.len() > 64 {
                break; // cycle
            }
            acc = p_from_c * acc;
            out.push((parent.clone(), acc));
            cur = parent.clone();
        }
        out
    }

    /// `a_from_b` through the nearest common ancestor.
    fn lookup(&self, a: &str, b: &str) -> Option<Isometry3<f64>> {
        let (ua, ub) = (self.ancestors(a), self.ancestors(b));
        for (name, anc_from_b) in &ub {
            if let Some((_, anc_from_a)) = ua.iter().find(|(n, _)| n == name) {
                return Some(anc_from_a.inverse() * anc_from_b);
            }
        }
        None
    }
}

// ---------------------------------------------------------------------------------------------
// ingest

struct ImageRef {
    stamp_ns: u64,
    jpeg: bool,
}

#[derive(Default)]
struct Pass1 {
    images: HashMap<String, Vec<ImageRef>>,
    image_frame: HashMap<String, String>,
    depth: HashMap<String, Vec<u64>>,
    info: HashMap<String, ros::CameraInfo>,
    odom: HashMap<String, Vec<(u64, Pose, String)>>,
    gps: HashMap<String, Vec<(u64, f64, f64, f64)>>,
    tf: TfTree,
    tf_dynamic: TfTree,
    zero_stamps: usize,
}

fn stamp_or_log(h: &ros::Header, log: u64, zero: &mut usize) -> u64 {
    match h.stamp.to_nanos() {
        Some(0) | None => {
            *zero += 1;
            log
        }
        Some(t) => t,
    }
}

fn candidates<'a>(over: &'a Option<String>, defaults: &'a [&'a str]) -> Vec<&'a str> {
    match over {
        Some(t) => vec![t.as_str()],
        None => defaults.to_vec(),
    }
}

/// Ingests a recording into a session folder; see the module docs.
pub fn ingest(path: &Path, out_session: &Path, opts: &IngestOptions) -> Result<IngestSummary> {
    let ing_err = |message: String| RecordError::Ingest { path: path.into(), message };
    if opts.stride == 0 {
        return Err(ing_err("option `stride` must be at least 1".into()));
    }
    if !(opts.min_distance >= 0.0 && opts.pose_tolerance_s >= 0.0 && opts.max_pose_gap_s >= 0.0 && opts.depth_tolerance_s >= 0.0) {
        return Err(ing_err("options min_distance and the tolerances must be non-negative numbers".into()));
    }
    let session_json = out_session.join(ksi_core::session::SESSION_FILE);
    if session_json.exists() && !opts.overwrite {
        return Err(ing_err(format!("{} already exists (pass overwrite to replace it)", session_json.display())));
    }
    let rec = Recording::open(path)?;
    let t = &opts.topics;
    let image_c = candidates(&t.image, IMAGE_CANDIDATES);
    let info_c = candidates(&t.camera_info, INFO_CANDIDATES);
    let depth_c: Vec<&str> = match &t.depth {
        Some(s) if s.is_empty() => vec![],
        o => candidates(o, DEPTH_CANDIDATES),
    };
    let odom_c = candidates(&t.odometry, ODOM_CANDIDATES);
    let gps_c = candidates(&t.gps, GPS_CANDIDATES);
    let tf_topic = t.tf.clone().unwrap_or_else(|| topics::TF.into());
    let tf_static_topic = t.tf_static.clone().unwrap_or_else(|| topics::TF_STATIC.into());

    // Pass 1.
    let mut p = Pass1::default();
    let mut seen_topics: BTreeMap<String, String> = BTreeMap::new();
    rec.for_each(|m| {
        if !seen_topics.contains_key(m.topic) {
            seen_topics.insert(m.topic.to_string(), m.type_name.clone());
        }
        let topic = m.topic;
        if image_c.contains(&topic) {
            let (h, jpeg) = match m.type_name.as_str() {
                "sensor_msgs/CompressedImage" => {
                    let c: ros::CompressedImage = decode(rec.path(), &m)?;
                    let jpeg = c.data.starts_with(&[0xFF, 0xD8]);
                    (c.header, jpeg)
                }
                _ => (decode::<ros::Image>(rec.path(), &m)?.header, false),
            };
            let stamp = stamp_or_log(&h, m.log_time, &mut p.zero_stamps);
            p.image_frame.entry(topic.into()).or_insert_with(|| h.frame_id.trim_start_matches('/').to_string());
            p.images.entry(topic.into()).or_default().push(ImageRef { stamp_ns: stamp, jpeg });
        } else if depth_c.contains(&topic) {
            let h = match m.type_name.as_str() {
                "sensor_msgs/CompressedImage" => decode::<ros::CompressedImage>(rec.path(), &m)?.header,
                _ => decode::<ros::Image>(rec.path(), &m)?.header,
            };
            let stamp = stamp_or_log(&h, m.log_time, &mut p.zero_stamps);
            p.depth.entry(topic.into()).or_default().push(stamp);
        } else if info_c.contains(&topic) {
            if !p.info.contains_key(topic) {
                p.info.insert(topic.into(), decode(rec.path(), &m)?);
            }
        } else if odom_c.contains(&topic) {
            let o: ros::Odometry = decode(rec.path(), &m)?;
            let stamp = stamp_or_log(&o.header, m.log_time, &mut p.zero_stamps);
            let pose = o.pose.pose.to_isometry().ok_or_else(|| RecordError::Topic {
                path: rec.path().into(),
                topic: topic.into(),
                message: format!("message {} (log time {} ns): pose is not finite or its quaternion is not unit", m.index, m.log_time),
            })?;
            p.odom.entry(topic.into()).or_default().push((stamp, pose, o.child_frame_id.trim_start_matches('/').to_string()));
        } else if gps_c.contains(&topic) {
            let g: ros::NavSatFix = decode(rec.path(), &m)?;
            let stamp = stamp_or_log(&g.header, m.log_time, &mut p.zero_stamps);
            if g.status.status >= ros::NavSatStatus::STATUS_FIX
                && g.latitude.is_finite()
                && g.longitude.is_finite()
                && g.altitude.is_finite()
            {
                p.gps.entry(topic.into()).or_default().push((stamp, g.latitude, g.longitude, g.altitude));
            }
        } else if topic == tf_static_topic {
            p.tf.add(&decode(rec.path(), &m)?, true);
        } else if topic == tf_topic {
            p.tf_dynamic.add(&decode(rec.path(), &m)?, false);
        }
        Ok(())
    })?;

    let available = || {
        if seen_topics.is_empty() {
            "the file has no messages".to_string()
        } else {
            format!("topics with messages: {}", seen_topics.iter().map(|(t, ty)| format!("{t} ({ty})")).collect::<Vec<_>>().join(", "))
        }
    };
    let pick = |c: &[&str], has: &dyn Fn(&str) -> bool| c.iter().find(|t| has(t)).map(|t| t.to_string());
    let image_topic = pick(&image_c, &|t| p.images.contains_key(t))
        .ok_or_else(|| ing_err(format!("no images on {}; {}", image_c.join(", "), available())))?;
    let info_topic = pick(&info_c, &|t| p.info.contains_key(t))
        .ok_or_else(|| ing_err(format!("no camera_info on {}; {}", info_c.join(", "), available())))?;
    let depth_topic = pick(&depth_c, &|t| p.depth.contains_key(t));
    let mut notes = Vec::new();
    if p.zero_stamps > 0 {
        notes.push(format!("{} messages had a zero header stamp; their log time was used", p.zero_stamps));
    }
    if t.depth.as_deref().is_some_and(|d| !d.is_empty()) && depth_topic.is_none() {
        return Err(ing_err(format!("no depth on {}; {}", depth_c.join(", "), available())));
    }

    // Robot trajectory world_from_base, times relative to t0 for precision.
    let images = &p.images[&image_topic];
    let t0 = images.iter().map(|i| i.stamp_ns).min().unwrap_or(0);
    let rel = |ns: u64| (ns as i128 - t0 as i128) as f64 * 1e-9;
    let (pose_topic, base_frame, mut traj): (String, String, Vec<StampedPose>) =
        if let Some(ot) = pick(&odom_c, &|t| p.odom.contains_key(t)) {
            let o = &p.odom[&ot];
            let base = o.iter().map(|x| x.2.clone()).find(|f| !f.is_empty()).unwrap_or_else(|| opts.base_frame.clone());
            let traj = o.iter().map(|(s, pose, _)| StampedPose { timestamp: rel(*s), world_from_camera: *pose }).collect();
            (format!("{ot} (nav_msgs/Odometry)"), base, traj)
        } else if let Some(gt) = pick(&gps_c, &|t| p.gps.contains_key(t)) {
            let mut g = p.gps[&gt].clone();
            g.sort_by_key(|x| x.0);
            let origin = GeoOrigin { lat_deg: g[0].1, lon_deg: g[0].2, alt_m: g[0].3 };
            let enu: Vec<Vector3<f64>> = g.iter().map(|x| origin.geodetic_to_enu(x.1, x.2, x.3)).collect();
            let mut traj = Vec::new();
            for (k, e) in enu.iter().enumerate() {
                // Heading from the neighbouring fixes (central difference; one-sided at the ends).
                let (a, b) = (enu[k.saturating_sub(1)], enu[(k + 1).min(enu.len() - 1)]);
                let d = b - a;
                let yaw = if d.xy().norm() > 1e-3 { d.y.atan2(d.x) } else { 0.0 };
                traj.push(StampedPose {
                    timestamp: rel(g[k].0),
                    world_from_camera: Isometry3::from_parts(Translation3::from(*e), UnitQuaternion::from_euler_angles(0.0, 0.0, yaw)),
                });
            }
            notes.push(format!(
            "poses from NavSatFix: local ENU of the first fix ({:.8}, {:.8}, {:.3} m), heading from the direction of travel, no roll/pitch",
            origin.lat_deg, origin.lon_deg, origin.alt_m
        ));
            (format!("{gt} (sensor_msgs/NavSatFix)"), opts.base_frame.clone(), traj)
        } else {
            return Err(ing_err(format!("no odometry on {} and no GPS fix on {}; {}", odom_c.join(", "), gps_c.join(", "), available())));
        };
    traj.sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));

    // Camera mounting.
    let cam_frame = p.image_frame.get(&image_topic).cloned().unwrap_or_default();
    for (child, edge) in std::mem::take(&mut p.tf_dynamic.edges) {
        p.tf.edges.entry(child).or_insert(edge);
    }
    let (base_from_camera, extrinsic_source) = match (p.tf.lookup(&base_frame, &cam_frame), opts.base_from_camera) {
        (Some(x), _) if !cam_frame.is_empty() => (x, format!("tf {base_frame} -> {cam_frame}")),
        (_, Some(x)) => {
            notes.push(format!("no tf chain {base_frame} -> `{cam_frame}`: used the base_from_camera option"));
            (x, "option base_from_camera".to_string())
        }
        _ => {
            notes.push(format!(
                "no tf chain {base_frame} -> `{cam_frame}`: assumed the camera at the base origin with the optical rotation (x right, y down, z forward)"
            ));
            (
                Pose::from_parts(Translation3::identity(), ksi_core::pose::body_from_optical()),
                "identity optical rotation (no tf)".to_string(),
            )
        }
    };

    // Camera.
    let ci = &p.info[&info_topic];
    let info_err = |m: String| RecordError::Field {
        what: format!("{}: topic {info_topic}: CameraInfo", path.display()),
        field: "K".into(),
        message: m,
    };
    let [fx, _, cx, _, fy, cy, ..] = ci.k;
    if !(fx > 0.0 && fy > 0.0 && cx.is_finite() && cy.is_finite() && fx.is_finite() && fy.is_finite()) {
        return Err(info_err(format!("fx={fx} fy={fy} cx={cx} cy={cy} are not valid intrinsics")));
    }
    let mut camera = Camera::pinhole(ci.width, ci.height, fx, fy, cx, cy);
    if ci.d.iter().any(|v| *v != 0.0) {
        if ci.distortion_model == "plumb_bob" || ci.distortion_model == "rational_polynomial" && ci.d[5..].iter().all(|v| *v == 0.0) {
            let mut d = ci.d.clone();
            d.resize(5, 0.0);
            camera.distortion = Distortion { model: DistortionModel::PlumbBob, coeffs: d };
        } else {
            notes.push(format!("distortion model `{}` is not supported: written as undistorted", ci.distortion_model));
        }
    }

    // Select frames.
    let mut order: Vec<usize> = (0..images.len()).collect();
    order.sort_by_key(|&i| images[i].stamp_ns);
    let mut selected: HashMap<usize, usize> = HashMap::new(); // image index -> frame number
    let mut frames: Vec<(u64, Pose, bool)> = Vec::new(); // stamp, world_from_camera, jpeg
    let (mut dropped, mut skipped, mut posed) = (0usize, 0usize, 0usize);
    let mut last_pos: Option<Vector3<f64>> = None;
    for &i in &order {
        let Some(wb) = ksi_core::pose::interpolate(&traj, rel(images[i].stamp_ns), opts.pose_tolerance_s, opts.max_pose_gap_s) else {
            dropped += 1;
            continue;
        };
        let wc = wb * base_from_camera;
        posed += 1;
        let pos = wc.translation.vector;
        let stride_ok = (posed - 1) % opts.stride == 0;
        let dist_ok = opts.min_distance <= 0.0 || last_pos.is_none_or(|l| (pos - l).norm() >= opts.min_distance);
        if !(stride_ok && dist_ok) {
            skipped += 1;
            continue;
        }
        last_pos = Some(pos);
        selected.insert(i, frames.len());
        frames.push((images[i].stamp_ns, wc, images[i].jpeg));
    }
    if frames.is_empty() {
        return Err(ing_err(format!(
            "no frame kept: {} images on {image_topic}, {dropped} without a pose within {} s on {pose_topic}, {skipped} skipped by subsampling",
            images.len(),
            opts.pose_tolerance_s
        )));
    }

    // Depth matching: depth message index -> frames.
    let mut depth_for: HashMap<usize, Vec<usize>> = HashMap::new();
    if let Some(dt) = &depth_topic {
        let ds = &p.depth[dt];
        let mut sorted: Vec<(u64, usize)> = ds.iter().enumerate().map(|(k, s)| (*s, k)).collect();
        sorted.sort();
        for (f, (stamp, _, _)) in frames.iter().enumerate() {
            let j = sorted.partition_point(|x| x.0 < *stamp);
            let best = [j.checked_sub(1), Some(j)].into_iter().flatten().filter_map(|k| sorted.get(k)).min_by_key(|x| x.0.abs_diff(*stamp));
            if let Some(&(s, k)) = best
                && s.abs_diff(*stamp) as f64 * 1e-9 <= opts.depth_tolerance_s
            {
                depth_for.entry(k).or_default().push(f);
            }
        }
    }

    // Pass 2: write images and depth.
    let stem = |f: usize| format!("{f:06}");
    let image_rel = |f: usize| format!("images/{}.{}", stem(f), if frames[f].2 { "jpg" } else { "png" });
    let depth_rel = |f: usize| format!("depth/{}.png", stem(f));
    let bar = if opts.progress {
        ProgressBar::new((frames.len() + depth_for.values().map(Vec::len).sum::<usize>()) as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(ksi_core::progress::style("frames"));
    bar.set_message("ingest");
    let mut has_depth = vec![false; frames.len()];
    let mut depth_size_mismatch = 0usize;
    let core = |context: String| move |source: ksi_core::CoreError| RecordError::Core { context, source };
    let frame_err = |m: &RawMsg<'_>, message: String| RecordError::Topic {
        path: path.into(),
        topic: m.topic.into(),
        message: format!("message {} (log time {} ns): {message}", m.index, m.log_time),
    };
    let (cw, chh) = (camera.width, camera.height);
    rec.for_each(|m| {
        if m.topic == image_topic {
            let Some(&f) = selected.get(&(m.index as usize)) else { return Ok(()) };
            let dst = out_session.join(image_rel(f));
            if m.type_name == "sensor_msgs/CompressedImage" {
                let c: ros::CompressedImage = decode(rec.path(), &m)?;
                let (w, h, rgb) = compressed_to_rgb(&c).map_err(|e| frame_err(&m, e))?;
                if (w, h) != (cw, chh) {
                    return Err(frame_err(&m, format!("image is {w}x{h} but camera_info says {cw}x{chh}")));
                }
                if frames[f].2 {
                    // Keep the recorded JPEG bytes: no second lossy encode.
                    ksi_core::io::write_atomic(&dst, &c.data).map_err(core(format!("frame {f}")))?;
                } else {
                    ksi_core::image_io::write_rgb(&dst, w, h, &rgb, 95).map_err(core(format!("frame {f}")))?;
                }
            } else {
                let img: ros::Image = decode(rec.path(), &m)?;
                let rgb = image_to_rgb(&img).map_err(|e| frame_err(&m, e))?;
                if (img.width, img.height) != (cw, chh) {
                    return Err(frame_err(&m, format!("image is {}x{} but camera_info says {cw}x{chh}", img.width, img.height)));
                }
                ksi_core::image_io::write_rgb(&dst, img.width, img.height, &rgb, 95).map_err(core(format!("frame {f}")))?;
            }
            bar.inc(1);
        } else if depth_topic.as_deref() == Some(m.topic) {
            let Some(fs) = depth_for.get(&(m.index as usize)) else { return Ok(()) };
            let (w, h, mm) = if m.type_name == "sensor_msgs/CompressedImage" {
                compressed_depth_to_mm(&decode(rec.path(), &m)?).map_err(|e| frame_err(&m, e))?
            } else {
                let img: ros::Image = decode(rec.path(), &m)?;
                (img.width, img.height, depth_image_to_mm(&img).map_err(|e| frame_err(&m, e))?)
            };
            for &f in fs {
                bar.inc(1);
                if (w, h) != (cw, chh) {
                    depth_size_mismatch += 1;
                    continue;
                }
                let d = DepthImage { width: w, height: h, mm: mm.clone() };
                ksi_core::image_io::write_depth(&out_session.join(depth_rel(f)), &d).map_err(core(format!("frame {f} depth")))?;
                has_depth[f] = true;
            }
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    if depth_size_mismatch > 0 {
        notes.push(format!("{depth_size_mismatch} depth images differ in size from the colour camera and were left out"));
    }
    if let Some(dt) = &depth_topic {
        let missing = has_depth.iter().filter(|d| !**d).count();
        if missing > 0 {
            notes.push(format!("{missing} frames have no depth on {dt} within {} s", opts.depth_tolerance_s));
        }
    }

    // poses.tum, then session.json last.
    let secs = |ns: u64| (ns / 1_000_000_000) as f64 + (ns % 1_000_000_000) as f64 * 1e-9;
    let poses: Vec<StampedPose> = frames.iter().map(|(s, wc, _)| StampedPose { timestamp: secs(*s), world_from_camera: *wc }).collect();
    ksi_core::pose::write_tum(&out_session.join(ksi_core::session::POSES_FILE), &poses).map_err(core("poses.tum".into()))?;
    let name = opts
        .name
        .clone()
        .unwrap_or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "recording".into()));
    let kind = match rec.format() {
        RecordingFormat::Mcap => "mcap",
        RecordingFormat::Bag => "rosbag",
    };
    let source = SessionSource {
        kind: kind.into(),
        uri: Some(path.display().to_string()),
        generator: Some(concat!("ksi-record/", env!("CARGO_PKG_VERSION")).into()),
        seed: None,
        description: Some(format!("image {image_topic}, poses {pose_topic}, extrinsic: {extrinsic_source}")),
    };
    let mut meta = SessionMeta::new(name, camera, source);
    meta.month = opts.month.clone();
    let bt = base_from_camera.translation.vector;
    let bq = base_from_camera.rotation.quaternion();
    meta.base_from_camera = Some([bt.x, bt.y, bt.z, bq.i, bq.j, bq.k, bq.w]);
    meta.frames = (0..frames.len())
        .map(|f| Frame { timestamp: secs(frames[f].0), image: image_rel(f), depth: has_depth[f].then(|| depth_rel(f)) })
        .collect();
    meta.extra = Some(serde_json::json!({
        "ingest": {
            "image_topic": image_topic, "camera_info_topic": info_topic, "depth_topic": depth_topic,
            "pose_topic": pose_topic, "images_seen": images.len(), "dropped_no_pose": dropped,
            "skipped_subsample": skipped, "notes": notes,
        }
    }));
    Session::create(out_session, meta).map_err(core("session.json".into()))?;

    Ok(IngestSummary {
        recording: path.into(),
        session: out_session.into(),
        format: rec.format(),
        image_topic,
        camera_info_topic: info_topic,
        depth_topic,
        pose_topic,
        images_seen: images.len(),
        frames: frames.len(),
        dropped_no_pose: dropped,
        skipped_subsample: skipped,
        depth_frames: has_depth.iter().filter(|d| **d).count(),
        base_from_camera,
        extrinsic_source,
        notes,
    })
}

/// CLI entry: ingest with a progress bar and return the summary text.
pub fn ingest_cmd(path: &Path, out: &Path, topics: &TopicOverrides, stride: usize, min_distance: f64) -> Result<String> {
    let opts = IngestOptions { topics: topics.clone(), stride, min_distance, progress: true, ..Default::default() };
    Ok(ingest(path, out, &opts)?.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(encoding: &str, w: u32, h: u32, step: u32, be: u8, data: Vec<u8>) -> ros::Image {
        ros::Image { header: ros::Header::default(), height: h, width: w, encoding: encoding.into(), is_bigendian: be, step, data }
    }

    #[test]
    fn raw_encodings_convert_to_rgb_with_row_padding() {
        // 2x1 bgra8 with 2 bytes of padding per row.
        let i = img("bgra8", 2, 1, 10, 0, vec![1, 2, 3, 255, 4, 5, 6, 255, 0, 0]);
        assert_eq!(image_to_rgb(&i).unwrap(), vec![3, 2, 1, 6, 5, 4]);
        let i = img("mono16", 1, 2, 2, 1, vec![0xAB, 0x01, 0x12, 0x34]);
        assert_eq!(image_to_rgb(&i).unwrap(), vec![0xAB; 3].into_iter().chain([0x12; 3]).collect::<Vec<_>>());
        assert!(image_to_rgb(&img("rgb8", 2, 2, 6, 0, vec![0; 11])).is_err(), "short data");
        assert!(image_to_rgb(&img("yuv422", 1, 1, 2, 0, vec![0; 2])).is_err());
    }

    #[test]
    fn depth_32fc1_and_inverse_compressed_depth() {
        let data: Vec<u8> = [1.5f32, f32::NAN, -1.0, 70.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        assert_eq!(depth_image_to_mm(&img("32FC1", 4, 1, 16, 0, data)).unwrap(), vec![1500, 0, 0, 0]);
        // 32FC1 compressedDepth: v = qa / depth + qb.
        let (qa, qb) = (100.0f32, -10.0f32);
        let vals: Vec<u16> = vec![0, ((qa / 2.0) + qb) as u16];
        let buf = image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::from_raw(2, 1, vals).unwrap();
        let mut png = Vec::new();
        buf.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png).unwrap();
        let mut data = Vec::new();
        data.extend_from_slice(&0i32.to_le_bytes());
        data.extend_from_slice(&qa.to_le_bytes());
        data.extend_from_slice(&qb.to_le_bytes());
        data.extend_from_slice(&png);
        let c = ros::CompressedImage { header: ros::Header::default(), format: "32FC1; compressedDepth png".into(), data };
        assert_eq!(compressed_depth_to_mm(&c).unwrap(), (2, 1, vec![0, 2000]));
        let short = ros::CompressedImage { format: "16UC1; compressedDepth".into(), data: vec![0; 5], ..Default::default() };
        assert!(compressed_depth_to_mm(&short).is_err());
    }

    #[test]
    fn tf_lookup_goes_through_the_common_ancestor() {
        let edge = |p: &str, c: &str, x: f64| ros::TransformStamped {
            header: ros::Header { frame_id: p.into(), ..Default::default() },
            child_frame_id: c.into(),
            transform: ros::Transform { translation: ros::Vector3 { x, y: 0.0, z: 0.0 }, rotation: ros::Quaternion::default() },
        };
        let mut t = TfTree::default();
        t.add(
            &ros::TfMessage {
                transforms: vec![edge("base_link", "cam_mount", 1.0), edge("cam_mount", "cam", 0.5), edge("base_link", "imu", 2.0)],
            },
            true,
        );
        assert!((t.lookup("base_link", "cam").unwrap().translation.x - 1.5).abs() < 1e-12);
        assert!((t.lookup("imu", "cam").unwrap().translation.x + 0.5).abs() < 1e-12);
        assert!(t.lookup("base_link", "elsewhere").is_none());
    }
}
