//! The session folder: the one on-disk format every tool reads and writes.
//!
//! ```text
//! <session>/
//!   session.json                 name, month, camera, source, frames (validated by schemas/session.schema.json)
//!   poses.tum                    optional: world_from_camera per frame, same order and stamps as frames
//!   gnss.csv                     optional: GNSS fixes in the world frame (`timestamp,x,y,z,sigma_m`, see [`crate::gnss`])
//!   odometry.tum                 optional: odom_from_camera per frame (wheel/visual odometry: drifts, so only
//!                                its relative motion between frames is meaningful), same order and stamps
//!   images/<stem>.png|jpg        RGB images
//!   depth/<stem>.png             optional: 16-bit z-depth, millimetres, 0 = none
//!   annotations/<stem>.json      optional: instances (validated by schemas/annotations.schema.json)
//! ```

use std::collections::HashSet;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::annotation::ImageAnnotations;
use crate::camera::Camera;
use crate::error::{CoreError, Result};
use crate::image_io::{self, DepthImage};
use crate::pose::{self, StampedPose};
use crate::schema::{self, SchemaKind};

/// File name of the session manifest.
pub const SESSION_FILE: &str = "session.json";
/// File name of the trajectory.
pub const POSES_FILE: &str = "poses.tum";
/// File name of the GNSS fixes.
pub const GNSS_FILE: &str = "gnss.csv";
/// File name of the odometry trajectory.
pub const ODOMETRY_FILE: &str = "odometry.tum";
/// Largest difference (s) between a frame's stamp and its poses.tum line.
pub const STAMP_TOLERANCE: f64 = 1e-5;

/// How the session came to be.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SessionSource {
    /// `synthetic`, `mcap`, `rosbag`, `images` or `import`.
    pub kind: String,
    /// File or dataset it came from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub uri: Option<String>,
    /// Tool and version that wrote it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<String>,
    /// Random seed (synthetic sessions).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Free text.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub description: Option<String>,
}

/// One frame of the session.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    /// Seconds.
    pub timestamp: f64,
    /// Image path relative to the session folder.
    pub image: String,
    /// Depth path relative to the session folder.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth: Option<String>,
}

impl Frame {
    /// File stem of the image (`images/000012.png` -> `000012`), which names its annotation file.
    pub fn stem(&self) -> String {
        Path::new(&self.image).file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
    }
}

/// Contents of `session.json`.
///
/// A frame may carry its own image size (`width`/`height` in its `frames` entry) when it differs
/// from the camera's: sessions made from a plain folder of mixed-size images
/// (`ksi data import --format images`, labelme imports). The camera then only gives the first
/// image's size and placeholder intrinsics; annotation and dataset export use each frame's own
/// size ([`SessionMeta::frame_size`]), while geometry (maps, localisation, pose evaluation) needs
/// one camera and refuses such sessions ([`Session::require_one_size`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SessionJson", into = "SessionJson")]
pub struct SessionMeta {
    /// Always `ksi-session`.
    pub format: String,
    /// Format version (1).
    pub version: u32,
    /// Session name.
    pub name: String,
    /// Lower-case month name.
    pub month: Option<String>,
    /// ISO date `YYYY-MM-DD`.
    pub date: Option<String>,
    /// Intrinsics shared by all frames.
    pub camera: Camera,
    /// Provenance.
    pub source: SessionSource,
    /// Camera extrinsic on the robot `[tx, ty, tz, qx, qy, qz, qw]` (base_from_camera).
    pub base_from_camera: Option<[f64; 7]>,
    /// Frames in time order.
    pub frames: Vec<Frame>,
    /// Tool-specific data.
    pub extra: Option<serde_json::Value>,
    /// Per-frame image size where it differs from the camera's (index = frame index; missing or
    /// `None` = the camera's size). Set through [`SessionMeta::push_frame_sized`] or
    /// [`SessionMeta::set_frame_size`].
    frame_sizes: Vec<Option<[u32; 2]>>,
}

