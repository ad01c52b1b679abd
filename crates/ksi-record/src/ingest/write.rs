//! Pass 2 of the ingest and the session files.
//!
//! In: the recording, the chosen frames and depth matching. Out: `images/`, `depth/`,
//! `poses.tum` and `session.json` in a folder beside the requested output ([`OutDir`]), which is
//! renamed into place at the end. Each kept image is decoded completely (JPEG strictly) and
//! checked against the camera size; a damaged one is skipped and listed, or stops the ingest.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use indicatif::ProgressBar;
use ksi_core::image_io::DepthImage;
use ksi_core::session::{Frame, SessionMeta, SessionSource};
use ksi_core::{Camera, Session, StampedPose};

use super::convert::{compressed_depth_to_mm, compressed_to_rgb, depth_image_to_mm, image_to_rgb};
use super::recording::{RawMsg, Recording, RecordingFormat, decode};
use super::scan::{BadLine, Chosen, bad_line};
use super::select::Selection;
use super::{BadFrame, IngestOptions, IngestSummary};
use crate::error::{RecordError, Result};
use crate::ros;

/// The output folder: refused when not empty (unless `overwrite`), written beside as
/// `.<name>.partial-<pid>` and renamed into place by [`OutDir::commit`].
pub(crate) struct OutDir {
    target: PathBuf,
    tmp: PathBuf,
    done: bool,
}

fn sibling(target: &Path, tag: &str) -> PathBuf {
    let name = target.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "session".into());
    target.with_file_name(format!(".{name}.{tag}-{}", std::process::id()))
}

impl OutDir {
    pub(crate) fn begin(recording: &Path, target: &Path, overwrite: bool) -> Result<Self> {
        let target = std::path::absolute(target).map_err(|e| RecordError::io(target, e))?;
        let non_empty = std::fs::read_dir(&target).map(|mut d| d.next().is_some()).unwrap_or(false);
        if non_empty && !overwrite {
            return Err(RecordError::Ingest {
                path: recording.into(),
                message: format!("{} is not empty; choose a new folder or pass --overwrite to replace it", target.display()),
            });
        }
        if target.exists() && !target.is_dir() {
            return Err(RecordError::Ingest { path: recording.into(), message: format!("{} is not a folder", target.display()) });
        }
        let tmp = sibling(&target, "partial");
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| RecordError::io(&tmp, e))?;
        }
        std::fs::create_dir_all(&tmp).map_err(|e| RecordError::io(&tmp, e))?;
        Ok(Self { target, tmp, done: false })
    }

    pub(crate) fn dir(&self) -> &Path {
        &self.tmp
    }

    /// Replaces the target with the written session.
    pub(crate) fn commit(mut self) -> Result<()> {
        let old = sibling(&self.target, "old");
        ksi_core::io::replace_dir(&self.tmp, &self.target, &old).map_err(|(p, e)| RecordError::io(&p, e))?;
        self.done = true;
        Ok(())
    }
}

impl Drop for OutDir {
    fn drop(&mut self) {
        if !self.done {
            let _ = std::fs::remove_dir_all(&self.tmp);
        }
    }
}

/// Everything pass 2 needs.
pub(crate) struct Plan<'a> {
    pub rec: &'a Recording,
    pub chosen: &'a Chosen,
    pub selection: &'a Selection,
    pub depth_for: &'a HashMap<usize, Vec<usize>>,
    pub camera: &'a Camera,
    pub opts: &'a IngestOptions,
}

impl Plan<'_> {
    fn image_rel(&self, f: usize) -> String {
        format!("images/{f:06}.{}", if self.selection.frames[f].jpeg { "jpg" } else { "png" })
    }
}

fn depth_rel(f: usize) -> String {
    format!("depth/{f:06}.png")
}

/// What pass 2 wrote.
pub(crate) struct Written {
    /// Frame numbers written, in order (damaged ones left out).
    pub kept: Vec<usize>,
    pub has_depth: Vec<bool>,
}

fn core(context: String) -> impl FnOnce(ksi_core::CoreError) -> RecordError {
    move |source| RecordError::Core { context, err: source }
}

