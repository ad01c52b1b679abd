//! A robot's other sensors, beside the poses: GNSS fixes -> `gnss.csv`, wheel odometry ->
//! `odometry.tum`.
//!
//! In: pass 1 ([`Pass1`]: every NavSatFix with a fix, every odometry message), the trajectory
//! (which topic gave the poses, and the ENU origin when the fixes did) and the stamps of the kept
//! frames. Out: the two files in the staging folder, or a note saying why one was left out.
//!
//! `gnss.csv` holds each fix converted to the map frame (local ENU around the datum) with the
//! horizontal standard deviation from its covariance; a fix whose covariance type is unknown
//! gets [`UNKNOWN_SIGMA_M`]. Fixes keep their own stamps (dropouts stay gaps: the localiser falls
//! back to retrieval without a prior there). `odometry.tum` has one line per frame:
//! `odom_from_base` interpolated to the frame's stamp, times the camera mounting.

use std::path::Path;

use ksi_core::gnss::GnssFix;
use ksi_core::{Pose, StampedPose};

use super::IngestOptions;
use super::recording::Recording;
use super::scan::{Candidates, Pass1};
use super::select::Trajectory;
use super::write::secs;
use crate::error::{RecordError, Result};
use crate::geo::GeoOrigin;
use crate::session_writer::DATUM_METADATA;

/// Horizontal standard deviation (m) written for a fix whose covariance is unknown: what a
/// consumer receiver achieves in the open.
pub const UNKNOWN_SIGMA_M: f64 = 3.0;

/// What went into `gnss.csv`.
#[derive(Debug, Clone, PartialEq)]
pub struct GnssWritten {
    /// NavSatFix topic.
    pub topic: String,
    /// Fixes written.
    pub fixes: usize,
    /// The datum used.
    pub datum: GeoOrigin,
    /// Where it came from (`option`, `recording metadata`, the `/local_xy_origin` message,
    /// `first fix (the poses' origin)`).
    pub datum_source: String,
}

/// The datum from the recording's `ksi.datum` metadata record, if it has a valid one.
fn datum_from_metadata(path: &Path, rec: &Recording) -> Result<Option<GeoOrigin>> {
    let Some(m) = rec.metadata(DATUM_METADATA)? else { return Ok(None) };
    let field = |k: &str| -> Result<f64> {
        m.get(k).and_then(|v| v.trim().parse::<f64>().ok()).filter(|v| v.is_finite()).ok_or_else(|| RecordError::Field {
            what: format!("{}: metadata `{DATUM_METADATA}`", path.display()),
            field: k.into(),
            message: format!("missing or not a number ({:?})", m.get(k)),
        })
    };
    let g = GeoOrigin { lat_deg: field("lat_deg")?, lon_deg: field("lon_deg")?, alt_m: field("alt_m")? };
    if g.lat_deg.abs() > 90.0 || g.lon_deg.abs() > 180.0 {
        return Err(RecordError::Field {
            what: format!("{}: metadata `{DATUM_METADATA}`", path.display()),
            field: "lat_deg/lon_deg".into(),
            message: format!("{g:?} is not a WGS84 position"),
        });
    }
    Ok(Some(g))
}

