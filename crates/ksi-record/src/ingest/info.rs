//! `ksi data info`: topics, message types, counts, time span and rates of a recording.
//!
//! In: an MCAP file or ROS 1 bag. Out: [`RecordingInfo`] (and the table [`info_cmd`] prints).

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

use super::recording::{Recording, RecordingFormat};
use crate::error::Result;

/// One topic of a recording.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Message type as stored (`sensor_msgs/msg/Image` or `sensor_msgs/Image`).
    pub msg_type: String,
    /// Message encoding (`cdr`, `ros1`).
    pub encoding: String,
    /// Number of messages.
    pub count: u64,
    /// First log time, ns.
    pub first_ns: Option<u64>,
    /// Last log time, ns.
    pub last_ns: Option<u64>,
}

impl TopicInfo {
    /// Mean rate, Hz: `(count - 1) / (last - first)`; `None` with fewer than two messages or no span.
    pub fn rate_hz(&self) -> Option<f64> {
        let (a, b) = (self.first_ns?, self.last_ns?);
        (self.count >= 2 && b > a).then(|| (self.count - 1) as f64 / ((b - a) as f64 * 1e-9))
    }
}

/// A recording at a glance.
#[derive(Debug, Clone, PartialEq)]
pub struct RecordingInfo {
    /// File described.
    pub path: PathBuf,
    /// Container format.
    pub format: RecordingFormat,
    /// Topics sorted by name.
    pub topics: Vec<TopicInfo>,
    /// Messages over all topics.
    pub message_count: u64,
    /// Earliest log time, ns.
    pub start_ns: Option<u64>,
    /// Latest log time, ns.
    pub end_ns: Option<u64>,
}

impl RecordingInfo {
    /// Duration in seconds (0 without messages).
    pub fn duration_s(&self) -> f64 {
        match (self.start_ns, self.end_ns) {
            (Some(a), Some(b)) => (b.saturating_sub(a)) as f64 * 1e-9,
            _ => 0.0,
        }
    }

    /// The info of a topic.
    pub fn topic(&self, name: &str) -> Option<&TopicInfo> {
        self.topics.iter().find(|t| t.topic == name)
    }
}

fn fmt_time(ns: Option<u64>) -> String {
    ns.map_or("-".into(), |t| format!("{}.{:09}", t / 1_000_000_000, t % 1_000_000_000))
}

impl fmt::Display for RecordingInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{} ({})", self.path.display(), self.format)?;
        writeln!(
            f,
            "{} messages on {} topics, {:.3} s ({} .. {})",
            self.message_count,
            self.topics.len(),
            self.duration_s(),
            fmt_time(self.start_ns),
            fmt_time(self.end_ns)
        )?;
        let tw = self.topics.iter().map(|t| t.topic.len()).max().unwrap_or(5).max(5);
        let yw = self.topics.iter().map(|t| t.msg_type.len()).max().unwrap_or(4).max(4);
        writeln!(f, "{:<tw$}  {:<yw$}  {:>8}  {:>9}  encoding", "topic", "type", "messages", "rate (Hz)")?;
        for t in &self.topics {
            let rate = t.rate_hz().map_or("-".to_string(), |r| format!("{r:.2}"));
            writeln!(f, "{:<tw$}  {:<yw$}  {:>8}  {:>9}  {}", t.topic, t.msg_type, t.count, rate, t.encoding)?;
        }
        Ok(())
    }
}

/// Topics, types, counts, time span and rates of an MCAP file or ROS 1 bag (full scan: every
/// chunk is decompressed, so corruption anywhere is reported).
pub fn info(path: &Path) -> Result<RecordingInfo> {
    let rec = Recording::open(path)?;
    let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
    match &rec {
        Recording::Mcap(m) => {
            let s = m.summarize()?;
            for c in s.channels {
                let e = topics.entry(c.topic.clone()).or_insert_with(|| TopicInfo {
                    topic: c.topic.clone(),
                    msg_type: c.schema_name.clone().unwrap_or_default(),
                    encoding: c.message_encoding.clone(),
                    count: 0,
                    first_ns: None,
                    last_ns: None,
                });
                e.count += c.message_count;
                e.first_ns = min_opt(e.first_ns, c.first_log_time);
                e.last_ns = max_opt(e.last_ns, c.last_log_time);
            }
        }
        Recording::Bag(b) => {
            let mut conns = Vec::new();
            b.visit(
                |c| {
                    conns.push(c.clone());
                    Ok(())
                },
                |c, m| {
                    let e = topics.entry(c.topic.clone()).or_insert_with(|| TopicInfo {
                        topic: c.topic.clone(),
                        msg_type: c.msg_type.clone(),
                        encoding: "ros1".into(),
                        count: 0,
                        first_ns: None,
                        last_ns: None,
                    });
                    e.count += 1;
                    e.first_ns = min_opt(e.first_ns, Some(m.time_ns));
                    e.last_ns = max_opt(e.last_ns, Some(m.time_ns));
                    Ok(())
                },
            )?;
            // Connections without messages.
            for c in conns {
                topics.entry(c.topic.clone()).or_insert_with(|| TopicInfo {
                    topic: c.topic.clone(),
                    msg_type: c.msg_type.clone(),
                    encoding: "ros1".into(),
                    count: 0,
                    first_ns: None,
                    last_ns: None,
                });
            }
        }
    }
    let topics: Vec<TopicInfo> = topics.into_values().collect();
    Ok(RecordingInfo {
        path: path.into(),
        format: rec.format(),
        message_count: topics.iter().map(|t| t.count).sum(),
        start_ns: topics.iter().filter_map(|t| t.first_ns).min(),
        end_ns: topics.iter().filter_map(|t| t.last_ns).max(),
        topics,
    })
}

fn min_opt(a: Option<u64>, b: Option<u64>) -> Option<u64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.min(b)),
        (a, b) => a.or(b),
    }
}

fn max_opt(a: Option<u64>, b: Option<u64>) -> Option<u64> {
    match (a, b) {
        (Some(a), Some(b)) => Some(a.max(b)),
        (a, b) => a.or(b),
    }
}

/// [`info`] as the table the CLI prints.
pub fn info_cmd(path: &Path) -> Result<String> {
    Ok(info(path)?.to_string())
}
