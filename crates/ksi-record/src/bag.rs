//! Reads ROS 1 bag files (format 2.0): connections and message records, chunk by chunk.
//!
//! In: a path to a `.bag` file (read whole into memory, like [`crate::McapFile`]). Out: the
//! connections (topic, type, md5, definition) and every message record in file order
//! (connection id, record time, serialised ROS 1 bytes), uncompressed, bz2 or lz4 chunks.
//!
//! Why hand-written and not the `rosbag` crate (0.6.3, the only maintained reader on crates.io):
//! it memory-maps the file (`unsafe`, and SIGBUS if the file shrinks while read), slices the map
//! at the header's `index_pos` without a bounds check (a truncated or still-recording bag panics
//! instead of erroring) and panics on malformed index entries; it also needs the index section,
//! which an interrupted `rosbag record` never wrote. The format is small: every record is
//! `u32 header_len, header (u32 len + name=value fields, op code in field "op"), u32 data_len,
//! data`. This reader scans records linearly from the file header, so it needs no index, and
//! every length is bounds-checked: a truncated or corrupt file gives an error naming the byte
//! offset, never a panic. The index section (connection copies, chunk infos) is skipped except
//! for connections, which are merged by id.

use std::collections::BTreeMap;
use std::io::Read;
use std::path::{Path, PathBuf};

use crate::error::{RecordError, Result};

const MAGIC: &[u8] = b"#ROSBAG V2.0\n";
const OP_MSG_DATA: u8 = 0x02;
const OP_BAG_HEADER: u8 = 0x03;
const OP_INDEX_DATA: u8 = 0x04;
const OP_CHUNK: u8 = 0x05;
const OP_CHUNK_INFO: u8 = 0x06;
const OP_CONNECTION: u8 = 0x07;
/// Largest decompressed chunk accepted (guards against a corrupt `size` field).
const MAX_CHUNK: usize = 1 << 31;

/// One connection (topic + type) of a bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagConnection {
    /// Connection id used by message records.
    pub id: u32,
    /// Topic name.
    pub topic: String,
    /// Message type, ROS 1 spelling, e.g. `sensor_msgs/Image`.
    pub msg_type: String,
    /// MD5 sum of the definition.
    pub md5sum: String,
    /// Full message definition text.
    pub message_definition: String,
    /// Whether the publisher was latched.
    pub latching: bool,
}

/// A message record.
#[derive(Debug, Clone, Copy)]
pub struct BagMessage<'a> {
    /// Connection id.
    pub conn: u32,
    /// Record (receive) time, ns.
    pub time_ns: u64,
    /// Serialised ROS 1 message.
    pub data: &'a [u8],
    /// Byte offset of the record (of its chunk, for chunked records) in the file.
    pub offset: u64,
}

/// A bag file, memory-mapped.
pub struct BagFile {
    path: PathBuf,
    bytes: crate::filebytes::FileBytes,
}

