//! Writes ROS 1 bag files (format 2.0), chunked and indexed as `rosbag record` writes them.
//!
//! In: connections (topic, type, MD5, definition, latching) and serialised ROS 1 messages with
//! their record times. Out: one `.bag` that `rosbag`, the PyPI `rosbags` reader and
//! [`crate::bag::BagFile`] read: the `#ROSBAG V2.0` line, a bag header record padded to 4096
//! bytes (rewritten at the end with the index position and counts), chunks (each holding the
//! connection records of its first messages and the message records, uncompressed or lz4)
//! followed by one index data record per connection, then the connection records and one chunk
//! info record per chunk.
//!
//! Hand-written: no maintained crate writes ROS 1 bags (the `rosbag` crate only reads). The file
//! is written to a hidden temporary sibling and renamed into place by [`BagWriter::finish`]
//! after an fsync; a writer dropped without `finish` deletes it.

use std::fs::{self, File};
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{RecordError, Result};

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
/// Total size of the bag header record, as rosbag pads it.
const BAG_HEADER_LEN: usize = 4096;
/// Uncompressed size at which a chunk is closed (rosbag's default `--chunksize` of 768 KiB).
const CHUNK_THRESHOLD: usize = 768 * 1024;

/// Chunk compression of a bag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum BagCompression {
    /// Uncompressed chunks (what `rosbag record` writes by default).
    #[default]
    None,
    /// LZ4 frames (`rosbag record --lz4`).
    Lz4,
}

/// One connection of a bag being written.
#[derive(Debug, Clone)]
pub struct BagTopic {
    /// Topic name.
    pub topic: String,
    /// ROS 1 type, `pkg/Name`.
    pub msg_type: String,
    /// MD5 sum of the definition.
    pub md5sum: String,
    /// Full message definition text.
    pub message_definition: String,
    /// Latched publisher (`/tf_static`).
    pub latching: bool,
}

/// Streams messages into a ROS 1 bag; see the module docs.
pub struct BagWriter {
    file: Option<BufWriter<File>>,
    path: PathBuf,
    tmp: PathBuf,
    compression: BagCompression,
    topics: Vec<BagTopic>,
    /// Uncompressed records of the open chunk.
    chunk: Vec<u8>,
    /// Per connection in the open chunk: (time, offset in the chunk) of each message.
    chunk_index: Vec<Vec<(u64, u32)>>,
    chunk_written_conn: Vec<bool>,
    chunk_times: Option<(u64, u64)>,
    /// Per closed chunk: file position, start and end time, message count per connection.
    chunk_infos: Vec<(u64, u64, u64, Vec<(u32, u32)>)>,
    pos: u64,
}

fn field(out: &mut Vec<u8>, name: &str, value: &[u8]) {
    out.extend(((name.len() + 1 + value.len()) as u32).to_le_bytes());
    out.extend(name.as_bytes());
    out.push(b'=');
    out.extend(value);
}

fn time_bytes(ns: u64) -> [u8; 8] {
    let mut b = [0u8; 8];
    b[..4].copy_from_slice(&((ns / 1_000_000_000) as u32).to_le_bytes());
    b[4..].copy_from_slice(&((ns % 1_000_000_000) as u32).to_le_bytes());
    b
}

/// `u32 header_len, header, u32 data_len, data`.
fn record(out: &mut Vec<u8>, header: &[u8], data: &[u8]) {
    out.extend((header.len() as u32).to_le_bytes());
    out.extend(header);
    out.extend((data.len() as u32).to_le_bytes());
    out.extend(data);
}

impl BagWriter {
    /// Starts a bag at `path` (a temporary sibling until [`Self::finish`]).
    pub fn create(path: &Path, compression: BagCompression) -> Result<Self> {
        let dir = path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        fs::create_dir_all(dir).map_err(|e| RecordError::io(dir, e))?;
        let tmp = ksi_core::io::temp_path(path);
        let file = File::create(&tmp).map_err(|e| RecordError::io(&tmp, e))?;
        let mut w = Self {
            file: Some(BufWriter::new(file)),
            path: path.to_path_buf(),
            tmp,
            compression,
            topics: Vec::new(),
            chunk: Vec::new(),
            chunk_index: Vec::new(),
            chunk_written_conn: Vec::new(),
            chunk_times: None,
            chunk_infos: Vec::new(),
            pos: 0,
        };
        w.emit(MAGIC)?;
        let header = w.bag_header(0, 0, 0);
        w.emit(&header)?;
        Ok(w)
    }

    /// Adds a connection; returns its id.
    pub fn add_topic(&mut self, topic: BagTopic) -> u32 {
        self.topics.push(topic);
        self.chunk_index.push(Vec::new());
        self.chunk_written_conn.push(false);
        (self.topics.len() - 1) as u32
    }

