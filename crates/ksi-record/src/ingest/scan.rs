//! Pass 1 of the ingest: every message but the pixels.
//!
//! In: a [`Recording`] and the candidate topic names. Out: [`Pass1`] (image and depth stamps,
//! camera info, odometry, GPS fixes, tf) and, from it, the topics to use ([`Chosen`]). An image
//! message that does not even decode as a message (a truncated raw `Image`) is a damaged frame:
//! listed and skipped, or an error with [`BadFrame::Stop`].

use std::collections::{BTreeMap, HashMap};
use std::path::Path;

use ksi_core::Pose;

use super::recording::{RawMsg, Recording, decode};
use super::tf::TfTree;
use super::{
    BadFrame, DEPTH_CANDIDATES, GPS_CANDIDATES, IMAGE_CANDIDATES, INFO_CANDIDATES, ODOM_CANDIDATES, TopicOverrides, WHEEL_CANDIDATES,
};
use crate::error::{RecordError, Result};
use crate::ros;
use crate::session_writer::topics;

/// Candidate topic names per role.
pub(crate) struct Candidates<'a> {
    pub image: Vec<&'a str>,
    pub info: Vec<&'a str>,
    pub depth: Vec<&'a str>,
    pub odom: Vec<&'a str>,
    pub gps: Vec<&'a str>,
    pub wheel: Vec<&'a str>,
    pub tf: String,
    pub tf_static: String,
}

fn candidates<'a>(over: &'a Option<String>, defaults: &'a [&'a str]) -> Vec<&'a str> {
    match over {
        Some(t) => vec![t.as_str()],
        None => defaults.to_vec(),
    }
}

impl<'a> Candidates<'a> {
    /// The overrides, or the defaults (BLT names, then our simulator's).
    pub(crate) fn new(t: &'a TopicOverrides) -> Self {
        Self {
            image: candidates(&t.image, IMAGE_CANDIDATES),
            info: candidates(&t.camera_info, INFO_CANDIDATES),
            depth: match &t.depth {
                Some(s) if s.is_empty() => vec![],
                o => candidates(o, DEPTH_CANDIDATES),
            },
            odom: candidates(&t.odometry, ODOM_CANDIDATES),
            gps: candidates(&t.gps, GPS_CANDIDATES),
            wheel: match &t.wheel_odometry {
                Some(s) if s.is_empty() => vec![],
                o => candidates(o, WHEEL_CANDIDATES),
            },
            tf: t.tf.clone().unwrap_or_else(|| topics::TF.into()),
            tf_static: t.tf_static.clone().unwrap_or_else(|| topics::TF_STATIC.into()),
        }
    }
}

/// One colour message of pass 1.
pub(crate) struct ImageRef {
    pub stamp_ns: u64,
    pub jpeg: bool,
    /// Index of the message within its topic (pass 2 finds it by this).
    pub index: u64,
}

/// A damaged frame, for the summary.
pub(crate) struct BadLine {
    pub line: String,
    /// Found in pass 1 (the message itself did not decode), so it is not in `Pass1::images`.
    pub in_scan: bool,
}

/// What pass 1 collected, per topic.
#[derive(Default)]
pub(crate) struct Pass1 {
    pub images: HashMap<String, Vec<ImageRef>>,
    pub image_frame: HashMap<String, String>,
    pub depth: HashMap<String, Vec<u64>>,
    pub info: HashMap<String, ros::CameraInfo>,
    pub odom: HashMap<String, Vec<(u64, Pose, String)>>,
    pub gps: HashMap<String, Vec<GpsFix>>,
    pub tf: TfTree,
    pub tf_dynamic: TfTree,
    pub zero_stamps: usize,
    /// The datum on `/local_xy_origin` (swri_transform_util convention), the first valid one.
    pub local_xy_origin: Option<crate::geo::GeoOrigin>,
    /// Every topic with messages and its type.
    pub seen_topics: BTreeMap<String, String>,
}

