//! Opening, writing and reading a map database.

use std::collections::{BTreeMap, HashMap};
use std::io::Read;
use std::path::{Path, PathBuf};

use ksi_core::camera::{CameraModel, Distortion};
use ksi_core::{Camera, Class, Pose};
use nalgebra::{Point3, Quaternion, Translation3, UnitQuaternion};
use rusqlite::{Connection, OpenFlags, OptionalExtension, params};

use crate::error::{MapError, Result};
use crate::types::*;

/// Schema version this crate reads and writes (`PRAGMA user_version`).
pub const SCHEMA_VERSION: i64 = 4;
/// `PRAGMA application_id` of a KSI map: "KSIM".
pub const APPLICATION_ID: i64 = 0x4B53_494D;
/// The schema, as in `schemas/map.sql`.
pub const SCHEMA_SQL: &str = include_str!("../../../schemas/map.sql");

/// id, model, width, height, fx, fy, cx, cy, distortion JSON.
type CameraRow = (i64, String, u32, u32, f64, f64, f64, f64, String);
/// id, x, y, z, r, g, b, error, class, instance track.
type PointRow = (i64, f64, f64, f64, u8, u8, u8, f64, Option<String>, Option<i64>);

const SQLITE_MAGIC: &[u8; 16] = b"SQLite format 3\0";

/// An open map database.
///
/// Journal mode is WAL and `synchronous = NORMAL`: in WAL mode NORMAL cannot corrupt the file on
/// a crash or power loss (the WAL is checksummed and replayed or discarded on open); a process
/// crash loses nothing that was committed, and a power loss may lose only the last transactions
/// before the next checkpoint. For a map build that is harmless, since `--resume` re-does images
/// that are missing, and it spares an fsync per image commit. Foreign keys are enforced.
pub struct MapDb {
    pub(crate) conn: Connection,
    pub(crate) path: PathBuf,
    meta: MapMeta,
}

impl std::fmt::Debug for MapDb {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MapDb").field("path", &self.path).field("meta", &self.meta).finish()
    }
}

fn meta_pairs(meta: &MapMeta) -> Vec<(&'static str, String)> {
    let created = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0);
    vec![
        ("schema_version", SCHEMA_VERSION.to_string()),
        ("feature_type", meta.feature_type.clone()),
        ("descriptor_dim", meta.descriptor_dim.to_string()),
        ("ksi_params", meta.ksi_params.to_string()),
        ("encoder", meta.encoder.clone()),
        ("tool_version", meta.tool_version.clone()),
        ("source_session", meta.source_session.clone()),
        ("created_unix", created.to_string()),
    ]
}