fn field<'a>(fields: &'a [(String, &'a [u8])], name: &str) -> Option<&'a [u8]> {
    fields.iter().find(|(n, _)| n == name).map(|(_, v)| *v)
}

fn le_u32(b: &[u8]) -> Option<u32> {
    Some(u32::from_le_bytes(b.get(..4)?.try_into().ok()?))
}

/// A parsed record: header fields and data slice.
struct Record<'a> {
    fields: Vec<(String, &'a [u8])>,
    data: &'a [u8],
    op: u8,
}

impl BagFile {
    /// Maps the file and checks the `#ROSBAG V2.0` magic.
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = crate::filebytes::FileBytes::open(path)?;
        let f = Self { path: path.to_path_buf(), bytes };
        if !f.bytes.starts_with(MAGIC) {
            let what = if f.bytes.starts_with(b"#ROSBAG V") { "an unsupported bag version (only 2.0 is read)" } else { "not a ROS bag" };
            return Err(f.err(0, format!("{what}: the file does not start with `#ROSBAG V2.0`")));
        }
        Ok(f)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn err(&self, offset: u64, message: String) -> RecordError {
        RecordError::Bag { path: self.path.clone(), offset, message }
    }

    /// Parses the record at `pos` of `buf`; returns it and the position after it.
    fn record<'a>(&self, buf: &'a [u8], pos: usize, file_offset: u64) -> Result<(Record<'a>, usize)> {
        let at = file_offset + pos as u64;
        let trunc = |what: &str| self.err(at, format!("truncated record ({what} runs past the end of the data)"));
        let hlen = le_u32(&buf[pos.min(buf.len())..]).ok_or_else(|| trunc("header length"))? as usize;
        let hstart = pos + 4;
        let header = buf.get(hstart..hstart.checked_add(hlen).ok_or_else(|| trunc("header"))?).ok_or_else(|| trunc("header"))?;
        let dpos = hstart + hlen;
        let dlen = le_u32(buf.get(dpos..).unwrap_or(&[])).ok_or_else(|| trunc("data length"))? as usize;
        let dstart = dpos + 4;
        let data = buf.get(dstart..dstart.checked_add(dlen).ok_or_else(|| trunc("data"))?).ok_or_else(|| trunc("data"))?;
        let fields = self.fields(header, at)?;
        let op = match field(&fields, "op") {
            Some([op]) => *op,
            Some(v) => return Err(self.err(at, format!("field `op` has {} bytes, expected 1", v.len()))),
            None => return Err(self.err(at, "record header has no `op` field".into())),
        };
        Ok((Record { fields, data, op }, dstart + dlen))
    }

    fn fields<'a>(&self, mut h: &'a [u8], at: u64) -> Result<Vec<(String, &'a [u8])>> {
        let mut out = Vec::new();
        while !h.is_empty() {
            let n = le_u32(h).ok_or_else(|| self.err(at, "truncated header field length".into()))? as usize;
            let f = h.get(4..4usize.saturating_add(n)).ok_or_else(|| self.err(at, "header field runs past the header".into()))?;
            let eq = f.iter().position(|&b| b == b'=').ok_or_else(|| self.err(at, "header field without `=`".into()))?;
            let name = String::from_utf8_lossy(&f[..eq]).into_owned();
            out.push((name, &f[eq + 1..]));
            h = &h[4 + n..];
        }
        Ok(out)
    }

    fn u32_field(&self, r: &Record<'_>, name: &str, at: u64) -> Result<u32> {
        field(&r.fields, name)
            .and_then(le_u32)
            .ok_or_else(|| self.err(at, format!("record op {:#04x} lacks a 4-byte `{name}` field", r.op)))
    }

    fn connection(&self, r: &Record<'_>, at: u64) -> Result<BagConnection> {
        let id = self.u32_field(r, "conn", at)?;
        let topic = field(&r.fields, "topic").map(|v| String::from_utf8_lossy(v).into_owned()).unwrap_or_default();
        let inner = self.fields(r.data, at)?;
        let s = |n: &str| field(&inner, n).map(|v| String::from_utf8_lossy(v).into_owned()).unwrap_or_default();
        let msg_type = s("type");
        if msg_type.is_empty() {
            return Err(self.err(at, format!("connection {id} (topic `{topic}`) has no `type`")));
        }
        let inner_topic = s("topic");
        Ok(BagConnection {
            id,
            topic: if inner_topic.is_empty() { topic } else { inner_topic },
            msg_type,
            md5sum: s("md5sum"),
            message_definition: s("message_definition"),
            latching: s("latching") == "1",
        })
    }

    fn decompress(&self, r: &Record<'_>, at: u64) -> Result<Vec<u8>> {
        let comp = field(&r.fields, "compression").map(|v| String::from_utf8_lossy(v).into_owned()).unwrap_or_else(|| "none".into());
        let size = self.u32_field(r, "size", at)? as usize;
        if size > MAX_CHUNK {
            return Err(self.err(at, format!("chunk claims {size} uncompressed bytes")));
        }
        let mut out = Vec::with_capacity(size.min(64 << 20));
        let res = match comp.as_str() {
            "none" => {
                out.extend_from_slice(r.data);
                Ok(())
            }
            "bz2" => bzip2::read::BzDecoder::new(r.data).take(size as u64 + 1).read_to_end(&mut out).map(|_| ()),
            "lz4" => lz4::Decoder::new(r.data).and_then(|d| d.take(size as u64 + 1).read_to_end(&mut out)).map(|_| ()),
            other => return Err(self.err(at, format!("chunk compression `{other}` is not supported (none, bz2, lz4)"))),
        };
        res.map_err(|e| self.err(at, format!("{comp} chunk: {e}")))?;
        if out.len() != size {
            return Err(self.err(at, format!("{comp} chunk decompressed to {} bytes, header says {size}", out.len())));
        }
        Ok(out)
    }

    /// Walks every record; calls `on_conn` for each new connection and `on_msg` for each message
    /// (in file order, chunk contents expanded). Stops at the first error of either.
    pub fn visit(
        &self,
        mut on_conn: impl FnMut(&BagConnection) -> Result<()>,
        mut on_msg: impl FnMut(&BagConnection, BagMessage<'_>) -> Result<()>,
    ) -> Result<()> {
        let mut conns: BTreeMap<u32, BagConnection> = BTreeMap::new();
        let buf = &self.bytes[..];
        let mut pos = MAGIC.len();
        let mut seen_header = false;
        while pos < buf.len() {
            let at = pos as u64;
            let (r, next) = self.record(buf, pos, 0)?;
            match r.op {
                OP_BAG_HEADER => seen_header = true,
                OP_CHUNK => {
                    let data = self.decompress(&r, at)?;
                    let mut p = 0;
                    while p < data.len() {
                        // Offsets inside a chunk are reported as chunk offset + position in the
                        // decompressed data.
                        let (inner, n) = self.record(&data, p, at)?;
                        self.handle(&inner, at, &mut conns, &mut on_conn, &mut on_msg)?;
                        p = n;
                    }
                }
                _ => self.handle(&r, at, &mut conns, &mut on_conn, &mut on_msg)?,
            }
            if !seen_header {
                return Err(self.err(at, "the first record is not a bag header".into()));
            }
            pos = next;
        }
        Ok(())
    }

    fn handle(
        &self,
        r: &Record<'_>,
        at: u64,
        conns: &mut BTreeMap<u32, BagConnection>,
        on_conn: &mut impl FnMut(&BagConnection) -> Result<()>,
        on_msg: &mut impl FnMut(&BagConnection, BagMessage<'_>) -> Result<()>,
    ) -> Result<()> {
        match r.op {
            OP_CONNECTION => {
                let c = self.connection(r, at)?;
                if let std::collections::btree_map::Entry::Vacant(slot) = conns.entry(c.id) {
                    on_conn(&c)?;
                    slot.insert(c);
                }
            }
            OP_MSG_DATA => {
                let conn = self.u32_field(r, "conn", at)?;
                let t = field(&r.fields, "time")
                    .filter(|v| v.len() == 8)
                    .ok_or_else(|| self.err(at, "message lacks an 8-byte `time`".into()))?;
                let (sec, nsec) = (le_u32(t).unwrap_or(0), le_u32(&t[4..]).unwrap_or(0));
                let c = conns
                    .get(&conn)
                    .ok_or_else(|| self.err(at, format!("message on connection {conn}, which is not defined before it")))?;
                on_msg(c, BagMessage { conn, time_ns: u64::from(sec) * 1_000_000_000 + u64::from(nsec), data: r.data, offset: at })?;
            }
            OP_INDEX_DATA | OP_CHUNK_INFO | OP_BAG_HEADER => {}
            OP_CHUNK => return Err(self.err(at, "chunk nested in a chunk".into())),
            op => return Err(self.err(at, format!("unknown record op {op:#04x}"))),
        }
        Ok(())
    }

    /// All connections, sorted by id.
    pub fn connections(&self) -> Result<Vec<BagConnection>> {
        let mut v = Vec::new();
        self.visit(
            |c| {
                v.push(c.clone());
                Ok(())
            },
            |_, _| Ok(()),
        )?;
        v.sort_by_key(|c| c.id);
        Ok(v)
    }
}
