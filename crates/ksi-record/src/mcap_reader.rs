//! Reads MCAP files: a per-topic summary and typed iteration over one topic's ROS 2 messages.
//!
//! In: a path to an `.mcap` file (read whole into memory). Out: [`McapSummary`] (channels,
//! schema names, encodings, message counts and time range, from a full linear scan, so every
//! chunk is decompressed and CRC-checked) or decoded messages of one topic. Errors name the file
//! and how far the scan got; the `mcap` crate does not report byte offsets, so "after N messages"
//! is the position given.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::{RecordError, Result};
use crate::ros::{self, RosMessage};

/// One channel (topic) of an MCAP file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelSummary {
    /// Topic name.
    pub topic: String,
    /// Schema name, e.g. `sensor_msgs/msg/Image` (`None` for schemaless channels).
    pub schema_name: Option<String>,
    /// Schema encoding, e.g. `ros2msg` (empty when schemaless).
    pub schema_encoding: String,
    /// Message encoding, e.g. `cdr`.
    pub message_encoding: String,
    /// Number of messages on the channel.
    pub message_count: u64,
    /// Earliest log time, ns (`None` without messages).
    pub first_log_time: Option<u64>,
    /// Latest log time, ns (`None` without messages).
    pub last_log_time: Option<u64>,
}

/// Contents of an MCAP file at a glance.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct McapSummary {
    /// File summarised.
    pub path: PathBuf,
    /// Channels sorted by topic (channels with the same topic appear once each).
    pub channels: Vec<ChannelSummary>,
    /// Messages over all channels.
    pub message_count: u64,
    /// Earliest log time over all messages, ns.
    pub first_log_time: Option<u64>,
    /// Latest log time over all messages, ns.
    pub last_log_time: Option<u64>,
}

impl McapSummary {
    /// The channel of a topic, if present (the first one when a topic has several channels).
    pub fn channel(&self, topic: &str) -> Option<&ChannelSummary> {
        self.channels.iter().find(|c| c.topic == topic)
    }
}

/// A decoded message with its MCAP times.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedMessage<T> {
    /// Log (receive) time, ns.
    pub log_time: u64,
    /// Publish time, ns.
    pub publish_time: u64,
    /// The decoded message.
    pub msg: T,
}

/// An MCAP file, memory-mapped.
pub struct McapFile {
    path: PathBuf,
    bytes: crate::filebytes::FileBytes,
}

fn scan_context(count: u64, last_log_time: Option<u64>) -> String {
    match last_log_time {
        Some(t) => format!("reading after {count} messages (last log time {t} ns)"),
        None => format!("reading after {count} messages"),
    }
}

