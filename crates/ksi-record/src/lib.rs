//! Robot recordings: ROS message structs (ROS 2 CDR and ROS 1), MCAP and ROS 1 bag writing and
//! reading, and ingest of MCAP / bag recordings into session folders.
//!
//! In: camera intrinsics, mounting, and per-frame images and poses from the simulator or a
//! recording. Out: ROS 2 MCAP files (what `ros2 bag record -s mcap` writes) that Foxglove and
//! rosbag2 open, ROS 1 bags (what `rosbag record` writes), and summaries / typed messages read
//! back from such files.
//!
//! - [`ros`]: message structs, CDR encode/decode, `ros2msg` schema text.
//! - [`session_writer`]: [`SessionWriter`], one session -> one `.mcap` or `.bag`, written atomically.
//! - [`mcap_reader`]: [`summarize`] and typed per-topic reading.
//! - [`geo`]: local ENU <-> WGS84 around a [`GeoOrigin`].
//! - [`bag`]: ROS 1 bag v2.0 reader (hand-written; see its docs for why).
//! - [`bag_writer`]: ROS 1 bag v2.0 writer, chunked and indexed (hand-written: no crate writes bags).
//! - [`ros1`]: ROS 1 encoding and decoding of the recording message types into the [`ros`]
//!   structs, their ROS 1 definitions and MD5 sums.
//! - [`ingest`](mod@ingest): [`info`] (topics, counts, rates of an MCAP or bag) and [`ingest()`](fn@ingest) (recording ->
//!   session folder), plus the CLI-ready [`info_cmd`] and [`ingest_cmd`].

#![warn(missing_docs)]

pub mod bag;
pub mod bag_writer;
pub mod cdr_de;
pub mod error;
pub mod filebytes;
pub mod geo;
pub mod ingest;
pub mod mcap_reader;
pub mod ros;
pub mod ros1;
pub mod session_writer;

pub use error::{RecordError, Result};
pub use geo::GeoOrigin;
pub use ingest::{
    BadFrame, IngestOptions, IngestSummary, RecordingFormat, RecordingInfo, TopicInfo, TopicOverrides, info, info_cmd, ingest, ingest_cmd,
};
pub use mcap_reader::{McapFile, McapSummary, summarize};
pub use session_writer::{Compression, FrameIds, ImageFormat, RecordedFrame, RecordingOptions, SessionWriter};
