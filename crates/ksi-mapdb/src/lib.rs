//! The KSI map database: one SQLite file holding a reference map.
//!
//! `ksi-map build march/` writes one: the cameras, the posed images (world_from_camera, as
//! everywhere in the suite), per image its keypoints and its plain and KSI-enriched descriptors,
//! then the triangulated 3D points with their tracks and the object instance (class, track id)
//! each lies on. The localiser reads it back. The schema is `schemas/map.sql` (version
//! [`SCHEMA_VERSION`]).
//!
//! - Each image commits in one transaction with its keypoints and descriptors
//!   ([`MapDb::add_image`]); [`MapDb::has_image`] lets an interrupted build resume.
//! - The build stages persist their outputs ([`MapDb::set_pairs`], [`MapDb::set_matches`],
//!   [`MapDb::set_tracks`], keypoint labels) and a typed [`BuildRecord`] names the last completed
//!   [`BuildStage`], so a build resumes or re-runs from a stage.
//! - WAL journal, `synchronous = NORMAL` (see [`MapDb`] for why), foreign keys on.
//! - [`MapDb::check`] runs SQLite's integrity and foreign-key checks and the map's own
//!   consistency checks; [`MapDb::info`] summarises.
//! - [`MapDb::export_colmap`] writes a COLMAP text model (cam_from_world poses, COLMAP pixel
//!   convention), [`MapDb::export_ply`] a coloured point cloud.

mod check;
mod db;
mod error;
mod export;
mod stages;
mod types;

pub use check::{CheckReport, MapInfo};
pub use db::{APPLICATION_ID, MapDb, SCHEMA_SQL, SCHEMA_VERSION};
pub use error::{MapError, Result};
pub use export::{ExportStats, PlyColour, colmap_camera};
pub use stages::{BuildParams, BuildRecord, BuildStage, KEYPOINT_INFO_BYTES, KeypointInfo, PairMatches};
pub use types::{
    CameraId, DType, Descriptors, ImageId, ImageRecord, KEYPOINT_BYTES, Keypoint, MapMeta, Observation, Point3dRecord, PointId,
    StackedDescriptors, StoredImage, StoredPoint, Vocabulary,
};