/// `session.json` as written: [`SessionMeta`] with each frame's own size inside its entry.
#[derive(Serialize, Deserialize)]
struct SessionJson {
    format: String,
    version: u32,
    name: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    month: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    date: Option<String>,
    camera: Camera,
    source: SessionSource,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    base_from_camera: Option<[f64; 7]>,
    frames: Vec<FrameJson>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    extra: Option<serde_json::Value>,
}

/// A `frames` entry: the frame and, for a frame whose image is not the camera's size, its size.
#[derive(Serialize, Deserialize)]
struct FrameJson {
    #[serde(flatten)]
    frame: Frame,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    width: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    height: Option<u32>,
}

impl TryFrom<SessionJson> for SessionMeta {
    type Error = String;
    fn try_from(j: SessionJson) -> std::result::Result<Self, String> {
        let mut frames = Vec::with_capacity(j.frames.len());
        let mut frame_sizes = Vec::with_capacity(j.frames.len());
        for (k, f) in j.frames.into_iter().enumerate() {
            frame_sizes.push(match (f.width, f.height) {
                (Some(w), Some(h)) => Some([w, h]),
                (None, None) => None,
                _ => return Err(format!("frames[{k}]: `width` and `height` go together (the frame's own image size)")),
            });
            frames.push(f.frame);
        }
        trim_sizes(&mut frame_sizes);
        Ok(Self {
            format: j.format,
            version: j.version,
            name: j.name,
            month: j.month,
            date: j.date,
            camera: j.camera,
            source: j.source,
            base_from_camera: j.base_from_camera,
            frames,
            extra: j.extra,
            frame_sizes,
        })
    }
}

/// Drops trailing `None`s, so that equal manifests compare equal however they were built.
fn trim_sizes(sizes: &mut Vec<Option<[u32; 2]>>) {
    while sizes.last().is_some_and(Option::is_none) {
        sizes.pop();
    }
}

impl From<SessionMeta> for SessionJson {
    fn from(m: SessionMeta) -> Self {
        let frames = m
            .frames
            .into_iter()
            .enumerate()
            .map(|(i, frame)| {
                let size = m.frame_sizes.get(i).copied().flatten();
                FrameJson { frame, width: size.map(|s| s[0]), height: size.map(|s| s[1]) }
            })
            .collect();
        Self {
            format: m.format,
            version: m.version,
            name: m.name,
            month: m.month,
            date: m.date,
            camera: m.camera,
            source: m.source,
            base_from_camera: m.base_from_camera,
            frames,
            extra: m.extra,
        }
    }
}

impl SessionMeta {
    /// A new manifest with no frames.
    pub fn new(name: impl Into<String>, camera: Camera, source: SessionSource) -> Self {
        Self {
            format: "ksi-session".into(),
            version: 1,
            name: name.into(),
            month: None,
            date: None,
            camera,
            source,
            base_from_camera: None,
            frames: Vec::new(),
            extra: None,
            frame_sizes: Vec::new(),
        }
    }

    /// Image size `(width, height)` of frame `i`: its own if it has one, else the camera's.
    pub fn frame_size(&self, i: usize) -> (u32, u32) {
        match self.frame_sizes.get(i).copied().flatten() {
            Some([w, h]) => (w, h),
            None => (self.camera.width, self.camera.height),
        }
    }

    /// Sets frame `i`'s image size (stored only when it differs from the camera's).
    pub fn set_frame_size(&mut self, i: usize, width: u32, height: u32) {
        if i >= self.frames.len() {
            return;
        }
        if self.frame_sizes.len() <= i {
            self.frame_sizes.resize(i + 1, None);
        }
        self.frame_sizes[i] = ((width, height) != (self.camera.width, self.camera.height)).then_some([width, height]);
        trim_sizes(&mut self.frame_sizes);
    }

    /// Appends a frame whose image is `width` x `height` (which may differ from the camera's).
    pub fn push_frame_sized(&mut self, frame: Frame, width: u32, height: u32) {
        self.frames.push(frame);
        self.set_frame_size(self.frames.len() - 1, width, height);
    }

    /// Whether some frame's image size differs from the camera's.
    pub fn has_mixed_sizes(&self) -> bool {
        self.frame_sizes.iter().take(self.frames.len()).any(Option::is_some)
    }
}