impl MapDb {
    /// Creates a new, empty map at `path`. Fails if the file already exists.
    pub fn create(path: impl AsRef<Path>, meta: &MapMeta) -> Result<Self> {
        let path = path.as_ref().to_path_buf();
        if path.exists() {
            return Err(MapError::invalid(&path, "already exists; remove it or open it to resume"));
        }
        if meta.descriptor_dim == 0 {
            return Err(MapError::invalid(&path, "descriptor_dim must be > 0"));
        }
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| MapError::Io { path: dir.to_path_buf(), source: e })?;
        }
        // The schema and metadata are written to a temporary file beside the map, which gets the
        // map's name only once they are committed: a build killed while creating its map leaves
        // either no map or a complete empty one that `--resume` opens (never an empty file).
        let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        let tmp = path.with_file_name(format!(".{name}.creating"));
        let remove_tmp = || {
            for suffix in ["", "-wal", "-shm", "-journal"] {
                let _ = std::fs::remove_file(format!("{}{suffix}", tmp.display()));
            }
        };
        remove_tmp();
        {
            let flags = OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_CREATE | OpenFlags::SQLITE_OPEN_NO_MUTEX;
            let mut conn = Connection::open_with_flags(&tmp, flags).map_err(|e| MapError::sqlite(&path, "create", e))?;
            configure(&conn, &path)?;
            let tx = conn.transaction().map_err(|e| MapError::sqlite(&path, "begin", e))?;
            tx.execute_batch(SCHEMA_SQL).map_err(|e| MapError::sqlite(&path, "create the schema", e))?;
            {
                let mut st =
                    tx.prepare("INSERT INTO metadata(key, value) VALUES (?1, ?2)").map_err(|e| MapError::sqlite(&path, "metadata", e))?;
                for (k, v) in meta_pairs(meta) {
                    st.execute(params![k, v]).map_err(|e| MapError::sqlite(&path, "write metadata", e))?;
                }
            }
            tx.commit().map_err(|e| MapError::sqlite(&path, "commit the schema", e))?;
            // Closing the only connection checkpoints the WAL into the file and removes it.
            conn.close().map_err(|(_, e)| MapError::sqlite(&path, "close the new map", e))?;
        }
        let io = |e| MapError::Io { path: path.clone(), source: e };
        std::fs::File::open(&tmp).and_then(|f| f.sync_all()).map_err(io)?;
        // A hard link never replaces a map another process created meanwhile; rename where the
        // file system has no hard links.
        match std::fs::hard_link(&tmp, &path) {
            Ok(()) => std::fs::remove_file(&tmp).map_err(io)?,
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                remove_tmp();
                return Err(MapError::invalid(&path, "already exists; remove it or open it to resume"));
            }
            Err(_) => std::fs::rename(&tmp, &path).map_err(io)?,
        }
        if let Some(dir) = path.parent().filter(|p| !p.as_os_str().is_empty()) {
            let _ = std::fs::File::open(dir).and_then(|d| d.sync_all());
        }
        let conn = Connection::open_with_flags(&path, OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX)
            .map_err(|e| MapError::sqlite(&path, "open the new map", e))?;
        configure(&conn, &path)?;
        Ok(Self { conn, path, meta: meta.clone() })
    }

    /// Opens an existing map for reading and writing (e.g. to resume a build).
    pub fn open(path: impl AsRef<Path>) -> Result<Self> {
        Self::open_with(path.as_ref(), false)
    }

    /// Opens an existing map read-only (the localiser).
    pub fn open_read_only(path: impl AsRef<Path>) -> Result<Self> {
        Self::open_with(path.as_ref(), true)
    }

    fn open_with(path: &Path, read_only: bool) -> Result<Self> {
        let path = path.to_path_buf();
        // Look at the header ourselves first: SQLite's own message for a non-database
        // ("file is not a database") does not say what the file is.
        let mut f = std::fs::File::open(&path).map_err(|e| MapError::Io { path: path.clone(), source: e })?;
        let mut head = [0u8; 16];
        let mut n = 0;
        while n < 16 {
            match f.read(&mut head[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) => return Err(MapError::Io { path: path.clone(), source: e }),
            }
        }
        drop(f);
        if n == 0 {
            return Err(MapError::NotAMap { path, reason: "the file is empty".into() });
        }
        if n < 16 || &head != SQLITE_MAGIC {
            return Err(MapError::NotAMap { path, reason: "not a SQLite database (no `SQLite format 3` header)".into() });
        }
        let flags = if read_only {
            OpenFlags::SQLITE_OPEN_READ_ONLY | OpenFlags::SQLITE_OPEN_NO_MUTEX
        } else {
            OpenFlags::SQLITE_OPEN_READ_WRITE | OpenFlags::SQLITE_OPEN_NO_MUTEX
        };
        let conn = Connection::open_with_flags(&path, flags).map_err(|e| MapError::sqlite(&path, "open", e))?;
        let pragma = |name: &str| -> Result<i64> {
            conn.query_row(&format!("PRAGMA {name}"), [], |r| r.get(0))
                .map_err(|e| MapError::sqlite(&path, format!("read PRAGMA {name}"), e))
        };
        let app = pragma("application_id")?;
        let version = pragma("user_version")?;
        if app != APPLICATION_ID {
            let has_meta: bool = conn
                .query_row("SELECT count(*) FROM sqlite_master WHERE type = 'table' AND name = 'metadata'", [], |r| r.get::<_, i64>(0))
                .map_err(|e| MapError::sqlite(&path, "read the schema", e))?
                > 0;
            let reason = if has_meta {
                format!("a SQLite database with a `metadata` table but application_id {app:#x}, not {APPLICATION_ID:#x} (KSIM)")
            } else {
                format!("a SQLite database without the map schema (application_id {app:#x}, user_version {version})")
            };
            return Err(MapError::NotAMap { path, reason });
        }
        if version != SCHEMA_VERSION {
            return Err(MapError::Version { path, found: version, expected: SCHEMA_VERSION });
        }
        if !read_only {
            configure(&conn, &path)?;
        } else {
            conn.execute_batch("PRAGMA foreign_keys = ON; PRAGMA busy_timeout = 5000;")
                .map_err(|e| MapError::sqlite(&path, "configure", e))?;
        }
        let meta = read_meta(&conn, &path)?;
        Ok(Self { conn, path, meta })
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The metadata the map was created with.
    pub fn meta(&self) -> &MapMeta {
        &self.meta
    }

    /// Checkpoints the WAL into the main file (so `map.db` alone is the whole map) and closes.
    pub fn close(self) -> Result<()> {
        let path = self.path.clone();
        // Read-only handles cannot checkpoint; that is fine.
        let _ = self.conn.query_row("PRAGMA wal_checkpoint(TRUNCATE)", [], |_| Ok(()));
        self.conn.close().map_err(|(_, e)| MapError::sqlite(&path, "close", e))
    }

    pub(crate) fn err(&self, what: &str) -> impl Fn(rusqlite::Error) -> MapError + '_ {
        let what = what.to_string();
        move |e| MapError::sqlite(&self.path, what.clone(), e)
    }

    // ---------------------------------------------------------------- writes

    /// Adds a camera and returns its id.
    pub fn add_camera(&self, camera: &Camera) -> Result<CameraId> {
        let model = match camera.model {
            CameraModel::Pinhole => "pinhole",
        };
        let dist =
            serde_json::to_string(&camera.distortion).map_err(|e| MapError::invalid(&self.path, format!("camera distortion: {e}")))?;
        self.conn
            .execute(
                "INSERT INTO cameras(model, width, height, fx, fy, cx, cy, distortion) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8)",
                params![model, camera.width, camera.height, camera.fx, camera.fy, camera.cx, camera.cy, dist],
            )
            .map_err(self.err("add a camera"))?;
        Ok(CameraId(self.conn.last_insert_rowid()))
    }

    /// Adds one image with its keypoints and descriptors in ONE transaction: after a crash the
    /// image is either absent or complete. `enriched`, if given, must have the same rows as
    /// `plain`. Fails if an image with the same name is already in the map.
    pub fn add_image(
        &mut self,
        image: &ImageRecord,
        keypoints: &[Keypoint],
        plain: &Descriptors,
        enriched: Option<&Descriptors>,
    ) -> Result<ImageId> {
        self.add_image_with_info(image, keypoints, plain, enriched, None)
    }

    /// [`add_image`](Self::add_image) with the labels and colours of the keypoints (the
    /// extract stage's output), in the same transaction.
    pub fn add_image_with_info(
        &mut self,
        image: &ImageRecord,
        keypoints: &[Keypoint],
        plain: &Descriptors,
        enriched: Option<&Descriptors>,
        info: Option<&[crate::KeypointInfo]>,
    ) -> Result<ImageId> {
        let name = &image.name;
        let n = keypoints.len();
        if let Some(i) = info.filter(|i| i.len() != n) {
            return Err(MapError::invalid(&self.path, format!("image `{name}`: {} keypoint labels for {n} keypoints", i.len())));
        }
        for (kind, d) in std::iter::once(("plain", plain)).chain(enriched.map(|e| ("enriched", e))) {
            if d.dim() != self.meta.descriptor_dim {
                return Err(MapError::invalid(
                    &self.path,
                    format!(
                        "image `{name}`: {kind} descriptors have dim {} but the map's descriptor_dim is {}",
                        d.dim(),
                        self.meta.descriptor_dim
                    ),
                ));
            }
            if d.rows() != n {
                return Err(MapError::invalid(
                    &self.path,
                    format!("image `{name}`: {} {kind} descriptor elements of dim {} for {n} keypoints", d.len_elements(), d.dim()),
                ));
            }
        }
        let q = image.world_from_camera.rotation.quaternion();
        let t = image.world_from_camera.translation.vector;
        if ![q.w, q.i, q.j, q.k, t.x, t.y, t.z, image.stamp].iter().all(|v| v.is_finite()) {
            return Err(MapError::invalid(&self.path, format!("image `{name}`: pose or stamp is not finite")));
        }
        let kp_blob = encode_keypoints(keypoints);
        let path = self.path.clone();
        let e = |what: &str| {
            let what = format!("image `{name}`: {what}");
            let path = path.clone();
            move |err| MapError::sqlite(&path, what.clone(), err)
        };
        let tx = self.conn.transaction().map_err(e("begin"))?;
        let exists: Option<i64> =
            tx.query_row("SELECT id FROM images WHERE name = ?1", [name], |r| r.get(0)).optional().map_err(e("look up"))?;
        if let Some(id) = exists {
            return Err(MapError::invalid(&self.path, format!("image `{name}` is already in the map (id {id})")));
        }
        tx.execute(
            "INSERT INTO images(name, stamp, camera_id, qw, qx, qy, qz, tx, ty, tz) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)",
            params![name, image.stamp, image.camera.0, q.w, q.i, q.j, q.k, t.x, t.y, t.z],
        )
        .map_err(|err| match &err {
            rusqlite::Error::SqliteFailure(f, _) if f.extended_code == rusqlite::ffi::SQLITE_CONSTRAINT_FOREIGNKEY => {
                MapError::invalid(&self.path, format!("image `{name}`: camera {} is not in the map", image.camera))
            }
            _ => MapError::sqlite(&self.path, format!("image `{name}`: insert"), err),
        })?;
        let id = tx.last_insert_rowid();
        tx.execute("INSERT INTO keypoints(image_id, count, data) VALUES (?1, ?2, ?3)", params![id, n as i64, kp_blob])
            .map_err(e("keypoints"))?;
        {
            let mut st = tx
                .prepare_cached("INSERT INTO descriptors(image_id, kind, count, dim, dtype, data) VALUES (?1, ?2, ?3, ?4, ?5, ?6)")
                .map_err(e("descriptors"))?;
            for (kind, d) in std::iter::once(("plain", plain)).chain(enriched.map(|e| ("enriched", e))) {
                st.execute(params![id, kind, n as i64, d.dim() as i64, d.dtype().name(), d.to_le_bytes()]).map_err(e("descriptors"))?;
            }
        }
        if let Some(info) = info {
            tx.execute(
                "INSERT INTO keypoint_info(image_id, count, data) VALUES (?1, ?2, ?3)",
                params![id, n as i64, crate::stages::encode_info(info)],
            )
            .map_err(e("keypoint labels"))?;
        }
        tx.commit().map_err(e("commit"))?;
        Ok(ImageId(id))
    }

    /// Whether an image of this name is committed (with its keypoints and descriptors): a
    /// resumed build skips it.
    pub fn has_image(&self, name: &str) -> Result<bool> {
        Ok(self.image_id(name)?.is_some())
    }

    /// The id of the image of this name.
    pub fn image_id(&self, name: &str) -> Result<Option<ImageId>> {
        self.conn
            .prepare_cached("SELECT id FROM images WHERE name = ?1")
            .and_then(|mut st| st.query_row([name], |r| r.get(0)).optional())
            .map(|o| o.map(ImageId))
            .map_err(self.err("look up an image"))
    }

    /// Adds points with their tracks in ONE transaction and returns their ids (in order).
    /// Every observation must name a stored image and a keypoint index below its keypoint count;
    /// a keypoint may observe only one point.
    pub fn add_points(&mut self, points: &[Point3dRecord]) -> Result<Vec<PointId>> {
        let counts: HashMap<i64, i64> = {
            let mut st = self.conn.prepare("SELECT image_id, count FROM keypoints").map_err(self.err("keypoint counts"))?;
            st.query_map([], |r| Ok((r.get(0)?, r.get(1)?))).and_then(|rows| rows.collect()).map_err(self.err("keypoint counts"))?
        };
        for (k, p) in points.iter().enumerate() {
            if ![p.xyz.x, p.xyz.y, p.xyz.z, p.error].iter().all(|v| v.is_finite()) {
                return Err(MapError::invalid(&self.path, format!("point {k}: position or error is not finite")));
            }
            for o in &p.observations {
                match counts.get(&o.image.0) {
                    None => {
                        return Err(MapError::invalid(
                            &self.path,
                            format!("point {k}: observation in image {} which is not in the map", o.image),
                        ));
                    }
                    Some(&c) if o.keypoint as i64 >= c => {
                        return Err(MapError::invalid(
                            &self.path,
                            format!("point {k}: keypoint index {} in image {} but the image has {c} keypoints", o.keypoint, o.image),
                        ));
                    }
                    _ => {}
                }
            }
        }
        let path = self.path.clone();
        let tx = self.conn.transaction().map_err(|e| MapError::sqlite(&path, "begin", e))?;
        let mut ids = Vec::with_capacity(points.len());
        {
            let mut pst = tx
                .prepare("INSERT INTO points3d(x, y, z, r, g, b, error, track_length, class, instance_track) VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10)")
                .map_err(|e| MapError::sqlite(&path, "points", e))?;
            let mut ost = tx
                .prepare("INSERT INTO observations(image_id, keypoint, point_id) VALUES (?1, ?2, ?3)")
                .map_err(|e| MapError::sqlite(&path, "observations", e))?;
            for (k, p) in points.iter().enumerate() {
                pst.execute(params![
                    p.xyz.x,
                    p.xyz.y,
                    p.xyz.z,
                    p.rgb[0],
                    p.rgb[1],
                    p.rgb[2],
                    p.error,
                    p.observations.len() as i64,
                    p.class.map(|c| c.name()),
                    p.track_id.map(|t| t as i64)
                ])
                .map_err(|e| MapError::sqlite(&path, format!("point {k}"), e))?;
                let id = tx.last_insert_rowid();
                for o in &p.observations {
                    ost.execute(params![o.image.0, o.keypoint, id]).map_err(|e| match &e {
                        rusqlite::Error::SqliteFailure(f, _) if f.code == rusqlite::ErrorCode::ConstraintViolation => MapError::invalid(
                            &path,
                            format!("point {k}: keypoint {} of image {} already observes another point", o.keypoint, o.image),
                        ),
                        _ => MapError::sqlite(&path, format!("point {k}: observation"), e),
                    })?;
                }
                ids.push(PointId(id));
            }
        }
        tx.commit().map_err(|e| MapError::sqlite(&path, "commit points", e))?;
        Ok(ids)
    }

    /// Removes every 3D point and observation (to re-triangulate), in one transaction.
    pub fn clear_points(&mut self) -> Result<()> {
        self.conn.execute_batch("BEGIN; DELETE FROM observations; DELETE FROM points3d; COMMIT;").map_err(self.err("clear points"))
    }

    // ---------------------------------------------------------------- reads

    /// All cameras, by id.
    pub fn cameras(&self) -> Result<Vec<(CameraId, Camera)>> {
        let mut st = self
            .conn
            .prepare("SELECT id, model, width, height, fx, fy, cx, cy, distortion FROM cameras ORDER BY id")
            .map_err(self.err("cameras"))?;
        let rows: Vec<CameraRow> = st
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?, r.get(5)?, r.get(6)?, r.get(7)?, r.get(8)?)))
            .and_then(|rows| rows.collect())
            .map_err(self.err("cameras"))?;
        rows.into_iter()
            .map(|(id, model, width, height, fx, fy, cx, cy, dist)| {
                if model != "pinhole" {
                    return Err(MapError::corrupt(&self.path, format!("camera {id}: unknown model `{model}`")));
                }
                let distortion: Distortion =
                    serde_json::from_str(&dist).map_err(|e| MapError::corrupt(&self.path, format!("camera {id}: distortion JSON: {e}")))?;
                Ok((CameraId(id), Camera { model: CameraModel::Pinhole, width, height, fx, fy, cx, cy, distortion }))
            })
            .collect()
    }

    /// One camera.
    pub fn camera(&self, id: CameraId) -> Result<Camera> {
        self.cameras()?
            .into_iter()
            .find(|(c, _)| *c == id)
            .map(|(_, c)| c)
            .ok_or_else(|| MapError::invalid(&self.path, format!("no camera {id}")))
    }

    const IMAGE_COLS: &'static str = "i.id, i.name, i.stamp, i.camera_id, i.qw, i.qx, i.qy, i.qz, i.tx, i.ty, i.tz, coalesce(k.count, 0)";

    fn image_from_row(&self, r: &rusqlite::Row<'_>) -> rusqlite::Result<Result<StoredImage>> {
        let id: i64 = r.get(0)?;
        let name: String = r.get(1)?;
        let v: Vec<f64> = (4..11).map(|i| r.get(i)).collect::<rusqlite::Result<_>>()?;
        let q = Quaternion::new(v[0], v[1], v[2], v[3]);
        if (q.norm() - 1.0).abs() > 1e-6 {
            return Ok(Err(MapError::corrupt(&self.path, format!("image `{name}`: rotation quaternion has norm {}", q.norm()))));
        }
        let pose = Pose::from_parts(Translation3::new(v[4], v[5], v[6]), UnitQuaternion::new_unchecked(q));
        let count: i64 = r.get(11)?;
        Ok(Ok(StoredImage {
            id: ImageId(id),
            record: ImageRecord { name, stamp: r.get(2)?, camera: CameraId(r.get(3)?), world_from_camera: pose },
            num_keypoints: count as usize,
        }))
    }

    /// All images, by id.
    pub fn images(&self) -> Result<Vec<StoredImage>> {
        let sql = format!("SELECT {} FROM images i LEFT JOIN keypoints k ON k.image_id = i.id ORDER BY i.id", Self::IMAGE_COLS);
        let mut st = self.conn.prepare(&sql).map_err(self.err("images"))?;
        let rows: Vec<Result<StoredImage>> =
            st.query_map([], |r| self.image_from_row(r)).and_then(|rows| rows.collect()).map_err(self.err("images"))?;
        rows.into_iter().collect()
    }

    /// The image of this name.
    pub fn image_by_name(&self, name: &str) -> Result<Option<StoredImage>> {
        let sql = format!("SELECT {} FROM images i LEFT JOIN keypoints k ON k.image_id = i.id WHERE i.name = ?1", Self::IMAGE_COLS);
        let mut st = self.conn.prepare_cached(&sql).map_err(self.err("image"))?;
        st.query_row([name], |r| self.image_from_row(r)).optional().map_err(self.err("image"))?.transpose()
    }

    /// The image of this id.
    pub fn image(&self, id: ImageId) -> Result<Option<StoredImage>> {
        let sql = format!("SELECT {} FROM images i LEFT JOIN keypoints k ON k.image_id = i.id WHERE i.id = ?1", Self::IMAGE_COLS);
        let mut st = self.conn.prepare_cached(&sql).map_err(self.err("image"))?;
        st.query_row([id.0], |r| self.image_from_row(r)).optional().map_err(self.err("image"))?.transpose()
    }

    /// The keypoints of an image (error if the image is not in the map).
    pub fn keypoints(&self, image: ImageId) -> Result<Vec<Keypoint>> {
        let row: Option<(i64, Vec<u8>)> = self
            .conn
            .prepare_cached("SELECT count, data FROM keypoints WHERE image_id = ?1")
            .and_then(|mut st| st.query_row([image.0], |r| Ok((r.get(0)?, r.get(1)?))).optional())
            .map_err(self.err("keypoints"))?;
        let (count, data) = row.ok_or_else(|| MapError::invalid(&self.path, format!("no keypoints for image {image} (not in the map)")))?;
        if data.len() != count as usize * KEYPOINT_BYTES {
            return Err(MapError::corrupt(
                &self.path,
                format!("image {image}: keypoint blob of {} bytes for {count} keypoints", data.len()),
            ));
        }
        Ok(decode_keypoints(&data))
    }

    /// The plain (`enriched = false`) or KSI-enriched descriptors of an image, one contiguous
    /// row-major buffer; `None` if the image has no descriptors of that kind (only possible for
    /// enriched ones). Error if the image is not in the map.
    pub fn descriptors(&self, image: ImageId, enriched: bool) -> Result<Option<Descriptors>> {
        let kind = if enriched { "enriched" } else { "plain" };
        let row: Option<(i64, i64, String, Vec<u8>)> = self
            .conn
            .prepare_cached("SELECT count, dim, dtype, data FROM descriptors WHERE image_id = ?1 AND kind = ?2")
            .and_then(|mut st| st.query_row(params![image.0, kind], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?))).optional())
            .map_err(self.err("descriptors"))?;
        let Some((count, dim, dtype, data)) = row else {
            if self.image(image)?.is_none() {
                return Err(MapError::invalid(&self.path, format!("no image {image} in the map")));
            }
            return Ok(None);
        };
        let dt =
            DType::from_name(&dtype).ok_or_else(|| MapError::corrupt(&self.path, format!("image {image}: descriptor dtype `{dtype}`")))?;
        if dim <= 0 || data.len() != count as usize * dim as usize * dt.size() {
            return Err(MapError::corrupt(
                &self.path,
                format!("image {image}: {kind} descriptor blob of {} bytes for {count} x {dim} {dtype}", data.len()),
            ));
        }
        Descriptors::from_le_bytes(dt, dim as usize, data)
            .map(Some)
            .map_err(|e| MapError::corrupt(&self.path, format!("image {image}: {kind} descriptors: {e}")))
    }

    /// All 3D points with their tracks, by id.
    pub fn points3d(&self) -> Result<Vec<StoredPoint>> {
        let mut obs: HashMap<i64, Vec<Observation>> = HashMap::new();
        {
            let mut st = self
                .conn
                .prepare("SELECT point_id, image_id, keypoint FROM observations ORDER BY point_id, image_id, keypoint")
                .map_err(self.err("observations"))?;
            let mut rows = st.query([]).map_err(self.err("observations"))?;
            while let Some(r) = rows.next().map_err(self.err("observations"))? {
                let (p, i, k): (i64, i64, i64) = (
                    r.get(0).map_err(self.err("observations"))?,
                    r.get(1).map_err(self.err("observations"))?,
                    r.get(2).map_err(self.err("observations"))?,
                );
                obs.entry(p).or_default().push(Observation { image: ImageId(i), keypoint: k as u32 });
            }
        }
        let mut st = self
            .conn
            .prepare("SELECT id, x, y, z, r, g, b, error, class, instance_track FROM points3d ORDER BY id")
            .map_err(self.err("points"))?;
        let rows: Vec<PointRow> = st
            .query_map([], |r| {
                Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?, r.get(4)?, r.get(5)?, r.get(6)?, r.get(7)?, r.get(8)?, r.get(9)?))
            })
            .and_then(|rows| rows.collect())
            .map_err(self.err("points"))?;
        rows.into_iter()
            .map(|(id, x, y, z, r, g, b, error, class, track)| {
                let class = match class {
                    None => None,
                    Some(c) => Some(
                        Class::from_name(&c).ok_or_else(|| MapError::corrupt(&self.path, format!("point {id}: unknown class `{c}`")))?,
                    ),
                };
                Ok(StoredPoint {
                    id: PointId(id),
                    record: Point3dRecord {
                        xyz: Point3::new(x, y, z),
                        rgb: [r, g, b],
                        error,
                        class,
                        track_id: track.map(|t| t as u64),
                        observations: obs.remove(&id).unwrap_or_default(),
                    },
                })
            })
            .collect()
    }

    /// The object instances the points lie on: (class, instance track id, number of points),
    /// ordered by class and track id.
    pub fn instances(&self) -> Result<Vec<(Class, Option<u64>, u64)>> {
        let mut st = self
            .conn
            .prepare("SELECT class, instance_track, count(*) FROM points3d WHERE class IS NOT NULL GROUP BY class, instance_track ORDER BY class, instance_track")
            .map_err(self.err("instances"))?;
        let rows: Vec<(String, Option<i64>, i64)> =
            st.query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?))).and_then(|rows| rows.collect()).map_err(self.err("instances"))?;
        rows.into_iter()
            .map(|(c, t, n)| {
                let class = Class::from_name(&c).ok_or_else(|| MapError::corrupt(&self.path, format!("points3d: unknown class `{c}`")))?;
                Ok((class, t.map(|t| t as u64), n as u64))
            })
            .collect()
    }

    /// The observations in one image: keypoint index -> point id.
    pub fn observations_of_image(&self, image: ImageId) -> Result<BTreeMap<u32, PointId>> {
        let mut st = self
            .conn
            .prepare_cached("SELECT keypoint, point_id FROM observations WHERE image_id = ?1")
            .map_err(self.err("observations"))?;
        st.query_map([image.0], |r| Ok((r.get::<_, i64>(0)? as u32, PointId(r.get(1)?))))
            .and_then(|rows| rows.collect())
            .map_err(self.err("observations"))
    }

    /// The descriptors of every image that has them, stacked into one contiguous buffer (image
    /// order by id, keypoint order within an image), for matching a query against the whole map
    /// in one pass. `enriched = true` takes the KSI descriptors and skips images without them.
    pub fn stacked_descriptors(&self, enriched: bool) -> Result<StackedDescriptors> {
        let kind = if enriched { "enriched" } else { "plain" };
        let mut st = self
            .conn
            .prepare("SELECT image_id, count, dim, dtype, data FROM descriptors WHERE kind = ?1 ORDER BY image_id")
            .map_err(self.err("descriptors"))?;
        let mut rows = st.query([kind]).map_err(self.err("descriptors"))?;
        let mut ranges = Vec::new();
        let (mut f32s, mut bytes) = (Vec::new(), Vec::new());
        let mut dtype = None;
        let dim = self.meta.descriptor_dim;
        let mut offset = 0;
        while let Some(r) = rows.next().map_err(self.err("descriptors"))? {
            let get = |i| r.get_ref(i).map_err(|e| MapError::sqlite(&self.path, "descriptors", e));
            let image = get(0)?.as_i64().map_err(|e| MapError::sqlite(&self.path, "descriptors", e.into()))?;
            let count = get(1)?.as_i64().map_err(|e| MapError::sqlite(&self.path, "descriptors", e.into()))? as usize;
            let d = get(2)?.as_i64().map_err(|e| MapError::sqlite(&self.path, "descriptors", e.into()))? as usize;
            let t = get(3)?.as_str().map_err(|e| MapError::sqlite(&self.path, "descriptors", e.into()))?;
            let data = get(4)?.as_blob().map_err(|e| MapError::sqlite(&self.path, "descriptors", e.into()))?;
            let t = DType::from_name(t).ok_or_else(|| MapError::corrupt(&self.path, format!("image {image}: descriptor dtype `{t}`")))?;
            if d != dim || data.len() != count * d * t.size() {
                return Err(MapError::corrupt(
                    &self.path,
                    format!("image {image}: {kind} descriptors of {} bytes for {count} x {d} {}", data.len(), t.name()),
                ));
            }
            if *dtype.get_or_insert(t) != t {
                return Err(MapError::corrupt(
                    &self.path,
                    format!("image {image}: {kind} descriptors are {} but earlier images' are not", t.name()),
                ));
            }
            match t {
                DType::F32 => f32s.extend(data.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))),
                DType::U8 => bytes.extend_from_slice(data),
            }
            ranges.push((ImageId(image), offset..offset + count));
            offset += count;
        }
        let descriptors = match dtype {
            Some(DType::U8) => Descriptors::binary(dim, bytes),
            _ => Descriptors::float(dim, f32s),
        }
        .map_err(|e| MapError::corrupt(&self.path, format!("{kind} descriptors: {e}")))?;
        Ok(StackedDescriptors { images: ranges, descriptors })
    }

    // ---------------------------------------------------------------- metadata and retrieval

    /// Sets a metadata key (insert or replace).
    pub fn set_metadata(&self, key: &str, value: &str) -> Result<()> {
        self.conn
            .execute("INSERT OR REPLACE INTO metadata(key, value) VALUES (?1, ?2)", params![key, value])
            .map_err(self.err("write metadata"))?;
        Ok(())
    }

    /// A metadata value, `None` if the key is not set.
    pub fn metadata(&self, key: &str) -> Result<Option<String>> {
        self.conn.query_row("SELECT value FROM metadata WHERE key = ?1", [key], |r| r.get(0)).optional().map_err(self.err("read metadata"))
    }

    /// Stores (replacing any earlier one) the retrieval vocabulary and every image's global
    /// descriptor in ONE transaction. `globals` must name stored images and have `vocabulary.k`
    /// values each.
    pub fn set_vocabulary(&mut self, vocabulary: &Vocabulary, globals: &[(ImageId, Vec<f32>)]) -> Result<()> {
        let (k, dim) = (vocabulary.k, vocabulary.dim);
        if k == 0 || dim == 0 || vocabulary.centres.len() != k * dim || vocabulary.idf.len() != k {
            return Err(MapError::invalid(
                &self.path,
                format!(
                    "vocabulary: {} centre values and {} idf weights for k = {k}, dim = {dim}",
                    vocabulary.centres.len(),
                    vocabulary.idf.len()
                ),
            ));
        }
        if let Some((id, g)) = globals.iter().find(|(_, g)| g.len() != k) {
            return Err(MapError::invalid(&self.path, format!("global descriptor of image {id}: {} values, vocabulary k is {k}", g.len())));
        }
        let f32_blob = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let path = self.path.clone();
        let e = |what: &'static str| {
            let path = path.clone();
            move |err| MapError::sqlite(&path, what, err)
        };
        let tx = self.conn.transaction().map_err(e("begin"))?;
        tx.execute_batch("DELETE FROM global_descriptors; DELETE FROM vocabulary;").map_err(e("clear the vocabulary"))?;
        tx.execute(
            "INSERT INTO vocabulary(id, k, dim, centres, idf) VALUES (1, ?1, ?2, ?3, ?4)",
            params![k as i64, dim as i64, f32_blob(&vocabulary.centres), f32_blob(&vocabulary.idf)],
        )
        .map_err(e("vocabulary"))?;
        {
            let mut st =
                tx.prepare("INSERT INTO global_descriptors(image_id, dim, data) VALUES (?1, ?2, ?3)").map_err(e("global descriptors"))?;
            for (id, g) in globals {
                st.execute(params![id.0, k as i64, f32_blob(g)]).map_err(|err| match &err {
                    rusqlite::Error::SqliteFailure(f, _) if f.code == rusqlite::ErrorCode::ConstraintViolation => {
                        MapError::invalid(&self.path, format!("global descriptor of image {id}: no such image, or given twice"))
                    }
                    _ => MapError::sqlite(&self.path, "global descriptors", err),
                })?;
            }
        }
        tx.commit().map_err(e("commit the vocabulary"))
    }

    /// The retrieval vocabulary, `None` if the map has none (an unfinished build).
    pub fn vocabulary(&self) -> Result<Option<Vocabulary>> {
        let row: Option<(i64, i64, Vec<u8>, Vec<u8>)> = self
            .conn
            .query_row("SELECT k, dim, centres, idf FROM vocabulary WHERE id = 1", [], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?, r.get(3)?)))
            .optional()
            .map_err(self.err("vocabulary"))?;
        let Some((k, dim, c, idf)) = row else { return Ok(None) };
        let (k, dim) = (k as usize, dim as usize);
        if c.len() != 4 * k * dim || idf.len() != 4 * k {
            return Err(MapError::corrupt(
                &self.path,
                format!("vocabulary blobs of {} and {} bytes for k = {k}, dim = {dim}", c.len(), idf.len()),
            ));
        }
        Ok(Some(Vocabulary { k, dim, centres: decode_f32(&c), idf: decode_f32(&idf) }))
    }

    /// Stores (replacing) image `id`'s retrieval descriptor of `kind` (`vlad` or `layout`).
    pub fn set_place_descriptor(&self, id: ImageId, kind: &str, v: &[f32]) -> Result<()> {
        if v.is_empty() {
            return Err(MapError::invalid(&self.path, format!("{kind} descriptor of image {id}: empty")));
        }
        let blob: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.conn
            .execute(
                "INSERT OR REPLACE INTO place_descriptors(image_id, kind, dim, data) VALUES (?1, ?2, ?3, ?4)",
                params![id.0, kind, v.len() as i64, blob],
            )
            .map_err(|err| match &err {
                rusqlite::Error::SqliteFailure(f, _) if f.code == rusqlite::ErrorCode::ConstraintViolation => {
                    MapError::invalid(&self.path, format!("{kind} descriptor of image {id}: no such image, or an unknown kind"))
                }
                _ => MapError::sqlite(&self.path, "place descriptors", err),
            })?;
        Ok(())
    }

    /// Stores the `kind` descriptors of many images in one transaction, replacing all of that kind.
    pub fn set_place_descriptors(&mut self, kind: &str, rows: &[(ImageId, Vec<f32>)]) -> Result<()> {
        let path = self.path.clone();
        let tx = self.conn.transaction().map_err(|e| MapError::sqlite(&path, "begin", e))?;
        tx.execute("DELETE FROM place_descriptors WHERE kind = ?1", [kind])
            .map_err(|e| MapError::sqlite(&path, "clear place descriptors", e))?;
        {
            let mut st = tx
                .prepare("INSERT INTO place_descriptors(image_id, kind, dim, data) VALUES (?1, ?2, ?3, ?4)")
                .map_err(|e| MapError::sqlite(&path, "place descriptors", e))?;
            for (id, v) in rows {
                let blob: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
                st.execute(params![id.0, kind, v.len() as i64, blob]).map_err(|err| match &err {
                    rusqlite::Error::SqliteFailure(f, _) if f.code == rusqlite::ErrorCode::ConstraintViolation => {
                        MapError::invalid(&path, format!("{kind} descriptor of image {id}: no such image, empty, or an unknown kind"))
                    }
                    _ => MapError::sqlite(&path, "place descriptors", err),
                })?;
            }
        }
        tx.commit().map_err(|e| MapError::sqlite(&path, "commit the place descriptors", e))
    }

    /// Every image's `kind` retrieval descriptor, by image id (images without one are absent).
    pub fn place_descriptors(&self, kind: &str) -> Result<Vec<(ImageId, Vec<f32>)>> {
        let mut st = self
            .conn
            .prepare("SELECT image_id, dim, data FROM place_descriptors WHERE kind = ?1 ORDER BY image_id")
            .map_err(self.err("place descriptors"))?;
        let rows: Vec<(i64, i64, Vec<u8>)> = st
            .query_map([kind], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
            .and_then(|rows| rows.collect())
            .map_err(self.err("place descriptors"))?;
        rows.into_iter()
            .map(|(id, dim, data)| {
                if data.len() != 4 * dim as usize {
                    return Err(MapError::corrupt(
                        &self.path,
                        format!("{kind} descriptor of image {id}: {} bytes for dim {dim}", data.len()),
                    ));
                }
                Ok((ImageId(id), decode_f32(&data)))
            })
            .collect()
    }

    /// Every image's global descriptor, by image id.
    pub fn global_descriptors(&self) -> Result<Vec<(ImageId, Vec<f32>)>> {
        let mut st = self
            .conn
            .prepare("SELECT image_id, dim, data FROM global_descriptors ORDER BY image_id")
            .map_err(self.err("global descriptors"))?;
        let rows: Vec<(i64, i64, Vec<u8>)> = st
            .query_map([], |r| Ok((r.get(0)?, r.get(1)?, r.get(2)?)))
            .and_then(|rows| rows.collect())
            .map_err(self.err("global descriptors"))?;
        rows.into_iter()
            .map(|(id, dim, data)| {
                if data.len() != 4 * dim as usize {
                    return Err(MapError::corrupt(
                        &self.path,
                        format!("global descriptor of image {id}: {} bytes for dim {dim}", data.len()),
                    ));
                }
                Ok((ImageId(id), decode_f32(&data)))
            })
            .collect()
    }

    pub(crate) fn conn(&self) -> &Connection {
        &self.conn
    }
}

