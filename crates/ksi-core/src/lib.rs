//! Core types of the KSI suite (keypoint semantic integration for vineyard robots).
//!
//! # Conventions (stated once, used everywhere)
//! - **World**: right-handed, metres, **z up**. In synthetic worlds x runs across the vine rows
//!   and y along them; the ground is z = 0.
//! - **Camera axes** follow OpenCV: x right, y down, z forward (the optical axis).
//! - **Poses** are named by the way they map: `world_from_camera` takes camera coordinates to
//!   world coordinates. `poses.tum` stores `world_from_camera` (camera-to-world), one line per frame:
//!   `timestamp tx ty tz qx qy qz qw`.
//! - **Pixels**: (u, v) = (column, row); the centre of the top-left pixel is (0, 0).
//! - **Depth** images are 16-bit PNG, millimetres of z-depth along the optical axis, 0 = no data.
//! - **Masks** are COCO RLE (column-major runs) and/or polygons with holes, in pixel coordinates.
//!
//! This crate takes nothing from the other stages; every other crate builds on it.

// Range checks are written `!(a < b)` on purpose: a NaN takes the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod camera;
pub mod error;
pub mod gnss;
pub mod io;
pub mod pose;
pub mod progress;
pub mod stats;

pub use camera::Camera;
pub use error::{CoreError, Result};
pub use pose::{Pose, StampedPose};
pub mod annotation;
pub mod classes;
pub mod image_io;
pub mod mask;
pub mod pipe;
pub mod schema;
pub mod session;

pub use annotation::{ImageAnnotations, Instance};
pub use classes::Class;
pub use mask::{CroppedMask, Mask};
pub use session::{Session, SessionMeta};
