//! Dataset export and import for KSI sessions.
//!
//! In: session folders (see `ksi_core::session`). Out: COCO instance segmentation
//! ([`export_coco`]), ultralytics YOLO-seg ([`export_yolo`]) and labelme ([`export_labelme`])
//! datasets, each with a strict validator ([`validate_coco`], [`validate_yolo`],
//! [`validate_labelme`]); back in: [`import_coco`], [`import_yolo`] and [`import_labelme`]
//! write a new session folder, and [`import_images`] makes one from a plain image folder. [`summary`] counts images, instances and pixel area per class and
//! month (`ksi_eval::plot::stats_png` draws it). [`split`] makes leak-free scene-level train/val/test plans,
//! [`near_duplicates`] finds near-duplicate frames (poses or image hashes). The `*_cmd` functions in [`cli`] return printable text for `ksi data ...`.

// Range checks are written `!(a < b)` on purpose: a NaN takes the rejecting branch.
#![allow(clippy::neg_cmp_op_on_partial_ord)]
#![warn(missing_docs)]

pub mod cli;
pub mod coco;
pub mod common;
pub mod contour;
pub mod dups;
pub mod error;
#[doc(hidden)]
pub mod fuzzing;
pub mod images;
pub mod labelme;
mod output;
pub mod panoptic;
pub mod report;
pub mod split;
pub mod stats;
pub mod yolo;

pub use cli::{dups_cmd, export_cmd, import_cmd, import_cmd_with_map, split_cmd, stats_cmd, validate_cmd};
pub use coco::{ImportOptions, export_coco, import_coco, validate_coco};
pub use common::{ExportOptions, ExportSummary, ImportSummary, LinkMode, ReviewFilter};
pub use dups::{DupReason, FrameRef, NearDupOptions, dhash, near_duplicates};
pub use error::{DatasetError, Result};
pub use images::import_images;
pub use labelme::{LabelmeImportOptions, export_labelme, import_labelme, validate_labelme};
pub use panoptic::{export_panoptic, validate_panoptic};
pub use report::{Problem, Report};
pub use split::{PlanFrame, PlanIndex, Scene, SplitBy, SplitOptions, SplitPlan, split};
pub use stats::{Stats, summary};
pub use yolo::{Split, SplitFn, SplitRule, export_yolo, import_yolo, validate_yolo};
