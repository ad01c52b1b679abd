//! Multi-view geometry of the KSI suite: the solvers behind `ksi-map build`, `ksi-loc query`
//! and `ksi eval pose`.
//!
//! - [`epipolar`]: posed cameras -> fundamental matrix; Sampson distance of a match.
//! - [`triangulate`]: one track, known poses -> 3D point with angle / depth / reprojection filters.
//! - [`pnp`]: 2D-3D correspondences -> `world_from_camera` (P3P LO-RANSAC + LM refinement).
//! - [`relpose`]: 2D-2D matches -> `cam2_from_cam1` (5-point LO-RANSAC, cheirality, refinement).
//! - [`affine2d`]: 2-D point matches -> affine / similarity map (RANSAC), for label propagation.
//! - [`traj`]: RPE / APE with evo's definitions, SE(3) chaining of relative motions.
//!
//! Conventions are ksi-core's: poses are `Isometry3<f64>` named by the way they map
//! (`world_from_camera`), camera axes OpenCV (x right, y down, z forward), pixels OpenCV pixel
//! centres. Pixels are undistorted into normalised coordinates ([`cam::normalise`]) before any
//! solver sees them; thresholds are stated in pixels and converted with the focal length.
//! Minimal solvers come from kornia-3d (AP3P, Nistér 5-point, n-view DLT); the RANSAC loops,
//! local optimisation, refinements and filters are written here (each module says which is which).
//! Every function returns a [`GeomError`] on bad input or when no reliable estimate exists.

pub mod affine2d;
pub mod cam;
pub mod epipolar;
mod error;
pub mod pnp;
pub mod relpose;
pub mod traj;
pub mod triangulate;

pub use epipolar::{fundamental_from_poses, sampson_px, sampson_sq};
pub use error::{GeomError, Result};
pub use pnp::{PnpOptions, PnpResult, pnp_ransac};
pub use relpose::{RelPose, RelPoseOptions, relative_pose};
pub use traj::{ErrorStats, ape_trans, chain, rpe_trans};
pub use triangulate::{Triangulated, TriangulationOptions, View, triangulate_track};