fn decode_f32(b: &[u8]) -> Vec<f32> {
    b.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect()
}

fn configure(conn: &Connection, path: &Path) -> Result<()> {
    let mode: String =
        conn.query_row("PRAGMA journal_mode = WAL", [], |r| r.get(0)).map_err(|e| MapError::sqlite(path, "set WAL journal mode", e))?;
    if !mode.eq_ignore_ascii_case("wal") {
        return Err(MapError::invalid(path, format!("cannot use WAL journal mode (got `{mode}`); is the file on a network file system?")));
    }
    conn.execute_batch("PRAGMA synchronous = NORMAL; PRAGMA foreign_keys = ON; PRAGMA busy_timeout = 5000;")
        .map_err(|e| MapError::sqlite(path, "configure", e))
}

fn read_meta(conn: &Connection, path: &Path) -> Result<MapMeta> {
    let mut st = conn.prepare("SELECT key, value FROM metadata").map_err(|e| MapError::sqlite(path, "read metadata", e))?;
    let kv: HashMap<String, String> = st
        .query_map([], |r| Ok((r.get(0)?, r.get(1)?)))
        .and_then(|rows| rows.collect())
        .map_err(|e| MapError::sqlite(path, "read metadata", e))?;
    let get = |k: &str| kv.get(k).cloned().ok_or_else(|| MapError::corrupt(path, format!("metadata has no `{k}`")));
    let sv = get("schema_version")?;
    if sv != SCHEMA_VERSION.to_string() {
        return Err(MapError::corrupt(path, format!("metadata schema_version `{sv}` disagrees with user_version {SCHEMA_VERSION}")));
    }
    let dim = get("descriptor_dim")?;
    Ok(MapMeta {
        feature_type: get("feature_type")?,
        descriptor_dim: dim.parse().map_err(|_| MapError::corrupt(path, format!("metadata descriptor_dim `{dim}` is not a number")))?,
        ksi_params: serde_json::from_str(&get("ksi_params")?).map_err(|e| MapError::corrupt(path, format!("metadata ksi_params: {e}")))?,
        encoder: get("encoder")?,
        tool_version: get("tool_version")?,
        source_session: get("source_session")?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schema_file_declares_this_version_and_application_id() {
        assert!(SCHEMA_SQL.contains(&format!("PRAGMA user_version = {SCHEMA_VERSION};")));
        assert!(SCHEMA_SQL.contains(&format!("PRAGMA application_id = {APPLICATION_ID};")));
    }

    #[test]
    fn connection_settings() {
        let dir = tempfile::tempdir().expect("tmp");
        let meta = MapMeta {
            feature_type: "sift".into(),
            descriptor_dim: 4,
            ksi_params: serde_json::json!({}),
            encoder: String::new(),
            tool_version: "test".into(),
            source_session: "s".into(),
        };
        let p = dir.path().join("m.db");
        for db in [MapDb::create(&p, &meta).expect("create"), MapDb::open(&p).expect("open")] {
            let mode: String = db.conn.query_row("PRAGMA journal_mode", [], |r| r.get(0)).expect("journal_mode");
            assert_eq!(mode, "wal");
            let int = |s: &str| -> i64 { db.conn.query_row(&format!("PRAGMA {s}"), [], |r| r.get(0)).expect("pragma") };
            assert_eq!(int("synchronous"), 1, "NORMAL");
            assert_eq!(int("foreign_keys"), 1);
        }
    }
}