impl McapFile {
    /// Maps the file (see `filebytes`).
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = crate::filebytes::FileBytes::open(path)?;
        Ok(Self { path: path.to_path_buf(), bytes })
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    pub(crate) fn stream(&self) -> Result<mcap::MessageStream<'_>> {
        mcap::MessageStream::new(&self.bytes).map_err(|e| RecordError::mcap(&self.path, "reading the header (is this an MCAP file?)", e))
    }

    /// The key/value pairs of the metadata record named `name`, if the summary indexes one.
    pub fn metadata(&self, name: &str) -> Result<Option<BTreeMap<String, String>>> {
        let Some(summary) =
            mcap::Summary::read(&self.bytes).map_err(|e| RecordError::mcap(&self.path, "reading the summary section", e))?
        else {
            return Ok(None);
        };
        let Some(index) = summary.metadata_indexes.iter().find(|m| m.name == name) else {
            return Ok(None);
        };
        let m =
            mcap::read::metadata(&self.bytes, index).map_err(|e| RecordError::mcap(&self.path, format!("reading metadata `{name}`"), e))?;
        Ok(Some(m.metadata))
    }

    /// Scans every message and tallies channels, counts and times.
    pub fn summarize(&self) -> Result<McapSummary> {
        // Keyed by channel id so that two channels with one topic stay distinct.
        let mut by_id: BTreeMap<u16, ChannelSummary> = BTreeMap::new();
        let (mut count, mut first, mut last) = (0u64, None::<u64>, None::<u64>);
        for m in self.stream()? {
            let m = m.map_err(|e| RecordError::mcap(&self.path, scan_context(count, last), e))?;
            let c = by_id.entry(m.channel.id).or_insert_with(|| ChannelSummary {
                topic: m.channel.topic.clone(),
                schema_name: m.channel.schema.as_ref().map(|s| s.name.clone()),
                schema_encoding: m.channel.schema.as_ref().map(|s| s.encoding.clone()).unwrap_or_default(),
                message_encoding: m.channel.message_encoding.clone(),
                message_count: 0,
                first_log_time: None,
                last_log_time: None,
            });
            c.message_count += 1;
            c.first_log_time = Some(c.first_log_time.map_or(m.log_time, |t| t.min(m.log_time)));
            c.last_log_time = Some(c.last_log_time.map_or(m.log_time, |t| t.max(m.log_time)));
            count += 1;
            first = Some(first.map_or(m.log_time, |t| t.min(m.log_time)));
            last = Some(last.map_or(m.log_time, |t| t.max(m.log_time)));
        }
        // Channels without messages only show up in the summary section; add them from there.
        if let Ok(Some(s)) = mcap::Summary::read(&self.bytes) {
            for (id, ch) in &s.channels {
                by_id.entry(*id).or_insert_with(|| ChannelSummary {
                    topic: ch.topic.clone(),
                    schema_name: ch.schema.as_ref().map(|s| s.name.clone()),
                    schema_encoding: ch.schema.as_ref().map(|s| s.encoding.clone()).unwrap_or_default(),
                    message_encoding: ch.message_encoding.clone(),
                    message_count: 0,
                    first_log_time: None,
                    last_log_time: None,
                });
            }
        }
        let mut channels: Vec<ChannelSummary> = by_id.into_values().collect();
        channels.sort_by(|a, b| a.topic.cmp(&b.topic));
        Ok(McapSummary { path: self.path.clone(), channels, message_count: count, first_log_time: first, last_log_time: last })
    }

    /// Iterates the messages of `topic` in file order, decoded as `T`. Each channel of the topic
    /// must have schema `T::TYPE_NAME` and encoding `cdr`, else that message yields an error.
    pub fn messages<'a, T: RosMessage + 'a>(&'a self, topic: &'a str) -> Result<impl Iterator<Item = Result<TimedMessage<T>>> + 'a> {
        let mut stream = self.stream()?;
        let mut count = 0u64;
        let mut last = None;
        let mut failed = false;
        Ok(std::iter::from_fn(move || {
            if failed {
                return None;
            }
            loop {
                let m = match stream.next()? {
                    Ok(m) => m,
                    Err(e) => {
                        // A broken file cannot be resynchronised: report once, then stop.
                        failed = true;
                        return Some(Err(RecordError::mcap(&self.path, scan_context(count, last), e)));
                    }
                };
                count += 1;
                last = Some(m.log_time);
                if m.channel.topic != topic {
                    continue;
                }
                return Some(self.decode_message::<T>(
                    topic,
                    m.channel.schema.as_deref(),
                    &m.channel.message_encoding,
                    m.log_time,
                    m.publish_time,
                    &m.data,
                ));
            }
        }))
    }

    fn decode_message<T: RosMessage>(
        &self,
        topic: &str,
        schema: Option<&mcap::Schema<'_>>,
        encoding: &str,
        log_time: u64,
        publish_time: u64,
        data: &[u8],
    ) -> Result<TimedMessage<T>> {
        let topic_err = |message: String| RecordError::Topic { path: self.path.clone(), topic: topic.into(), message };
        let schema_name = schema.map(|s| s.name.as_str()).unwrap_or("");
        // `pkg/Name` (ROS 1 style, some converters) names the same type as `pkg/msg/Name`.
        let same = |a: &str, b: &str| a.replacen("/msg/", "/", 1) == b.replacen("/msg/", "/", 1);
        if !same(schema_name, T::TYPE_NAME) {
            return Err(topic_err(format!("has schema `{schema_name}`, expected `{}`", T::TYPE_NAME)));
        }
        if encoding != "cdr" {
            return Err(topic_err(format!("has message encoding `{encoding}`, expected `cdr`")));
        }
        let msg = ros::decode::<T>(data).map_err(|e| match e {
            RecordError::Cdr { what, message } => RecordError::Cdr {
                what: format!("{}: topic {topic}: message at log time {log_time} ns: {what}", self.path.display()),
                message,
            },
            other => other,
        })?;
        Ok(TimedMessage { log_time, publish_time, msg })
    }

    /// All messages of `topic` decoded as `T` (stops at the first error).
    pub fn read_topic<T: RosMessage>(&self, topic: &str) -> Result<Vec<TimedMessage<T>>> {
        self.messages::<T>(topic)?.collect()
    }
}

/// Summarises an MCAP file: channels, schema names, encodings, per-topic counts, time range.
pub fn summarize(path: &Path) -> Result<McapSummary> {
    McapFile::open(path)?.summarize()
}

/// Reads all messages of `topic` in `path`, decoded as `T`.
pub fn read_topic<T: RosMessage>(path: &Path, topic: &str) -> Result<Vec<TimedMessage<T>>> {
    McapFile::open(path)?.read_topic(topic)
}
