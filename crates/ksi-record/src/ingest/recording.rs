//! Opening a recording of either container (MCAP or ROS 1 bag) and walking its messages.
//!
//! In: a file path. Out: [`Recording`], whose [`Recording::for_each`] hands every message in file
//! order as a [`RawMsg`] (topic, normalised type name, encoding, log time, index within its
//! topic, bytes), and [`decode`], which turns one into a typed ROS message with an error naming
//! file, topic, message index and log time.

use std::collections::HashMap;
use std::fmt;
use std::path::Path;

use crate::bag::BagFile;
use crate::error::{RecordError, Result};
use crate::mcap_reader::McapFile;
use crate::ros::{self, RosMessage};
use crate::ros1::{self, Ros1Decode};

/// Container format of a recording.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordingFormat {
    /// MCAP (usually ROS 2 CDR).
    Mcap,
    /// ROS 1 bag v2.0.
    Bag,
}

impl fmt::Display for RecordingFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Mcap => "MCAP",
            Self::Bag => "ROS 1 bag v2.0",
        })
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Encoding {
    Cdr,
    Ros1,
}

/// One undecoded message.
pub(crate) struct RawMsg<'a> {
    pub topic: &'a str,
    /// `pkg/Name` (the `/msg/` of ROS 2 names removed).
    pub type_name: String,
    pub encoding: Encoding,
    pub log_time: u64,
    /// 0-based index of the message within its topic.
    pub index: u64,
    pub data: &'a [u8],
}

pub(crate) enum Recording {
    Mcap(McapFile),
    Bag(BagFile),
}

pub(crate) fn norm_type(t: &str) -> String {
    t.replacen("/msg/", "/", 1)
}

impl Recording {
    /// The metadata record `name` of an MCAP file (a bag has none).
    pub(crate) fn metadata(&self, name: &str) -> Result<Option<std::collections::BTreeMap<String, String>>> {
        match self {
            Self::Mcap(m) => m.metadata(name),
            Self::Bag(_) => Ok(None),
        }
    }

    pub(crate) fn open(path: &Path) -> Result<Self> {
        let mut magic = [0u8; 8];
        {
            use std::io::Read;
            let mut f = std::fs::File::open(path).map_err(|e| RecordError::io(path, e))?;
            let n = f.read(&mut magic).map_err(|e| RecordError::io(path, e))?;
            if n < 8 {
                return Err(RecordError::Ingest { path: path.into(), message: format!("only {n} bytes: not an MCAP or bag file") });
            }
        }
        if &magic == b"\x89MCAP0\r\n" {
            Ok(Self::Mcap(McapFile::open(path)?))
        } else if magic.starts_with(b"#ROSBAG") {
            Ok(Self::Bag(BagFile::open(path)?))
        } else {
            Err(RecordError::Ingest { path: path.into(), message: "neither an MCAP file nor a ROS 1 bag (unknown magic bytes)".into() })
        }
    }

    pub(crate) fn format(&self) -> RecordingFormat {
        match self {
            Self::Mcap(_) => RecordingFormat::Mcap,
            Self::Bag(_) => RecordingFormat::Bag,
        }
    }

    pub(crate) fn path(&self) -> &Path {
        match self {
            Self::Mcap(m) => m.path(),
            Self::Bag(b) => b.path(),
        }
    }

    /// Calls `f` for every message in file order.
    pub(crate) fn for_each(&self, mut f: impl FnMut(RawMsg<'_>) -> Result<()>) -> Result<()> {
        let mut counts: HashMap<String, u64> = HashMap::new();
        let mut next_index = |topic: &str| {
            let c = counts.entry(topic.to_string()).or_insert(0);
            *c += 1;
            *c - 1
        };
        match self {
            Self::Mcap(m) => {
                let mut last = None;
                for (n, msg) in m.stream()?.enumerate() {
                    let msg = msg.map_err(|e| {
                        let ctx = match last {
                            Some(t) => format!("reading after {n} messages (last log time {t} ns)"),
                            None => format!("reading after {n} messages"),
                        };
                        RecordError::mcap(m.path(), ctx, e)
                    })?;
                    last = Some(msg.log_time);
                    let encoding = match msg.channel.message_encoding.as_str() {
                        "cdr" => Encoding::Cdr,
                        "ros1" => Encoding::Ros1,
                        _ => continue, // json, protobuf, ...: not ROS, never a candidate topic
                    };
                    let type_name = norm_type(msg.channel.schema.as_ref().map(|s| s.name.as_str()).unwrap_or(""));
                    let index = next_index(&msg.channel.topic);
                    f(RawMsg { topic: &msg.channel.topic, type_name, encoding, log_time: msg.log_time, index, data: &msg.data })?;
                }
                Ok(())
            }
            Self::Bag(b) => b.visit(
                |_| Ok(()),
                |c, m| {
                    let index = next_index(&c.topic);
                    f(RawMsg {
                        topic: &c.topic,
                        type_name: norm_type(&c.msg_type),
                        encoding: Encoding::Ros1,
                        log_time: m.time_ns,
                        index,
                        data: m.data,
                    })
                },
            ),
        }
    }
}

pub(crate) fn decode<T: RosMessage + Ros1Decode>(path: &Path, m: &RawMsg<'_>) -> Result<T> {
    let want = norm_type(T::TYPE_NAME);
    let what = || format!("{}: topic {}: message {} (log time {} ns)", path.display(), m.topic, m.index, m.log_time);
    if m.type_name != want {
        return Err(RecordError::Topic {
            path: path.into(),
            topic: m.topic.into(),
            message: format!("message {} has type `{}`, expected `{want}`", m.index, m.type_name),
        });
    }
    match m.encoding {
        Encoding::Cdr => ros::decode::<T>(m.data).map_err(|e| match e {
            RecordError::Cdr { what: w, message } => RecordError::Cdr { what: format!("{}: {w}", what()), message },
            other => other,
        }),
        Encoding::Ros1 => {
            ros1::decode::<T>(m.data).map_err(|e| RecordError::Ros1 { what: format!("{}: {want}", what()), message: e.to_string() })
        }
    }
}