/// An opened session folder.
#[derive(Debug, Clone)]
pub struct Session {
    root: PathBuf,
    /// The parsed manifest.
    pub meta: SessionMeta,
}

/// What a deep validation looked at.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ValidationReport {
    /// Frames checked.
    pub frames: usize,
    /// Depth images checked.
    pub depth: usize,
    /// Annotation files checked.
    pub annotations: usize,
    /// Instances in those files.
    pub instances: usize,
    /// Whether poses.tum exists (and matched).
    pub poses: bool,
}

impl Session {
    /// Opens a session: parses and validates `session.json` (schema and consistency).
    pub fn open(root: impl AsRef<Path>) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        let path = root.join(SESSION_FILE);
        let bytes = crate::io::read(&path)?;
        let meta: SessionMeta = schema::load(SchemaKind::Session, &bytes, &path)?;
        check_meta(&meta, &path)?;
        Ok(Self { root, meta })
    }

    /// Writes `meta` as a new or updated session at `root` (validated first, written atomically).
    pub fn create(root: impl AsRef<Path>, meta: SessionMeta) -> Result<Self> {
        let root = root.as_ref().to_path_buf();
        let s = Self { root, meta };
        s.save()?;
        Ok(s)
    }

    /// Re-validates and atomically rewrites `session.json`.
    pub fn save(&self) -> Result<()> {
        let path = self.root.join(SESSION_FILE);
        let value = serde_json::to_value(&self.meta).map_err(|e| CoreError::Json { path: path.clone(), message: e.to_string() })?;
        schema::validate(SchemaKind::Session, &value, &path)?;
        check_meta(&self.meta, &path)?;
        crate::io::write_json_atomic(&path, &value)
    }

    /// Session folder.
    pub fn root(&self) -> &Path {
        &self.root
    }
    /// Number of frames.
    pub fn len(&self) -> usize {
        self.meta.frames.len()
    }
    /// Whether the session has no frames.
    pub fn is_empty(&self) -> bool {
        self.meta.frames.is_empty()
    }
    /// Camera intrinsics.
    pub fn camera(&self) -> &Camera {
        &self.meta.camera
    }
    /// Image size `(width, height)` of frame `i` (the camera's unless the frame has its own).
    pub fn frame_size(&self, i: usize) -> (u32, u32) {
        self.meta.frame_size(i)
    }

    /// Absolute path of frame `i`'s image.
    pub fn image_path(&self, i: usize) -> PathBuf {
        self.root.join(&self.meta.frames[i].image)
    }
    /// Absolute path of frame `i`'s depth image, if it has one.
    pub fn depth_path(&self, i: usize) -> Option<PathBuf> {
        self.meta.frames[i].depth.as_ref().map(|d| self.root.join(d))
    }
    /// Path of frame `i`'s annotation file (which may not exist).
    pub fn annotation_path(&self, i: usize) -> PathBuf {
        self.root.join("annotations").join(format!("{}.json", self.meta.frames[i].stem()))
    }
    /// Path of the trajectory file.
    pub fn poses_path(&self) -> PathBuf {
        self.root.join(POSES_FILE)
    }

    /// Path of the odometry file.
    pub fn odometry_path(&self) -> PathBuf {
        self.root.join(ODOMETRY_FILE)
    }

    /// Path of the GNSS file.
    pub fn gnss_path(&self) -> PathBuf {
        self.root.join(GNSS_FILE)
    }

    /// Reads gnss.csv if present.
    pub fn read_gnss(&self) -> Result<Option<Vec<crate::gnss::GnssFix>>> {
        let p = self.gnss_path();
        if !p.exists() {
            return Ok(None);
        }
        crate::gnss::read_gnss(&p).map(Some)
    }

    /// Reads odometry.tum if present, checked like poses.tum (one line per frame, same stamps).
    pub fn read_odometry(&self) -> Result<Option<Vec<StampedPose>>> {
        self.read_trajectory(&self.odometry_path())
    }

    /// Decodes frame `i`'s image, checking its size against the frame's ([`Session::frame_size`]).
    pub fn read_image(&self, i: usize) -> Result<image::RgbImage> {
        let path = self.image_path(i);
        let img = image_io::read_rgb(&path)?;
        self.check_size(i, &path, img.width(), img.height())?;
        Ok(img)
    }

    /// Reads frame `i`'s depth, if the frame has one, checking its size.
    pub fn read_depth(&self, i: usize) -> Result<Option<DepthImage>> {
        let Some(path) = self.depth_path(i) else {
            return Ok(None);
        };
        let d = image_io::read_depth(&path)?;
        self.check_size(i, &path, d.width, d.height)?;
        Ok(Some(d))
    }

    /// Reads frame `i`'s annotations, `None` if the file does not exist.
    pub fn read_annotations(&self, i: usize) -> Result<Option<ImageAnnotations>> {
        let path = self.annotation_path(i);
        if !path.exists() {
            return Ok(None);
        }
        let a = ImageAnnotations::read(&path)?;
        self.check_size(i, &path, a.width, a.height)?;
        Ok(Some(a))
    }

    /// Writes frame `i`'s annotations atomically.
    pub fn write_annotations(&self, i: usize, a: &ImageAnnotations) -> Result<()> {
        let path = self.annotation_path(i);
        self.check_size(i, &path, a.width, a.height)?;
        a.check(&path)?;
        a.write(&path)
    }

    /// Reads poses.tum if present, checking that it has one line per frame with matching stamps.
    pub fn read_poses(&self) -> Result<Option<Vec<StampedPose>>> {
        self.read_trajectory(&self.poses_path())
    }

    fn read_trajectory(&self, path: &Path) -> Result<Option<Vec<StampedPose>>> {
        let path = path.to_path_buf();
        if !path.exists() {
            return Ok(None);
        }
        let poses = pose::read_tum(&path)?;
        if poses.len() != self.len() {
            return Err(CoreError::invalid(&path, format!("{} poses but session.json lists {} frames", poses.len(), self.len())));
        }
        for (k, (p, f)) in poses.iter().zip(&self.meta.frames).enumerate() {
            if (p.timestamp - f.timestamp).abs() > STAMP_TOLERANCE {
                return Err(CoreError::invalid(
                    &path,
                    format!("pose {k} has stamp {:.6} but frame {k} ({}) has {:.6}", p.timestamp, f.image, f.timestamp),
                ));
            }
        }
        Ok(Some(poses))
    }

    /// Writes poses.tum atomically (one pose per frame, same stamps).
    pub fn write_poses(&self, poses: &[StampedPose]) -> Result<()> {
        let path = self.poses_path();
        if poses.len() != self.len() {
            return Err(CoreError::invalid(&path, format!("{} poses for {} frames", poses.len(), self.len())));
        }
        pose::write_tum(&path, poses)
    }

    fn check_size(&self, i: usize, path: &Path, w: u32, h: u32) -> Result<()> {
        let (fw, fh) = self.frame_size(i);
        if (w, h) != (fw, fh) {
            return Err(CoreError::invalid(path, format!("{w}x{h} but session.json says {fw}x{fh}")));
        }
        Ok(())
    }

    /// Refuses a session whose frames are not all the camera's size (see [`SessionMeta`]): for
    /// the stages that need one camera (features, maps, localisation, pose evaluation).
    pub fn require_one_size(&self) -> Result<()> {
        if let Some(i) = (0..self.len()).find(|&i| self.frame_size(i) != (self.meta.camera.width, self.meta.camera.height)) {
            let (w, h) = self.frame_size(i);
            return Err(CoreError::invalid(
                self.root.join(SESSION_FILE),
                format!(
                    "frame {i} ({}) is {w}x{h} but the camera is {}x{}: a session of mixed image sizes is for annotation and export only",
                    self.meta.frames[i].image, self.meta.camera.width, self.meta.camera.height
                ),
            ));
        }
        Ok(())
    }

    /// Checks every file the manifest names: images exist with the frame's size (header only),
    /// depth images are 16-bit with that size, annotation files validate, poses match frames.
    pub fn validate_files(&self) -> Result<ValidationReport> {
        self.validate(false)
    }

    /// Like [`Session::validate_files`], and with `decode` also decodes every image and depth
    /// file completely (finds truncated or corrupt files, not just bad headers).
    pub fn validate(&self, decode: bool) -> Result<ValidationReport> {
        let mut report = ValidationReport { frames: self.len(), ..Default::default() };
        for i in 0..self.len() {
            let path = self.image_path(i);
            let (w, h) = image_io::image_size(&path)?;
            self.check_size(i, &path, w, h)?;
            if decode {
                self.read_image(i)?;
            }
            if let Some(dp) = self.depth_path(i) {
                let (w, h) = image_io::image_size(&dp)?;
                self.check_size(i, &dp, w, h)?;
                if decode {
                    self.read_depth(i)?;
                }
                report.depth += 1;
            }
            if let Some(a) = self.read_annotations(i)? {
                report.annotations += 1;
                report.instances += a.instances.len();
            }
        }
        report.poses = self.read_poses()?.is_some();
        Ok(report)
    }
}