/// One NavSatFix with a fix: header stamp, WGS84 position and the horizontal standard
/// deviation from its covariance (`None` when the covariance type is unknown).
#[derive(Clone, Copy)]
pub(crate) struct GpsFix {
    pub stamp_ns: u64,
    pub lat: f64,
    pub lon: f64,
    pub alt: f64,
    pub sigma_m: Option<f64>,
}

/// The topics an ingest uses.
#[derive(Clone)]
pub(crate) struct Chosen {
    pub image_topic: String,
    pub info_topic: String,
    pub depth_topic: Option<String>,
    pub notes: Vec<String>,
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

/// The line of a damaged frame: topic, message index, log time and reason.
pub(crate) fn bad_line(m: &RawMsg<'_>, reason: &str) -> String {
    format!("{} message {} (log time {} ns): {reason}", m.topic, m.index, m.log_time)
}

impl Pass1 {
    fn image(&mut self, rec: &Recording, m: &RawMsg<'_>, on_bad: BadFrame, bad: &mut Vec<BadLine>) -> Result<()> {
        let decoded = match m.type_name.as_str() {
            "sensor_msgs/CompressedImage" => {
                decode::<ros::CompressedImage>(rec.path(), m).map(|c| (c.header, c.data.starts_with(&[0xFF, 0xD8])))
            }
            _ => decode::<ros::Image>(rec.path(), m).map(|i| (i.header, false)),
        };
        let (h, jpeg) = match decoded {
            Ok(x) => x,
            Err(e @ (RecordError::Cdr { .. } | RecordError::Ros1 { .. })) => {
                if on_bad == BadFrame::Stop {
                    return Err(e);
                }
                bad.push(BadLine { line: bad_line(m, &format!("message does not decode: {e}")), in_scan: true });
                return Ok(());
            }
            Err(e) => return Err(e),
        };
        let stamp = stamp_or_log(&h, m.log_time, &mut self.zero_stamps);
        self.image_frame.entry(m.topic.into()).or_insert_with(|| h.frame_id.trim_start_matches('/').to_string());
        self.images.entry(m.topic.into()).or_default().push(ImageRef { stamp_ns: stamp, jpeg, index: m.index });
        Ok(())
    }

    fn odometry(&mut self, rec: &Recording, m: &RawMsg<'_>) -> Result<()> {
        let o: ros::Odometry = decode(rec.path(), m)?;
        let stamp = stamp_or_log(&o.header, m.log_time, &mut self.zero_stamps);
        let pose = o.pose.pose.to_isometry().ok_or_else(|| RecordError::Topic {
            path: rec.path().into(),
            topic: m.topic.into(),
            message: format!("message {} (log time {} ns): pose is not finite or its quaternion is not unit", m.index, m.log_time),
        })?;
        self.odom.entry(m.topic.into()).or_default().push((stamp, pose, o.child_frame_id.trim_start_matches('/').to_string()));
        Ok(())
    }

    fn gps_fix(&mut self, rec: &Recording, m: &RawMsg<'_>) -> Result<()> {
        let g: ros::NavSatFix = decode(rec.path(), m)?;
        let stamp = stamp_or_log(&g.header, m.log_time, &mut self.zero_stamps);
        if g.status.status >= ros::NavSatStatus::STATUS_FIX && g.latitude.is_finite() && g.longitude.is_finite() && g.altitude.is_finite() {
            let c = &g.position_covariance;
            let var = 0.5 * (c[0] + c[4]);
            let sigma_m =
                (g.position_covariance_type != ros::NavSatFix::COVARIANCE_TYPE_UNKNOWN && var.is_finite() && var > 0.0).then(|| var.sqrt());
            self.gps.entry(m.topic.into()).or_default().push(GpsFix {
                stamp_ns: stamp,
                lat: g.latitude,
                lon: g.longitude,
                alt: g.altitude,
                sigma_m,
            });
        }
        Ok(())
    }