/// Decodes one colour message completely and writes it; `Err(reason)` for a damaged image.
fn write_image(plan: &Plan<'_>, m: &RawMsg<'_>, f: usize, dst: &Path) -> Result<std::result::Result<(), String>> {
    let (cw, ch) = (plan.camera.width, plan.camera.height);
    if m.type_name == "sensor_msgs/CompressedImage" {
        let c: ros::CompressedImage = decode(plan.rec.path(), m)?;
        let (w, h, rgb) = match compressed_to_rgb(&c) {
            Ok(x) => x,
            Err(e) => return Ok(Err(e)),
        };
        if (w, h) != (cw, ch) {
            return Ok(Err(format!("image is {w}x{h} but camera_info says {cw}x{ch}")));
        }
        if plan.selection.frames[f].jpeg {
            // Keep the recorded JPEG bytes (they decoded cleanly): no second lossy encode.
            ksi_core::io::write_atomic(dst, &c.data).map_err(core(format!("frame {f}")))?;
        } else {
            ksi_core::image_io::write_rgb(dst, w, h, &rgb, 95).map_err(core(format!("frame {f}")))?;
        }
    } else {
        let img: ros::Image = match decode(plan.rec.path(), m) {
            Ok(i) => i,
            Err(e) => return Ok(Err(e.to_string())),
        };
        let rgb = match image_to_rgb(&img) {
            Ok(x) => x,
            Err(e) => return Ok(Err(e)),
        };
        if (img.width, img.height) != (cw, ch) {
            return Ok(Err(format!("image is {}x{} but camera_info says {cw}x{ch}", img.width, img.height)));
        }
        ksi_core::image_io::write_rgb(dst, img.width, img.height, &rgb, 95).map_err(core(format!("frame {f}")))?;
    }
    Ok(Ok(()))
}

/// Decodes one depth message and writes it for its frames.
fn write_depth(plan: &Plan<'_>, m: &RawMsg<'_>, fs: &[usize], out: &Path, has_depth: &mut [bool], mismatch: &mut usize) -> Result<()> {
    let frame_err =
        |message: String| RecordError::Topic { path: plan.rec.path().into(), topic: m.topic.into(), message: bad_line(m, &message) };
    let (w, h, mm) = if m.type_name == "sensor_msgs/CompressedImage" {
        compressed_depth_to_mm(&decode(plan.rec.path(), m)?).map_err(frame_err)?
    } else {
        let img: ros::Image = decode(plan.rec.path(), m)?;
        (img.width, img.height, depth_image_to_mm(&img).map_err(frame_err)?)
    };
    for &f in fs {
        if (w, h) != (plan.camera.width, plan.camera.height) {
            *mismatch += 1;
            continue;
        }
        let d = DepthImage { width: w, height: h, mm: mm.clone() };
        ksi_core::image_io::write_depth(&out.join(depth_rel(f)), &d).map_err(core(format!("frame {f} depth")))?;
        has_depth[f] = true;
    }
    Ok(())
}