    fn bag_header(&self, index_pos: u64, conn_count: u32, chunk_count: u32) -> Vec<u8> {
        let mut h = Vec::new();
        field(&mut h, "op", &[0x03]);
        field(&mut h, "index_pos", &index_pos.to_le_bytes());
        field(&mut h, "conn_count", &conn_count.to_le_bytes());
        field(&mut h, "chunk_count", &chunk_count.to_le_bytes());
        let pad = vec![b' '; BAG_HEADER_LEN - 8 - h.len()];
        let mut out = Vec::with_capacity(BAG_HEADER_LEN);
        record(&mut out, &h, &pad);
        out
    }

    fn connection_record(&self, conn: u32) -> Vec<u8> {
        let t = &self.topics[conn as usize];
        let mut h = Vec::new();
        field(&mut h, "op", &[0x07]);
        field(&mut h, "conn", &conn.to_le_bytes());
        field(&mut h, "topic", t.topic.as_bytes());
        let mut d = Vec::new();
        field(&mut d, "topic", t.topic.as_bytes());
        field(&mut d, "type", t.msg_type.as_bytes());
        field(&mut d, "md5sum", t.md5sum.as_bytes());
        field(&mut d, "message_definition", t.message_definition.as_bytes());
        field(&mut d, "callerid", b"/ksi_record");
        if t.latching {
            field(&mut d, "latching", b"1");
        }
        let mut out = Vec::new();
        record(&mut out, &h, &d);
        out
    }

    fn emit(&mut self, bytes: &[u8]) -> Result<()> {
        let f = self.file.as_mut().ok_or_else(|| RecordError::Ingest { path: self.path.clone(), message: "write after finish".into() })?;
        f.write_all(bytes).map_err(|e| RecordError::io(&self.tmp, e))?;
        self.pos += bytes.len() as u64;
        Ok(())
    }

    /// Appends one message on connection `conn` at record time `time_ns`.
    pub fn write(&mut self, conn: u32, time_ns: u64, data: &[u8]) -> Result<()> {
        let c = conn as usize;
        if c >= self.topics.len() {
            return Err(RecordError::Ingest { path: self.path.clone(), message: format!("connection {conn} was never added") });
        }
        if !self.chunk_written_conn[c] {
            let rec = self.connection_record(conn);
            self.chunk.extend(rec);
            self.chunk_written_conn[c] = true;
        }
        let offset = self.chunk.len() as u32;
        let mut h = Vec::new();
        field(&mut h, "op", &[0x02]);
        field(&mut h, "conn", &conn.to_le_bytes());
        field(&mut h, "time", &time_bytes(time_ns));
        record(&mut self.chunk, &h, data);
        self.chunk_index[c].push((time_ns, offset));
        self.chunk_times = Some(match self.chunk_times {
            None => (time_ns, time_ns),
            Some((a, b)) => (a.min(time_ns), b.max(time_ns)),
        });
        if self.chunk.len() >= CHUNK_THRESHOLD {
            self.close_chunk()?;
        }
        Ok(())
    }

    fn close_chunk(&mut self) -> Result<()> {
        let Some((start, end)) = self.chunk_times.take() else { return Ok(()) };
        let raw = std::mem::take(&mut self.chunk);
        let (name, data) = match self.compression {
            BagCompression::None => ("none", raw.clone()),
            BagCompression::Lz4 => {
                let mut enc = lz4::EncoderBuilder::new().build(Vec::new()).map_err(|e| RecordError::io(&self.tmp, e))?;
                enc.write_all(&raw).map_err(|e| RecordError::io(&self.tmp, e))?;
                let (out, res) = enc.finish();
                res.map_err(|e| RecordError::io(&self.tmp, e))?;
                ("lz4", out)
            }
        };
        let chunk_pos = self.pos;
        let mut h = Vec::new();
        field(&mut h, "op", &[0x05]);
        field(&mut h, "compression", name.as_bytes());
        field(&mut h, "size", &(raw.len() as u32).to_le_bytes());
        let mut out = Vec::with_capacity(data.len() + 64);
        record(&mut out, &h, &data);
        let mut counts = Vec::new();
        for (conn, entries) in self.chunk_index.iter_mut().enumerate() {
            if entries.is_empty() {
                continue;
            }
            let mut h = Vec::new();
            field(&mut h, "op", &[0x04]);
            field(&mut h, "ver", &1u32.to_le_bytes());
            field(&mut h, "conn", &(conn as u32).to_le_bytes());
            field(&mut h, "count", &(entries.len() as u32).to_le_bytes());
            let mut d = Vec::with_capacity(entries.len() * 12);
            for (t, off) in entries.iter() {
                d.extend(time_bytes(*t));
                d.extend(off.to_le_bytes());
            }
            record(&mut out, &h, &d);
            counts.push((conn as u32, entries.len() as u32));
            entries.clear();
        }
        self.chunk_written_conn.iter_mut().for_each(|w| *w = false);
        self.emit(&out)?;
        self.chunk_infos.push((chunk_pos, start, end, counts));
        Ok(())
    }