fn check_meta(meta: &SessionMeta, path: &Path) -> Result<()> {
    let mut names = HashSet::new();
    let mut stems = HashSet::new();
    for (k, f) in meta.frames.iter().enumerate() {
        if !f.timestamp.is_finite() {
            return Err(CoreError::invalid(path, format!("frames[{k}].timestamp is not finite")));
        }
        if !names.insert(f.image.as_str()) {
            return Err(CoreError::invalid(path, format!("frames[{k}].image `{}` is listed twice", f.image)));
        }
        if !stems.insert(f.stem()) {
            return Err(CoreError::invalid(
                path,
                format!("frames[{k}].image `{}`: another frame has the same file stem, so their annotation files would collide", f.image),
            ));
        }
        if k > 0 && f.timestamp < meta.frames[k - 1].timestamp {
            return Err(CoreError::invalid(path, format!("frames[{k}].timestamp {:.6} is earlier than frames[{}]", f.timestamp, k - 1)));
        }
    }
    let c = &meta.camera;
    for (name, v) in [("fx", c.fx), ("fy", c.fy), ("cx", c.cx), ("cy", c.cy)] {
        if !v.is_finite() {
            return Err(CoreError::Schema { path: path.to_path_buf(), field: format!("/camera/{name}"), message: "must be finite".into() });
        }
    }
    Ok(())
}