/// Writes `gnss.csv` from the first GPS candidate topic with fixes; `None` (and a note) when there
/// is none or no datum puts them in the map frame.
#[allow(clippy::too_many_arguments)]
pub(crate) fn write_gnss(
    path: &Path,
    rec: &Recording,
    p: &Pass1,
    c: &Candidates<'_>,
    traj: &Trajectory,
    opts: &IngestOptions,
    out: &Path,
    notes: &mut Vec<String>,
) -> Result<Option<GnssWritten>> {
    let Some(topic) = c.gps.iter().find(|t| p.gps.get(**t).is_some_and(|f| !f.is_empty())) else {
        return Ok(None);
    };
    let (datum, datum_source) = if let Some(d) = opts.datum {
        (d, "option".to_string())
    } else if let Some(d) = datum_from_metadata(path, rec)? {
        (d, format!("recording metadata `{DATUM_METADATA}`"))
    } else if let Some(d) = p.local_xy_origin {
        (d, format!("`{}` message", crate::session_writer::topics::LOCAL_XY_ORIGIN))
    } else if let Some(d) = traj.gps_origin {
        (d, "first fix (the poses' origin)".to_string())
    } else {
        notes.push(format!(
            "{topic}: fixes not written to gnss.csv: the poses come from {} and no datum puts the fixes in its frame (give --datum lat,lon,alt)",
            traj.pose_topic
        ));
        return Ok(None);
    };
    let mut fixes: Vec<GnssFix> = Vec::new();
    let mut unknown = 0usize;
    let mut sorted = p.gps[*topic].clone();
    sorted.sort_by_key(|f| f.stamp_ns);
    for f in &sorted {
        let t = secs(f.stamp_ns);
        if fixes.last().is_some_and(|l| l.timestamp >= t) {
            continue; // a repeated stamp: keep the first
        }
        let e = datum.geodetic_to_enu(f.lat, f.lon, f.alt);
        let sigma_m = f.sigma_m.unwrap_or_else(|| {
            unknown += 1;
            UNKNOWN_SIGMA_M
        });
        fixes.push(GnssFix { timestamp: t, xyz: [e.x, e.y, e.z], sigma_m });
    }
    if unknown > 0 {
        notes.push(format!("{topic}: {unknown} fixes without a known covariance: sigma {UNKNOWN_SIGMA_M} m written"));
    }
    let file = out.join(ksi_core::session::GNSS_FILE);
    ksi_core::gnss::write_gnss(&file, &fixes).map_err(|e| RecordError::Ingest { path: file.clone(), message: e.to_string() })?;
    Ok(Some(GnssWritten { topic: topic.to_string(), fixes: fixes.len(), datum, datum_source }))
}

/// Writes `odometry.tum` from the first wheel odometry topic with messages that is not the pose
/// topic; `None` (and a note) when there is none or it does not cover every frame.
#[allow(clippy::too_many_arguments)]
pub(crate) fn write_wheel_odometry(
    p: &Pass1,
    c: &Candidates<'_>,
    traj: &Trajectory,
    base_from_camera: &Pose,
    frames_ns: &[u64],
    opts: &IngestOptions,
    out: &Path,
    notes: &mut Vec<String>,
) -> Result<Option<String>> {
    let Some(topic) = c.wheel.iter().find(|t| **t != traj.topic && p.odom.get(**t).is_some_and(|o| !o.is_empty())) else {
        return Ok(None);
    };
    let mut odo: Vec<StampedPose> =
        p.odom[*topic].iter().map(|(s, pose, _)| StampedPose { timestamp: traj.rel(*s), world_from_camera: *pose }).collect();
    odo.sort_by(|a, b| a.timestamp.total_cmp(&b.timestamp));
    let mut lines = Vec::with_capacity(frames_ns.len());
    for &ns in frames_ns {
        let Some(ob) = ksi_core::pose::interpolate(&odo, traj.rel(ns), opts.pose_tolerance_s, opts.max_pose_gap_s) else {
            notes.push(format!(
                "{topic}: no wheel odometry within {} s of the frame at {:.3} s: odometry.tum not written",
                opts.pose_tolerance_s,
                secs(ns)
            ));
            return Ok(None);
        };
        lines.push(StampedPose { timestamp: secs(ns), world_from_camera: ob * base_from_camera });
    }
    let file = out.join(ksi_core::session::ODOMETRY_FILE);
    ksi_core::pose::write_tum(&file, &lines).map_err(|e| RecordError::Ingest { path: file.clone(), message: e.to_string() })?;
    Ok(Some(topic.to_string()))
}
