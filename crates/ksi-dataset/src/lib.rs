//! Dataset export and import for KSI sessions.
//!
//! In: session folders (see `ksi_core::session`). Out: COCO instance segmentation
//! ([`export_coco`]) and ultralytics YOLO-seg ([`export_yolo`]) datasets, each with a strict
//! validator ([`validate_coco`], [`validate_yolo`]); back in: [`import_coco`] and [`import_yolo`]
//! write a new session folder. [`summary`] counts images, instances and pixel area per class and
//! month. The `*_cmd` functions in [`cli`] return printable text for `ksi data ...`.

#![warn(missing_docs)]

pub mod cli;
pub mod coco;
pub mod common;
pub mod contour;
pub mod error;
pub mod report;
pub mod stats;
pub mod yolo;

pub use cli::{export_cmd, import_cmd, stats_cmd, validate_cmd};
pub use coco::{ImportOptions, export_coco, import_coco, validate_coco};
pub use common::{ExportOptions, ExportSummary, ImportSummary, LinkMode};
pub use error::{DatasetError, Result};
pub use report::{Problem, Report};
pub use stats::{Stats, summary};
pub use yolo::{Split, SplitFn, SplitRule, export_yolo, import_yolo, validate_yolo};
