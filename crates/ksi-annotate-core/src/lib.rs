//! Domain layer of the KSI annotator: everything an interactive labelling tool needs except the
//! window. No GUI types appear here, so undo/redo, autosave and polygon/brush operations are unit
//! tested headless; the egui shell (later) only turns input events into calls on these types and
//! draws their state.
//!
//! - [`doc`]: [`Doc`], one image's [`ksi_core::ImageAnnotations`] plus editing state (undo/redo
//!   stack of instance snapshot diffs, edit groups for brush strokes, the polygon being drawn).
//! - [`transform`]: [`ScreenFromImage`] / [`ImageFromScreen`] (zoom + pan), zoom about the cursor.
//! - [`autosave`]: the [`Autosave`] state machine (`Dirty`/`Saving`/`Clean`/`Failed`), the recovery
//!   journal and [`recover`].
//! - [`propagate`]: carry labels forward: per-instance affine (RANSAC on SIFT matches) from frame
//!   t to t+1, chained over a session and scored against its GT.
//! - [`merge`]: same-object tests (track id or mask IoU) against duplicates, and the three-way
//!   merge of a frame another program changed while it was open.
//! - [`polyops`]: vertex / edge hit tests, point-in-ring, segment distances (polygon tools).
//! - [`stats`]: per-class counts and labelling progress over a session (dataset panel).
//! - [`nav`]: next/previous/unlabelled/unreviewed frame over a [`ksi_core::Session`], image status.
//!
//! Pixel conventions are the suite's: polygon vertices and brush centres are in the continuous
//! convention ((0, 0) is the top-left corner of the image; pixel `(c, r)` covers
//! `[c, c+1) x [r, r+1)` and its centre is `(c + 0.5, r + 0.5)`).

pub mod autosave;
pub mod doc;
pub mod error;
pub mod merge;
pub mod nav;
pub mod polyops;
pub mod propagate;
pub mod raster;
pub mod stats;
pub mod transform;

pub use autosave::{Autosave, AutosavePaths, FileStamp, RecoverySource, SaveState, recover, recover_with_source};
pub use doc::{Doc, RingRef, VertexRef};
pub use error::{EditError, Result};
pub use propagate::{
    ChainStep, ForwardStep, PropagateOptions, PropagateReport, propagate, propagate_forward, propagate_session, propagate_session_write,
};
pub use transform::{ImageFromScreen, ScreenFromImage};
