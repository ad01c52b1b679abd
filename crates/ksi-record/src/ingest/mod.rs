//! Recording ingest: MCAP (ROS 2 CDR, or ROS 1 encoding inside MCAP) and ROS 1 `.bag` files ->
//! [`RecordingInfo`] (topics, types, counts, time span, rates) and -> a `ksi_core` session folder.
//!
//! In: a recording, topic names (defaults: the BLT dataset's, then the topics our simulator
//! writes, see [`crate::session_writer::topics`]), subsampling and tolerance options. Out: a session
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
//! Beside the poses, a robot's other sensors ([`sensors`]): the NavSatFix fixes become
//! `gnss.csv` (the localiser's `--prior gnss`) in the map frame, converted around the datum
//! (the option [`IngestOptions::datum`], else the recording's `ksi.datum` MCAP metadata, else a
//! `geometry_msgs/PoseStamped` on `/local_xy_origin` (the swri_transform_util / mapviz origin:
//! x = longitude, y = latitude, z = altitude; what a ROS 1 bag carries), else, when the poses
//! themselves come from the fixes, their first fix; with odometry poses and no
//! datum the fixes cannot be put in the map frame and are left out, with a note); wheel odometry
//! (`/odom`, not the pose topic) becomes `odometry.tum` (the localiser's `--sequence`),
//! interpolated to each frame's stamp like the poses.
//!
//! Two passes over the file: the first ([`scan`]) decodes everything but the pixels (camera
//! info, poses, tf, image and depth stamps), the second ([`write`]) decodes, checks and writes the
//! kept images. Every image is decoded completely (JPEG strictly, see [`convert`]); a frame
//! whose image is damaged (corrupt JPEG data, a truncated raw image) is skipped and listed in
//! [`IngestSummary::bad_frames`], or stops the ingest with [`BadFrame::Stop`]. The session is
//! written into a folder beside `out` and renamed into place at the end (`poses.tum`, then
//! `session.json` last), so an interrupted or failed ingest leaves no folder that looks complete
//! and never mixes files into an existing one.
//!
//! Stages, one module each: [`recording`] (open MCAP / bag, walk messages), [`info`] (`ksi data
//! info`), [`scan`] (pass 1), [`tf`] (mounting), [`select`] (trajectory, camera, frame selection,
//! depth matching), [`sensors`] (GNSS and wheel odometry files), [`convert`] (pixels; JPEG entropy data checked by [`jpeg_check`]), [`write`] (pass 2 and session files).

use std::fmt;
use std::path::{Path, PathBuf};

use ksi_core::Pose;

use crate::error::{RecordError, Result};
use crate::session_writer::topics;

pub mod convert;
pub mod info;
pub mod jpeg_check;
pub(crate) mod recording;
pub(crate) mod scan;
pub(crate) mod select;
pub(crate) mod sensors;
pub(crate) mod tf;
pub(crate) mod write;

pub use convert::{compressed_depth_to_mm, compressed_to_rgb, decode_jpeg_strict, depth_image_to_mm, image_to_rgb};
pub use info::{RecordingInfo, TopicInfo, info, info_cmd};
pub use jpeg_check::{Corruption, JpegCorruption, JpegReport, check_jpeg};
pub use recording::RecordingFormat;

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
const WHEEL_CANDIDATES: &[&str] = &[topics::WHEEL_ODOMETRY, "/odometry/wheel"];

/// What [`ingest`] does with a frame whose image does not decode cleanly.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BadFrame {
    /// Leave the frame out and list it in [`IngestSummary::bad_frames`] (the default).
    #[default]
    Skip,
    /// Stop the ingest with an error naming the message.
    Stop,
}

impl BadFrame {
    /// Parses `skip` or `stop`.
    pub fn parse(s: &str) -> Result<Self> {
        match s {
            "skip" => Ok(Self::Skip),
            "stop" => Ok(Self::Stop),
            other => {
                Err(RecordError::Ingest { path: PathBuf::from("--on-bad-frame"), message: format!("`{other}`: expected skip or stop") })
            }
        }
    }
}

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
    /// `sensor_msgs/NavSatFix`: the poses when no odometry topic has messages, and `gnss.csv`.
    pub gps: Option<String>,
    /// Wheel odometry (`nav_msgs/Odometry`) for `odometry.tum`; `Some("")` disables it.
    pub wheel_odometry: Option<String>,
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
    /// Replace a non-empty output folder (the new session is written beside it and renamed into
    /// place). Without it a non-empty output folder is refused.
    pub overwrite: bool,
    /// What to do with a frame whose image does not decode cleanly.
    pub on_bad_frame: BadFrame,
    /// Show a progress bar on stderr.
    pub progress: bool,
    /// Geodetic origin of the map frame, for putting GNSS fixes into it (default: the
    /// recording's `ksi.datum` metadata, or its `/local_xy_origin` message).
    pub datum: Option<crate::geo::GeoOrigin>,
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
            on_bad_frame: BadFrame::default(),
            progress: false,
            datum: None,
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
    /// Frames left out because their image did not decode cleanly, one line each (topic,
    /// message index, log time, reason).
    pub bad_frames: Vec<String>,
    /// `gnss.csv`: the NavSatFix topic, the fixes written and where the datum came from.
    pub gnss: Option<sensors::GnssWritten>,
    /// `odometry.tum`: the wheel odometry topic used.
    pub wheel_odometry_topic: Option<String>,
}

