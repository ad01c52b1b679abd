//! `info()` (what a map holds) and `check()` (is it sound).

use std::collections::BTreeMap;

use ksi_core::Class;

use crate::db::MapDb;
use crate::error::{MapError, Result};
use crate::types::{KEYPOINT_BYTES, MapMeta};

/// Summary of a map.
#[derive(Debug, Clone, PartialEq)]
pub struct MapInfo {
    /// The file.
    pub path: std::path::PathBuf,
    /// Bytes of the file plus its WAL, if any.
    pub file_size: u64,
    /// Metadata.
    pub meta: MapMeta,
    /// Number of cameras.
    pub cameras: u64,
    /// Number of images.
    pub images: u64,
    /// Images with KSI-enriched descriptors.
    pub enriched_images: u64,
    /// Keypoints over all images.
    pub keypoints: u64,
    /// 3D points.
    pub points: u64,
    /// Observations (sum of track lengths).
    pub observations: u64,
    /// Per class: (points on that class, distinct instance track ids among them).
    pub per_class: BTreeMap<Class, (u64, u64)>,
}

impl std::fmt::Display for MapInfo {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let mb = self.file_size as f64 / (1024.0 * 1024.0);
        writeln!(f, "map            {} ({mb:.1} MiB)", self.path.display())?;
        writeln!(f, "features       {} (dim {})", self.meta.feature_type, self.meta.descriptor_dim)?;
        writeln!(f, "encoder        {}", if self.meta.encoder.is_empty() { "-" } else { &self.meta.encoder })?;
        writeln!(f, "ksi params     {}", self.meta.ksi_params)?;
        writeln!(f, "built by       {} from {}", self.meta.tool_version, self.meta.source_session)?;
        writeln!(f, "cameras        {}", self.cameras)?;
        writeln!(f, "images         {} ({} with KSI descriptors)", self.images, self.enriched_images)?;
        let per_img = if self.images > 0 { self.keypoints as f64 / self.images as f64 } else { 0.0 };
        writeln!(f, "keypoints      {} ({per_img:.0} per image)", self.keypoints)?;
        let track = if self.points > 0 { self.observations as f64 / self.points as f64 } else { 0.0 };
        writeln!(f, "points         {}", self.points)?;
        write!(f, "observations   {} (mean track length {track:.2})", self.observations)?;
        for (c, (points, instances)) in &self.per_class {
            write!(f, "\n  {:<12} {points} points on {instances} instances", c.name())?;
        }
        Ok(())
    }
}

/// What `check()` found; empty lists mean a sound map.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CheckReport {
    /// Lines of `PRAGMA integrity_check` other than `ok`.
    pub integrity: Vec<String>,
    /// Rows of `PRAGMA foreign_key_check`, as text.
    pub foreign_keys: Vec<String>,
    /// Consistency problems (counts disagree, out-of-range keypoint indices, ...).
    pub problems: Vec<String>,
}

impl CheckReport {
    /// Whether nothing was found.
    pub fn is_ok(&self) -> bool {
        self.integrity.is_empty() && self.foreign_keys.is_empty() && self.problems.is_empty()
    }
    /// Every finding, one per line.
    pub fn findings(&self) -> impl Iterator<Item = &String> {
        self.integrity.iter().chain(&self.foreign_keys).chain(&self.problems)
    }
}

impl std::fmt::Display for CheckReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.is_ok() {
            return write!(f, "ok");
        }
        let n = self.integrity.len() + self.foreign_keys.len() + self.problems.len();
        write!(f, "{n} problem(s):")?;
        for l in self.findings() {
            write!(f, "\n  {l}")?;
        }
        Ok(())
    }
}

/// At most this many findings per query are listed.
const MAX_LISTED: usize = 100;

impl MapDb {
    fn strings(&self, what: &str, sql: &str) -> Result<Vec<String>> {
        let mut st = self.conn().prepare(sql).map_err(|e| MapError::sqlite(self.path(), what.to_string(), e))?;
        let mut rows = st.query([]).map_err(|e| MapError::sqlite(self.path(), what.to_string(), e))?;
        let mut out = Vec::new();
        while let Some(r) = rows.next().map_err(|e| MapError::sqlite(self.path(), what.to_string(), e))? {
            let n = r.as_ref().column_count();
            let cols: Vec<String> = (0..n)
                .map(|i| match r.get_ref(i) {
                    Ok(rusqlite::types::ValueRef::Null) => "NULL".to_string(),
                    Ok(rusqlite::types::ValueRef::Integer(v)) => v.to_string(),
                    Ok(rusqlite::types::ValueRef::Real(v)) => v.to_string(),
                    Ok(rusqlite::types::ValueRef::Text(t)) => String::from_utf8_lossy(t).into_owned(),
                    Ok(rusqlite::types::ValueRef::Blob(b)) => format!("<{} bytes>", b.len()),
                    Err(e) => format!("<{e}>"),
                })
                .collect();
            out.push(cols.join(" "));
            if out.len() >= MAX_LISTED {
                break;
            }
        }
        Ok(out)
    }

    fn count(&self, sql: &str) -> Result<u64> {
        self.conn().query_row(sql, [], |r| r.get::<_, i64>(0)).map(|v| v as u64).map_err(|e| MapError::sqlite(self.path(), "count", e))
    }