    /// Closes the last chunk, writes the index section, rewrites the bag header, fsyncs and
    /// renames the file into place.
    pub fn finish(mut self) -> Result<()> {
        self.close_chunk()?;
        let index_pos = self.pos;
        let mut out = Vec::new();
        for conn in 0..self.topics.len() as u32 {
            out.extend(self.connection_record(conn));
        }
        for (chunk_pos, start, end, counts) in &self.chunk_infos {
            let mut h = Vec::new();
            field(&mut h, "op", &[0x06]);
            field(&mut h, "ver", &1u32.to_le_bytes());
            field(&mut h, "chunk_pos", &chunk_pos.to_le_bytes());
            field(&mut h, "start_time", &time_bytes(*start));
            field(&mut h, "end_time", &time_bytes(*end));
            field(&mut h, "count", &(counts.len() as u32).to_le_bytes());
            let mut d = Vec::new();
            for (c, n) in counts {
                d.extend(c.to_le_bytes());
                d.extend(n.to_le_bytes());
            }
            record(&mut out, &h, &d);
        }
        self.emit(&out)?;
        let header = self.bag_header(index_pos, self.topics.len() as u32, self.chunk_infos.len() as u32);
        let Some(mut f) = self.file.take() else { return Ok(()) };
        let io = |e: std::io::Error| RecordError::io(&self.tmp, e);
        f.seek(SeekFrom::Start(MAGIC.len() as u64)).map_err(io)?;
        f.write_all(&header).map_err(io)?;
        let file = f.into_inner().map_err(|e| io(e.into_error()))?;
        crate::session_writer::persist(file, &self.tmp, &self.path)
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        // Not finished (or finish failed): the temporary file is removed, `path` is untouched.
        self.file.take();
        if self.tmp.exists() {
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::bag::BagFile;

    fn topic(name: &str) -> BagTopic {
        BagTopic {
            topic: name.into(),
            msg_type: "std_msgs/String".into(),
            md5sum: "992ce8a1687cec8c8bd883ec73ca41d1".into(),
            message_definition: "string data\n".into(),
            latching: name == "/b",
        }
    }

    fn read_back(path: &Path) -> Vec<(String, u64, Vec<u8>)> {
        let bag = BagFile::open(path).expect("open");
        let mut out = Vec::new();
        bag.visit(
            |_| Ok(()),
            |c, m| {
                out.push((c.topic.clone(), m.time_ns, m.data.to_vec()));
                Ok(())
            },
        )
        .expect("visit");
        out
    }

    #[test]
    fn messages_come_back_in_order_across_chunks_and_compressions() {
        let dir = tempfile::tempdir().expect("tmp");
        for compression in [BagCompression::None, BagCompression::Lz4] {
            let path = dir.path().join(format!("{compression:?}.bag"));
            let mut w = BagWriter::create(&path, compression).expect("create");
            let (a, b) = (w.add_topic(topic("/a")), w.add_topic(topic("/b")));
            let mut want = Vec::new();
            for k in 0..40u64 {
                // 40 x 100 KB spans several 768 KiB chunks.
                let data = vec![(k % 251) as u8; 100_000];
                let (conn, name) = if k % 3 == 0 { (b, "/b") } else { (a, "/a") };
                let t = 1_700_000_000_000_000_000 + k * 100_000_001;
                w.write(conn, t, &data).expect("write");
                want.push((name.to_string(), t, data));
            }
            assert!(!path.exists(), "the bag appears only at finish");
            w.finish().expect("finish");
            assert_eq!(read_back(&path), want, "{compression:?}");
            let bag = BagFile::open(&path).expect("open");
            let conns = bag.connections().expect("connections");
            assert_eq!(conns.len(), 2);
            assert!(conns[1].latching && !conns[0].latching);
            // The header record is 4096 bytes and points at the index section.
            let bytes = fs::read(&path).expect("read");
            let hlen = u32::from_le_bytes(bytes[13..17].try_into().expect("4")) as usize;
            let dlen = u32::from_le_bytes(bytes[17 + hlen..21 + hlen].try_into().expect("4")) as usize;
            assert_eq!(8 + hlen + dlen, BAG_HEADER_LEN);
            let at = bytes.windows(10).position(|w| w == b"index_pos=").expect("index_pos") + 10;
            let index_pos = u64::from_le_bytes(bytes[at..at + 8].try_into().expect("8")) as usize;
            let chunk_infos = bytes[index_pos..].windows(4).filter(|w| w == b"op=\x06").count();
            assert!(chunk_infos >= 5, "{chunk_infos} chunk infos for 4 MB");
        }
    }

    #[test]
    fn an_unfinished_bag_leaves_nothing() {
        let dir = tempfile::tempdir().expect("tmp");
        let path = dir.path().join("x.bag");
        let mut w = BagWriter::create(&path, BagCompression::None).expect("create");
        let a = w.add_topic(topic("/a"));
        w.write(a, 1, b"abc").expect("write");
        assert!(w.write(5, 1, b"abc").is_err(), "unknown connection");
        drop(w);
        assert_eq!(fs::read_dir(dir.path()).expect("dir").count(), 0);
    }
}