/// Pass 2: decodes, checks and writes the kept images and their depth into `out`.
pub(crate) fn write_frames(plan: &Plan<'_>, out: &Path, bad: &mut Vec<BadLine>, notes: &mut Vec<String>) -> Result<Written> {
    let n = plan.selection.frames.len();
    let bar = if plan.opts.progress {
        ProgressBar::new((n + plan.depth_for.values().map(Vec::len).sum::<usize>()) as u64)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(ksi_core::progress::style("frames"));
    bar.set_message("ingest");
    let mut has_depth = vec![false; n];
    let mut damaged = vec![false; n];
    let mut mismatch = 0usize;
    let depth_topic = plan.chosen.depth_topic.as_deref();
    plan.rec.for_each(|m| {
        if m.topic == plan.chosen.image_topic {
            let Some(&f) = plan.selection.by_index.get(&m.index) else { return Ok(()) };
            if let Err(reason) = write_image(plan, &m, f, &out.join(plan.image_rel(f)))? {
                if plan.opts.on_bad_frame == BadFrame::Stop {
                    return Err(RecordError::Topic {
                        path: plan.rec.path().into(),
                        topic: m.topic.into(),
                        message: format!("{} (pass --on-bad-frame skip to leave such frames out)", bad_line(&m, &reason)),
                    });
                }
                bad.push(BadLine { line: bad_line(&m, &reason), in_scan: false });
                damaged[f] = true;
            }
            bar.inc(1);
        } else if depth_topic == Some(m.topic) {
            let Some(fs) = plan.depth_for.get(&(m.index as usize)) else { return Ok(()) };
            write_depth(plan, &m, fs, out, &mut has_depth, &mut mismatch)?;
            bar.inc(fs.len() as u64);
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    // A damaged frame's depth (written in either order) goes too.
    for f in 0..n {
        if damaged[f] && has_depth[f] {
            let _ = std::fs::remove_file(out.join(depth_rel(f)));
            has_depth[f] = false;
        }
    }
    if mismatch > 0 {
        notes.push(format!("{mismatch} depth images differ in size from the colour camera and were left out"));
    }
    let kept: Vec<usize> = (0..n).filter(|&f| !damaged[f]).collect();
    if let Some(dt) = depth_topic {
        let missing = kept.iter().filter(|&&f| !has_depth[f]).count();
        if missing > 0 {
            notes.push(format!("{missing} frames have no depth on {dt} within {} s", plan.opts.depth_tolerance_s));
        }
    }
    if kept.is_empty() {
        return Err(RecordError::Ingest {
            path: plan.rec.path().into(),
            message: format!("every kept image is damaged: {}", bad.iter().map(|b| b.line.as_str()).collect::<Vec<_>>().join("; ")),
        });
    }
    Ok(Written { kept, has_depth })
}

/// A header stamp in seconds, split so that no nanosecond is lost to f64 rounding of the whole
/// (the clock of every file the ingest writes).
pub(crate) fn secs(ns: u64) -> f64 {
    (ns / 1_000_000_000) as f64 + (ns % 1_000_000_000) as f64 * 1e-9
}

/// Writes `poses.tum`, then `session.json` last.
pub(crate) fn write_session(plan: &Plan<'_>, w: &Written, summary: &IngestSummary, out: &Path) -> Result<()> {
    let frames = &plan.selection.frames;
    let poses: Vec<StampedPose> = w
        .kept
        .iter()
        .map(|&f| StampedPose { timestamp: secs(frames[f].stamp_ns), world_from_camera: frames[f].world_from_camera })
        .collect();
    ksi_core::pose::write_tum(&out.join(ksi_core::session::POSES_FILE), &poses).map_err(core("poses.tum".into()))?;
    let path = plan.rec.path();
    let name = plan
        .opts
        .name
        .clone()
        .unwrap_or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "recording".into()));
    let kind = match plan.rec.format() {
        RecordingFormat::Mcap => "mcap",
        RecordingFormat::Bag => "rosbag",
    };
    let source = SessionSource {
        kind: kind.into(),
        uri: Some(path.display().to_string()),
        generator: Some(concat!("ksi-record/", env!("CARGO_PKG_VERSION")).into()),
        seed: None,
        description: Some(format!("image {}, poses {}, extrinsic: {}", summary.image_topic, summary.pose_topic, summary.extrinsic_source)),
    };
    let mut meta = SessionMeta::new(name, plan.camera.clone(), source);
    meta.month = plan.opts.month.clone();
    let bt = summary.base_from_camera.translation.vector;
    let bq = summary.base_from_camera.rotation.quaternion();
    meta.base_from_camera = Some([bt.x, bt.y, bt.z, bq.i, bq.j, bq.k, bq.w]);
    meta.frames = w
        .kept
        .iter()
        .map(|&f| Frame { timestamp: secs(frames[f].stamp_ns), image: plan.image_rel(f), depth: w.has_depth[f].then(|| depth_rel(f)) })
        .collect();
    meta.extra = Some(serde_json::json!({
        "ingest": {
            "image_topic": summary.image_topic, "camera_info_topic": summary.camera_info_topic, "depth_topic": summary.depth_topic,
            "pose_topic": summary.pose_topic, "images_seen": summary.images_seen, "dropped_no_pose": summary.dropped_no_pose,
            "skipped_subsample": summary.skipped_subsample, "notes": summary.notes, "bad_frames": summary.bad_frames,
        }
    }));
    Session::create(out, meta).map_err(core("session.json".into()))?;
    Ok(())
}
