//! Robot recordings: ROS 2 message structs (CDR), MCAP writing and reading.
//!
//! In: camera intrinsics, mounting, and per-frame images and poses from the simulator or a
//! recording. Out: ROS 2 MCAP files (what `ros2 bag record -s mcap` writes) that Foxglove and
//! rosbag2 open, and summaries / typed messages read back from such files.
//!
//! - [`ros`]: message structs, CDR encode/decode, `ros2msg` schema text.
//! - [`mcap_writer`]: [`SessionMcapWriter`], one session -> one `.mcap`, written atomically.
//! - [`mcap_reader`]: [`summarize`] and typed per-topic reading.
//! - [`geo`]: local ENU <-> WGS84 around a [`GeoOrigin`].

#![warn(missing_docs)]

pub mod error;
pub mod geo;
pub mod mcap_reader;
pub mod mcap_writer;
pub mod ros;

pub use error::{RecordError, Result};
pub use geo::GeoOrigin;
pub use mcap_reader::{McapFile, McapSummary, summarize};
pub use mcap_writer::{Compression, FrameIds, ImageFormat, McapOptions, RecordedFrame, SessionMcapWriter};