impl fmt::Display for IngestSummary {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} ({}) -> {}", self.recording.display(), self.format, self.session.display())?;
        writeln!(f, "  image        {}", self.image_topic)?;
        writeln!(f, "  camera_info  {}", self.camera_info_topic)?;
        writeln!(f, "  depth        {}", self.depth_topic.as_deref().unwrap_or("-"))?;
        writeln!(f, "  poses        {}", self.pose_topic)?;
        writeln!(f, "  extrinsic    {}", self.extrinsic_source)?;
        match &self.gnss {
            Some(g) => writeln!(f, "  gnss.csv     {} ({} fixes, datum: {})", g.topic, g.fixes, g.datum_source)?,
            None => writeln!(f, "  gnss.csv     -")?,
        }
        writeln!(f, "  odometry.tum {}", self.wheel_odometry_topic.as_deref().unwrap_or("-"))?;
        writeln!(
            f,
            "  {} images: {} frames written ({} with depth), {} without pose, {} skipped by subsampling",
            self.images_seen, self.frames, self.depth_frames, self.dropped_no_pose, self.skipped_subsample
        )?;
        for n in &self.notes {
            writeln!(f, "  note: {n}")?;
        }
        if !self.bad_frames.is_empty() {
            writeln!(f, "  warning: {} frames skipped because their image is damaged:", self.bad_frames.len())?;
            for b in &self.bad_frames {
                writeln!(f, "    {b}")?;
            }
        }
        Ok(())
    }
}

/// Checks the numeric options.
fn check_options(path: &Path, opts: &IngestOptions) -> Result<()> {
    let ing_err = |message: String| RecordError::Ingest { path: path.into(), message };
    if opts.stride == 0 {
        return Err(ing_err("option `stride` must be at least 1".into()));
    }
    if !(opts.min_distance >= 0.0 && opts.pose_tolerance_s >= 0.0 && opts.max_pose_gap_s >= 0.0 && opts.depth_tolerance_s >= 0.0) {
        return Err(ing_err("options min_distance and the tolerances must be non-negative numbers".into()));
    }
    Ok(())
}

/// Ingests a recording into a session folder; see the module docs.
pub fn ingest(path: &Path, out_session: &Path, opts: &IngestOptions) -> Result<IngestSummary> {
    check_options(path, opts)?;
    let staging = write::OutDir::begin(path, out_session, opts.overwrite)?;
    let rec = recording::Recording::open(path)?;
    let cand = scan::Candidates::new(&opts.topics);
    let mut bad = Vec::new();
    let mut p = scan::scan(&rec, &cand, opts.on_bad_frame, &mut bad)?;
    let chosen = p.choose(path, &cand, &opts.topics)?;
    let mut notes = chosen.notes.clone();
    let traj = select::trajectory(path, &p, &chosen, &cand, opts, &mut notes)?;
    let (base_from_camera, extrinsic_source) = select::mounting(&mut p, &chosen, &traj, opts, &mut notes);
    let camera = select::camera_from_info(path, &p, &chosen, &mut notes)?;
    let selection = select::select_frames(path, &p, &chosen, &traj, &base_from_camera, opts)?;
    let depth_for = select::match_depth(&p, &chosen, &selection, opts);
    let plan = write::Plan { rec: &rec, chosen: &chosen, selection: &selection, depth_for: &depth_for, camera: &camera, opts };
    let written = write::write_frames(&plan, staging.dir(), &mut bad, &mut notes)?;
    let kept: Vec<u64> = written.kept.iter().map(|&f| selection.frames[f].stamp_ns).collect();
    let gnss = sensors::write_gnss(path, &rec, &p, &cand, &traj, opts, staging.dir(), &mut notes)?;
    let wheel_odometry_topic = sensors::write_wheel_odometry(&p, &cand, &traj, &base_from_camera, &kept, opts, staging.dir(), &mut notes)?;
    let images_seen = p.images[&chosen.image_topic].len() + bad.iter().filter(|b| b.in_scan).count();
    let summary = IngestSummary {
        recording: path.into(),
        session: out_session.into(),
        format: rec.format(),
        image_topic: chosen.image_topic.clone(),
        camera_info_topic: chosen.info_topic.clone(),
        depth_topic: chosen.depth_topic.clone(),
        pose_topic: traj.pose_topic.clone(),
        images_seen,
        frames: written.kept.len(),
        dropped_no_pose: selection.dropped,
        skipped_subsample: selection.skipped,
        depth_frames: written.kept.iter().filter(|&&f| written.has_depth[f]).count(),
        base_from_camera,
        extrinsic_source,
        notes,
        bad_frames: bad.iter().map(|b| b.line.clone()).collect(),
        gnss,
        wheel_odometry_topic,
    };
    write::write_session(&plan, &written, &summary, staging.dir())?;
    staging.commit()?;
    Ok(summary)
}

/// CLI entry: ingest with `opts` and return the summary text (damaged frames are listed).
pub fn ingest_cmd(path: &Path, out: &Path, opts: &IngestOptions) -> Result<String> {
    Ok(ingest(path, out, opts)?.to_string())
}