    /// Counts and metadata.
    pub fn info(&self) -> Result<MapInfo> {
        let size = |p: &std::path::Path| std::fs::metadata(p).map(|m| m.len()).unwrap_or(0);
        let mut wal = self.path().as_os_str().to_owned();
        wal.push("-wal");
        let mut per_class = BTreeMap::new();
        for row in self.strings(
            "points per class",
            "SELECT class, count(*), count(DISTINCT instance_track) FROM points3d WHERE class IS NOT NULL GROUP BY class",
        )? {
            let f: Vec<&str> = row.split(' ').collect();
            if let (Some(c), Some(p), Some(i)) = (f.first().and_then(|c| Class::from_name(c)), f.get(1), f.get(2)) {
                per_class.insert(c, (p.parse().unwrap_or(0), i.parse().unwrap_or(0)));
            }
        }
        Ok(MapInfo {
            path: self.path().to_path_buf(),
            file_size: size(self.path()) + size(std::path::Path::new(&wal)),
            meta: self.meta().clone(),
            cameras: self.count("SELECT count(*) FROM cameras")?,
            images: self.count("SELECT count(*) FROM images")?,
            enriched_images: self.count("SELECT count(*) FROM descriptors WHERE kind = 'enriched'")?,
            keypoints: self.count("SELECT coalesce(sum(count), 0) FROM keypoints")?,
            points: self.count("SELECT count(*) FROM points3d")?,
            observations: self.count("SELECT count(*) FROM observations")?,
            per_class,
        })
    }

    /// Runs `PRAGMA integrity_check`, `PRAGMA foreign_key_check` and the map's own consistency
    /// checks. `Err` only if the checks cannot run; findings go in the report.
    pub fn check(&self) -> Result<CheckReport> {
        let mut report = CheckReport {
            integrity: self.strings("integrity_check", "PRAGMA integrity_check")?.into_iter().filter(|l| l != "ok").collect(),
            ..Default::default()
        };
        report.foreign_keys = self
            .strings("foreign_key_check", "PRAGMA foreign_key_check")?
            .into_iter()
            .map(|l| {
                let f: Vec<&str> = l.split(' ').collect();
                format!(
                    "foreign key: table {} row {} references a missing row of {}",
                    f.first().unwrap_or(&"?"),
                    f.get(1).unwrap_or(&"?"),
                    f.get(2).unwrap_or(&"?")
                )
            })
            .collect();
        let dim = self.meta().descriptor_dim;
        let queries: Vec<(String, String)> = vec![
            (
                "image without keypoints".into(),
                "SELECT i.id, i.name FROM images i LEFT JOIN keypoints k ON k.image_id = i.id WHERE k.image_id IS NULL".into(),
            ),
            (
                "image without plain descriptors".into(),
                "SELECT i.id, i.name FROM images i LEFT JOIN descriptors d ON d.image_id = i.id AND d.kind = 'plain' WHERE d.image_id IS NULL".into(),
            ),
            (
                "keypoint blob size disagrees with its count (image, count, bytes)".into(),
                format!("SELECT image_id, count, length(data) FROM keypoints WHERE length(data) <> count * {KEYPOINT_BYTES}"),
            ),
            (
                "descriptor count disagrees with keypoint count (image, kind, descriptors, keypoints)".into(),
                "SELECT d.image_id, d.kind, d.count, k.count FROM descriptors d JOIN keypoints k ON k.image_id = d.image_id WHERE d.count <> k.count".into(),
            ),
            (
                "descriptor blob size disagrees with count x dim (image, kind, bytes)".into(),
                "SELECT image_id, kind, length(data) FROM descriptors WHERE length(data) <> count * dim * (CASE dtype WHEN 'f32' THEN 4 ELSE 1 END)".into(),
            ),
            (
                format!("descriptor dim disagrees with the map's descriptor_dim {dim} (image, kind, dim)"),
                format!("SELECT image_id, kind, dim FROM descriptors WHERE dim <> {dim}"),
            ),
            (
                "observation of a keypoint index out of range (point, image, keypoint, keypoints in image)".into(),
                "SELECT o.point_id, o.image_id, o.keypoint, coalesce(k.count, 0) FROM observations o LEFT JOIN keypoints k ON k.image_id = o.image_id \
                 WHERE k.image_id IS NULL OR o.keypoint < 0 OR o.keypoint >= k.count"
                    .into(),
            ),
            (
                "track_length disagrees with the observations (point, track_length, observations)".into(),
                "SELECT p.id, p.track_length, (SELECT count(*) FROM observations o WHERE o.point_id = p.id) AS n FROM points3d p WHERE p.track_length <> n".into(),
            ),
            (
                "image rotation quaternion is not unit (image, norm^2)".into(),
                "SELECT id, qw*qw + qx*qx + qy*qy + qz*qz AS n FROM images WHERE abs(n - 1.0) > 1e-6".into(),
            ),
        ];
        for (label, sql) in queries {
            for row in self.strings(&label, &sql)? {
                report.problems.push(format!("{label}: {row}"));
            }
        }
        Ok(report)
    }
}