#[cfg(test)]
mod frame_size_tests {
    use super::*;

    #[test]
    fn per_frame_sizes_round_trip_through_session_json_and_are_checked() {
        let src = SessionSource { kind: "images".into(), uri: None, generator: None, seed: None, description: None };
        let mut meta = SessionMeta::new("m", Camera::pinhole(64, 48, 64.0, 64.0, 32.0, 24.0), src);
        meta.push_frame_sized(Frame { timestamp: 0.0, image: "images/a.png".into(), depth: None }, 40, 30);
        meta.push_frame_sized(Frame { timestamp: 1.0, image: "images/b.png".into(), depth: None }, 64, 48);
        assert_eq!((meta.frame_size(0), meta.frame_size(1)), ((40, 30), (64, 48)));
        assert!(meta.has_mixed_sizes());
        let v = serde_json::to_value(&meta).expect("json");
        assert_eq!((v["frames"][0]["width"].as_u64(), v["frames"][0]["height"].as_u64()), (Some(40), Some(30)));
        assert!(v["frames"][1].get("width").is_none(), "the camera's size is not repeated");
        crate::schema::validate(SchemaKind::Session, &v, Path::new("session.json")).expect("schema");
        let back: SessionMeta = serde_json::from_value(v.clone()).expect("parse");
        assert_eq!(back, meta);
        let mut half = v;
        half["frames"][0].as_object_mut().expect("frame").remove("height");
        assert!(crate::schema::validate(SchemaKind::Session, &half, Path::new("session.json")).is_err(), "width without height");
        assert!(serde_json::from_value::<SessionMeta>(half).is_err());
    }
}