    /// Picks the image, camera info and depth topics among the candidates that have messages.
    pub(crate) fn choose(&self, path: &Path, c: &Candidates<'_>, over: &TopicOverrides) -> Result<Chosen> {
        let ing_err = |message: String| RecordError::Ingest { path: path.into(), message };
        let pick = |c: &[&str], has: &dyn Fn(&str) -> bool| c.iter().find(|t| has(t)).map(|t| t.to_string());
        let image_topic = pick(&c.image, &|t| self.images.contains_key(t))
            .ok_or_else(|| ing_err(format!("no images on {}; {}", c.image.join(", "), self.available())))?;
        let info_topic = pick(&c.info, &|t| self.info.contains_key(t))
            .ok_or_else(|| ing_err(format!("no camera_info on {}; {}", c.info.join(", "), self.available())))?;
        let depth_topic = pick(&c.depth, &|t| self.depth.contains_key(t));
        let mut notes = Vec::new();
        if self.zero_stamps > 0 {
            notes.push(format!("{} messages had a zero header stamp; their log time was used", self.zero_stamps));
        }
        if over.depth.as_deref().is_some_and(|d| !d.is_empty()) && depth_topic.is_none() {
            return Err(ing_err(format!("no depth on {}; {}", c.depth.join(", "), self.available())));
        }
        Ok(Chosen { image_topic, info_topic, depth_topic, notes })
    }

    /// "topics with messages: ..." for error messages.
    pub(crate) fn available(&self) -> String {
        if self.seen_topics.is_empty() {
            "the file has no messages".to_string()
        } else {
            format!("topics with messages: {}", self.seen_topics.iter().map(|(t, ty)| format!("{t} ({ty})")).collect::<Vec<_>>().join(", "))
        }
    }
}

/// Pass 1 over `rec`: stamps, camera info, poses and tf of the candidate topics.
pub(crate) fn scan(rec: &Recording, c: &Candidates<'_>, on_bad: BadFrame, bad: &mut Vec<BadLine>) -> Result<Pass1> {
    let mut p = Pass1::default();
    rec.for_each(|m| {
        if !p.seen_topics.contains_key(m.topic) {
            p.seen_topics.insert(m.topic.to_string(), m.type_name.clone());
        }
        let topic = m.topic;
        if c.image.contains(&topic) {
            p.image(rec, &m, on_bad, bad)?;
        } else if c.depth.contains(&topic) {
            let h = match m.type_name.as_str() {
                "sensor_msgs/CompressedImage" => decode::<ros::CompressedImage>(rec.path(), &m)?.header,
                _ => decode::<ros::Image>(rec.path(), &m)?.header,
            };
            let stamp = stamp_or_log(&h, m.log_time, &mut p.zero_stamps);
            p.depth.entry(topic.into()).or_default().push(stamp);
        } else if c.info.contains(&topic) {
            if !p.info.contains_key(topic) {
                p.info.insert(topic.into(), decode(rec.path(), &m)?);
            }
        } else if c.odom.contains(&topic) || c.wheel.contains(&topic) {
            p.odometry(rec, &m)?;
        } else if c.gps.contains(&topic) {
            p.gps_fix(rec, &m)?;
        } else if topic == topics::LOCAL_XY_ORIGIN && m.type_name == "geometry_msgs/PoseStamped" {
            if p.local_xy_origin.is_none() {
                let o: ros::PoseStamped = decode(rec.path(), &m)?;
                let (lon, lat, alt) = (o.pose.position.x, o.pose.position.y, o.pose.position.z);
                if lat.abs() <= 90.0 && lon.abs() <= 180.0 && alt.is_finite() {
                    p.local_xy_origin = Some(crate::geo::GeoOrigin { lat_deg: lat, lon_deg: lon, alt_m: alt });
                }
            }
        } else if topic == c.tf_static {
            p.tf.add(&decode(rec.path(), &m)?, true);
        } else if topic == c.tf {
            p.tf_dynamic.add(&decode(rec.path(), &m)?, false);
        }
        Ok(())
    })?;
    Ok(p)
}
