//! JPEG entropy-coded-segment validator: reports the corrupt data that libjpeg warns about
//! ("Corrupt JPEG data: ...") and that the JPEG decoders in the dependency tree conceal.
//!
//! In: the bytes of one JPEG file. Out: a [`JpegReport`] (what was checked), or a
//! [`JpegCorruption`] naming the byte offset and the check that failed, e.g. `corrupt JPEG data at
//! byte 12345: 17 extraneous bytes before marker 0xD9`. It decodes no pixels: it walks the marker
//! segments and Huffman-decodes every block of every sequential scan, which is what tells a
//! scrambled frame from a clean one.
//!
//! # Why hand-written
//!
//! Measured 17 Dec 2026 (issue 17 item 6): zune-jpeg in strict mode, the decoder the ingest uses,
//! reports only 35 of 200 scrambles of 64 bytes in the entropy-coded data of a 160 x 90 JPEG,
//! and the `image` crate's default decode accepts 198 of them; OpenCV (libjpeg) warns about
//! nearly all. Looked for a maintained pure-Rust crate that reports libjpeg's corrupt-data
//! warnings: `jpeg-decoder` conceals them (its issue #169, "Corrupted JPEG does not result in
//! visible error code", is open), zune-jpeg is the 35/200 above, and `mozjpeg` wraps the C
//! library; the few newer pure-Rust decoders that carry warnings (`libjpeg-turbo-rs` 0.3,
//! `zenjpeg`, `rusty_jpeg`) are young, whole SIMD decoders. The checks below are small, need no
//! pixels and no dependency, and follow libjpeg's own rules, so they are written here.
//!
//! # What is checked
//!
//! - Markers: SOI first; DQT (precision, table id, length); DHT (class 0/1, id 0-3, at most 256
//!   codes, canonical codes that fit their lengths and are not all ones, DC symbols <= 15, as
//!   libjpeg's `jpeg_make_d_derived_tbl` refuses); one SOF; DRI; SOS (components of the frame,
//!   sequential parameters 0/63/0/0); APPn, COM and other length-prefixed segments are skipped;
//!   RSTn between segments is ignored (as libjpeg does); EOI must end the file's image.
//! - Every MCU of every scan of a sequential Huffman frame (SOF0 baseline, SOF1 extended, 8 or
//!   12 bit): interleaved scans have ceil(X/(8 Hmax)) x ceil(Y/(8 Vmax)) MCUs of Hi x Vi blocks per
//!   component, a single-component scan ceil(ceil(X Hi/Hmax)/8) x ceil(ceil(Y Vi/Vmax)/8) blocks.
//!   Each block's DC and AC codes are decoded (receive/extend bits skipped, EOB, ZRL) and fail on:
//!   a code not in the table ([`Corruption::BadHuffmanCode`]), a coefficient index past 63, a
//!   marker (or the end of the file) before the scan's MCUs are all decoded ("premature end of
//!   data segment"), whole bytes left between the end of the decoded data and the next marker
//!   ("N extraneous bytes before marker 0xXX"), a wrong or missing RSTn at each restart interval
//!   (RST0..RST7 cycling), and a Huffman table referenced but never defined.
//! - The bit reader handles byte stuffing (`FF 00`), fill bytes (`FF FF ...`) and markers, like
//!   libjpeg's `jpeg_fill_bit_buffer`.
//!
//! Not entropy-checked, with a note in [`JpegReport::entropy_checked`]: progressive (SOF2),
//! lossless, hierarchical and arithmetic-coded frames. Their scans are skipped to the next
//! marker and the marker structure (segments, EOI) is still checked. Robot cameras and ROS
//! `image_transport` emit baseline JPEG; checking progressive refinement scans needs each
//! coefficient's history, i.e. a coefficient buffer, which this check avoids.
//!
//! Like libjpeg-turbo (and zune-jpeg), a scan that uses Huffman table 0 or 1 without a DHT
//! defining it gets the standard tables of Annex K (Motion-JPEG frames from USB cameras omit
//! DHT); tables 2 and 3 must be defined.
//!
//! # Measured (tests/jpeg_check.rs, `tools/check_jpeg_corruption.py`)
//!
//! On the 200 scrambles above: this check reports 200, OpenCV 4 (libjpeg-turbo) 200, every file
//! OpenCV reports is reported here; zune-jpeg strict alone 35. The first finding differs in
//! kind where libjpeg reads on: a coefficient index past 63 (53 + 2 files) is no libjpeg warning,
//! libjpeg then reports the extraneous bytes or the premature end it causes. No false alarm on
//! 90 `image`-crate files (4:4:4, grey, 1x1 to 250x131, quality 5 to 100) and 366 `jpeg-encoder`
//! files (4:4:4, 4:2:2, 4:4:0, 4:2:0, 4:1:1, 2x4; grey, CMYK; restart intervals 1 and 3;
//! optimised tables with one scan per component; progressive).
//!
//! Extraneous bytes are counted exactly (whole bytes after the last decoded bit). libjpeg counts
//! only the bytes past its bit buffer's read-ahead (up to 7 bytes) and so stays silent about 2
//! to 7 padding bytes before EOI depending on where its buffer stands (measured on 9 files),
//! where this check reports them.
//!
//! Cost: linear in the file, a 9-bit lookup table plus a per-length `maxcode` search for longer
//! codes, no allocation per block (the tables live in the validator, about 12 KiB). About 60 MB/s
//! of entropy-coded data: 4 ms per megapixel for a 4:2:0 quality-80 frame, 11 ms for a noisy
//! 4:4:4 quality-90 one (1920 x 1080, opt-level 3), against 12 and 25 ms for the strict decode.

use std::fmt;

/// What went wrong, and at which byte. `Display`: `corrupt JPEG data at byte N: <check>`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("corrupt JPEG data at byte {offset}: {kind}")]
pub struct JpegCorruption {
    /// Byte offset in the file. For entropy-coded data it is the byte the bit reader stood at
    /// (stuffed bytes may shift it by a byte or two); for a marker check, the marker's `FF`.
    pub offset: usize,
    /// Which check failed.
    pub kind: Corruption,
}

/// A marker code, or the end of the file when `None`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Marker(pub Option<u8>);

impl fmt::Display for Marker {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.0 {
            Some(m) => write!(f, "marker 0x{m:02X}"),
            None => f.write_str("the end of the file"),
        }
    }
}

/// The check that failed.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Corruption {
    /// The file does not start with SOI (`FF D8`).
    #[error("no SOI marker at the start (not a JPEG)")]
    NotJpeg,
    /// A marker segment is malformed or runs past the end of the file.
    #[error("malformed segment of marker 0x{marker:02X}: {reason}")]
    BadSegment {
        /// Marker of the segment.
        marker: u8,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A DHT segment defines a table libjpeg refuses.
    #[error("malformed {class} Huffman table {id}: {reason}")]
    BadHuffmanTable {
        /// "DC" or "AC".
        class: &'static str,
        /// Table id.
        id: u8,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// A scan uses a Huffman table no DHT defined (ids 2 and 3; 0 and 1 default to Annex K).
    #[error("{class} Huffman table {id} referenced but never defined")]
    UndefinedHuffmanTable {
        /// "DC" or "AC".
        class: &'static str,
        /// Table id.
        id: u8,
    },
    /// A frame component uses a quantisation table no DQT defined.
    #[error("quantization table {0} referenced but never defined")]
    UndefinedQuantTable(u8),
    /// A bit sequence that is no code of the Huffman table.
    #[error("bad Huffman code")]
    BadHuffmanCode,
    /// An AC run goes past the block's 64 coefficients.
    #[error("coefficient index {0} past 63")]
    CoefficientPast63(usize),
    /// The scan's data ends (a marker, or the end of the file) before all its MCUs.
    #[error("premature end of data segment ({marker} after {decoded} of {total} MCUs)")]
    PrematureEnd {
        /// What ended the data.
        marker: Marker,
        /// MCUs completely decoded before it.
        decoded: u64,
        /// MCUs in the scan.
        total: u64,
    },
    /// Whole bytes between the end of the decoded data and the next marker.
    #[error("{count} extraneous bytes before {marker}")]
    Extraneous {
        /// Bytes not used by the decoded data.
        count: usize,
        /// The marker that follows them.
        marker: Marker,
    },
    /// At a restart interval's end, another marker than the expected RSTn.
    #[error("found {found} instead of RST{expected}")]
    WrongRestart {
        /// The marker found.
        found: Marker,
        /// n of the expected RSTn.
        expected: u8,
    },
    /// The file ends without EOI.
    #[error("no EOI marker (premature end of JPEG file)")]
    MissingEoi,
    /// Frame or scan structure libjpeg refuses (SOS before SOF, second SOF, ...).
    #[error("{0}")]
    Structure(&'static str),
}

/// What a successful check covered.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct JpegReport {
    /// The SOF marker (0xC0 baseline, 0xC1 extended, 0xC2 progressive, ...).
    pub sof: u8,
    /// Width and height from the SOF.
    pub size: (u16, u16),
    /// (component id, H, V) of each frame component.
    pub components: Vec<(u8, u8, u8)>,
    /// Scans in the file.
    pub scans: usize,
    /// Whether the scans' entropy-coded data was decoded (sequential Huffman frames); `false`
    /// for progressive, lossless, hierarchical and arithmetic frames, whose data is skipped.
    pub entropy_checked: bool,
    /// MCUs decoded, summed over the scans.
    pub mcus: u64,
    /// RSTn markers checked.
    pub restarts: u64,
}

/// Checks a whole JPEG file; see the module docs for what is checked.
pub fn check_jpeg(data: &[u8]) -> Result<JpegReport, JpegCorruption> {
    Validator::new(data).run()
}

const SOI: u8 = 0xD8;
const EOI: u8 = 0xD9;
const SOS: u8 = 0xDA;

fn err<T>(offset: usize, kind: Corruption) -> Result<T, JpegCorruption> {
    Err(JpegCorruption { offset, kind })
}

/// A decoding table: a 9-bit lookup (`len << 8 | symbol`, 0 = longer code) and, for lengths
/// 10..16, libjpeg's `maxcode` / `valoffset` search.
#[derive(Clone)]
struct Huffman {
    lookup: [u16; 1 << LOOKAHEAD],
    /// Largest code of each length (index = length), -1 when none.
    maxcode: [i32; 18],
    /// `values[code + valoffset[len]]` is the symbol of a code of length `len`.
    valoffset: [i32; 17],
    values: [u8; 256],
}

const LOOKAHEAD: u32 = 9;

impl Huffman {
    /// Builds a canonical table from the 16 counts and the symbols, refusing what libjpeg
    /// refuses.
    fn build(counts: &[u8; 16], symbols: &[u8], dc: bool) -> Result<Self, &'static str> {
        let total: usize = counts.iter().map(|&c| usize::from(c)).sum();
        if total > 256 || total != symbols.len() {
            return Err("more than 256 codes");
        }
        if dc && symbols.iter().any(|&s| s > 15) {
            return Err("a DC symbol above 15");
        }
        let mut t = Huffman { lookup: [0; 1 << LOOKAHEAD], maxcode: [-1; 18], valoffset: [0; 17], values: [0; 256] };
        t.values[..total].copy_from_slice(symbols);
        let mut code: u32 = 0;
        let mut k: usize = 0;
        for len in 1..=16u32 {
            let n = usize::from(counts[len as usize - 1]);
            if n > 0 {
                t.valoffset[len as usize] = k as i32 - code as i32;
                for _ in 0..n {
                    if len <= LOOKAHEAD {
                        let shift = LOOKAHEAD - len;
                        let entry = ((len as u16) << 8) | u16::from(symbols[k]);
                        for fill in 0..(1u32 << shift) {
                            t.lookup[((code << shift) | fill) as usize] = entry;
                        }
                    }
                    code += 1;
                    k += 1;
                }
                t.maxcode[len as usize] = code as i32 - 1;
            }
            // No code may be all ones (and none may be longer than its length allows).
            if code >= 1 << len {
                return Err("codes overflow their lengths (or a code is all ones)");
            }
            code <<= 1;
        }
        t.maxcode[17] = i32::MAX;
        Ok(t)
    }

    fn standard(dc: bool, id: u8) -> Option<Self> {
        let (counts, symbols): (&[u8; 16], &[u8]) = match (dc, id) {
            (true, 0) => (&STD_DC_LUMA_COUNTS, &STD_DC_SYMBOLS),
            (true, 1) => (&STD_DC_CHROMA_COUNTS, &STD_DC_SYMBOLS),
            (false, 0) => (&STD_AC_LUMA_COUNTS, &STD_AC_LUMA_SYMBOLS),
            (false, 1) => (&STD_AC_CHROMA_COUNTS, &STD_AC_CHROMA_SYMBOLS),
            _ => return None,
        };
        Huffman::build(counts, symbols, dc).ok()
    }
}

/// Why a block's decode stopped (mapped to a [`Corruption`] with the MCU count by the caller).
enum Stop {
    /// More bits needed than the data holds before its marker.
    NeedBits,
    BadCode,
    Past63(usize),
}

/// Bits of the entropy-coded data: right-aligned in `buf`, `nbits` valid. Stops at a marker
/// (or the end of the file) and then pads with zeros, remembering the marker.
struct BitReader<'a> {
    data: &'a [u8],
    /// Next input byte.
    pos: usize,
    buf: u64,
    nbits: u32,
    /// Offset of the marker's `FF` (or of the end) and its code, once reached. `pos` stays there.
    marker: Option<(usize, Marker)>,
}

impl<'a> BitReader<'a> {
    fn new(data: &'a [u8], pos: usize) -> Self {
        BitReader { data, pos, buf: 0, nbits: 0, marker: None }
    }

    fn refill(&mut self) {
        while self.nbits <= 56 && self.marker.is_none() {
            let Some(&b) = self.data.get(self.pos) else {
                self.marker = Some((self.pos, Marker(None)));
                return;
            };
            if b != 0xFF {
                self.pos += 1;
                self.buf = (self.buf << 8) | u64::from(b);
                self.nbits += 8;
                continue;
            }
            // FF: fill bytes FF FF ..., then 00 (a stuffed FF data byte) or a marker code.
            let mut q = self.pos + 1;
            while self.data.get(q) == Some(&0xFF) {
                q += 1;
            }
            match self.data.get(q) {
                Some(0) => {
                    self.pos = q + 1;
                    self.buf = (self.buf << 8) | 0xFF;
                    self.nbits += 8;
                }
                Some(&m) => self.marker = Some((q - 1, Marker(Some(m)))),
                None => self.marker = Some((self.data.len(), Marker(None))),
            }
        }
    }

    /// The next 16 bits, zero-padded past the marker.
    #[inline]
    fn peek16(&mut self) -> u32 {
        if self.nbits < 16 {
            self.refill();
            if self.nbits < 16 {
                return ((self.buf << (16 - self.nbits)) & 0xFFFF) as u32;
            }
        }
        ((self.buf >> (self.nbits - 16)) & 0xFFFF) as u32
    }

    #[inline]
    fn skip(&mut self, n: u32) -> Result<(), Stop> {
        if self.nbits < n {
            self.refill();
            if self.nbits < n {
                return Err(Stop::NeedBits);
            }
        }
        self.nbits -= n;
        Ok(())
    }

    #[inline]
    fn decode(&mut self, t: &Huffman) -> Result<u8, Stop> {
        let bits = self.peek16();
        let entry = t.lookup[(bits >> (16 - LOOKAHEAD)) as usize];
        if entry != 0 {
            self.skip(u32::from(entry >> 8))?;
            return Ok(entry as u8);
        }
        for len in LOOKAHEAD + 1..=16 {
            let code = (bits >> (16 - len)) as i32;
            if code <= t.maxcode[len as usize] {
                self.skip(len)?;
                return Ok(t.values[(code + t.valoffset[len as usize]) as usize]);
            }
        }
        // libjpeg needs all 16 bits before calling a code bad: short of them, the marker is
        // hit first.
        if self.nbits < 16 { Err(Stop::NeedBits) } else { Err(Stop::BadCode) }
    }

    /// Offset of the byte holding the next unread bit (ignoring stuffed zero bytes).
    fn offset(&self) -> usize {
        self.pos.saturating_sub(self.nbits.div_ceil(8) as usize)
    }

    /// Ends the entropy-coded data: drops the partial byte and returns the whole bytes left
    /// before the next marker (counted as libjpeg counts them: buffered bytes once, a stuffed
    /// `FF 00` in the input twice), the marker's offset and code.
    fn finish(&mut self) -> (usize, usize, Marker) {
        let mut count = (self.nbits / 8) as usize;
        self.nbits = 0;
        self.buf = 0;
        if let Some((off, m)) = self.marker {
            return (count, off, m);
        }
        let (more, off, m) = next_marker(self.data, self.pos);
        count += more;
        (count, off, m)
    }
}

/// Scans from `p` to the next marker like libjpeg's `next_marker`: returns the bytes passed
/// (a stuffed `FF 00` counts 2), the marker's `FF` offset and its code (`None` at the end).
fn next_marker(data: &[u8], mut p: usize) -> (usize, usize, Marker) {
    let mut count = 0;
    loop {
        while p < data.len() && data[p] != 0xFF {
            p += 1;
            count += 1;
        }
        let mut q = p + 1;
        while q < data.len() && data[q] == 0xFF {
            q += 1;
        }
        match data.get(q) {
            None => return (count, data.len(), Marker(None)),
            Some(0) => {
                count += 2;
                p = q + 1;
            }
            Some(&m) => return (count, q - 1, Marker(Some(m))),
        }
    }
}

#[derive(Clone, Copy)]
struct Component {
    id: u8,
    h: u8,
    v: u8,
    tq: u8,
}

struct Frame {
    sof: u8,
    width: u16,
    height: u16,
    components: Vec<Component>,
    hmax: u8,
    vmax: u8,
}

struct Validator<'a> {
    data: &'a [u8],
    dc: [Option<Box<Huffman>>; 4],
    ac: [Option<Box<Huffman>>; 4],
    quant: [bool; 4],
    restart_interval: u16,
    frame: Option<Frame>,
    scans: usize,
    mcus: u64,
    restarts: u64,
}

const NO_TABLE: Option<Box<Huffman>> = None;

impl<'a> Validator<'a> {
    fn new(data: &'a [u8]) -> Self {
        Validator {
            data,
            dc: [NO_TABLE; 4],
            ac: [NO_TABLE; 4],
            quant: [false; 4],
            restart_interval: 0,
            frame: None,
            scans: 0,
            mcus: 0,
            restarts: 0,
        }
    }

    fn run(mut self) -> Result<JpegReport, JpegCorruption> {
        let data = self.data;
        if data.len() < 2 || data[0] != 0xFF || data[1] != SOI {
            return err(0, Corruption::NotJpeg);
        }
        let mut pos = 2;
        loop {
            // Between segments: libjpeg skips (and warns about) bytes that are no marker.
            let (count, off, marker) = next_marker(data, pos);
            if count > 0 {
                return err(off, Corruption::Extraneous { count, marker });
            }
            let Marker(Some(m)) = marker else {
                return err(data.len(), Corruption::MissingEoi);
            };
            pos = off + 2;
            match m {
                EOI => break,
                SOI => return err(off, Corruption::Structure("a second SOI marker")),
                0xD0..=0xD7 | 0x01 => continue, // RSTn outside a scan, TEM: no parameters
                _ => {}
            }
            let seg = self.segment(off, m)?;
            pos = off + 2 + seg.len() + 2;
            match m {
                0xC4 => self.dht(off, seg)?,
                0xDB => self.dqt(off, seg)?,
                0xDD => {
                    if seg.len() != 2 {
                        return err(off, Corruption::BadSegment { marker: m, reason: "DRI length is not 4" });
                    }
                    self.restart_interval = u16::from_be_bytes([seg[0], seg[1]]);
                }
                0xC0..=0xCF if m != 0xC4 && m != 0xC8 && m != 0xCC => self.sof(off, m, seg)?,
                SOS => pos = self.sos(off, seg, pos)?,
                _ => {} // APPn, COM, DAC, DNL, JPGn, ...: skipped
            }
        }
        let Some(frame) = self.frame else {
            return err(data.len(), Corruption::Structure("EOI before any frame"));
        };
        if self.scans == 0 {
            return err(data.len(), Corruption::Structure("EOI before any scan"));
        }
        Ok(JpegReport {
            sof: frame.sof,
            size: (frame.width, frame.height),
            components: frame.components.iter().map(|c| (c.id, c.h, c.v)).collect(),
            scans: self.scans,
            entropy_checked: matches!(frame.sof, 0xC0 | 0xC1),
            mcus: self.mcus,
            restarts: self.restarts,
        })
    }

    /// The payload of the length-prefixed segment whose marker `FF m` is at `off`.
    fn segment(&self, off: usize, m: u8) -> Result<&'a [u8], JpegCorruption> {
        let data = self.data;
        let bad = |reason| err(off, Corruption::BadSegment { marker: m, reason });
        let Some(len) = data.get(off + 2..off + 4).map(|b| usize::from(u16::from_be_bytes([b[0], b[1]]))) else {
            return bad("the file ends inside its length");
        };
        if len < 2 {
            return bad("length below 2");
        }
        match data.get(off + 4..off + 2 + len) {
            Some(s) => Ok(s),
            None => bad("it runs past the end of the file"),
        }
    }

    fn dht(&mut self, off: usize, mut seg: &[u8]) -> Result<(), JpegCorruption> {
        let bad = |reason| err(off, Corruption::BadSegment { marker: 0xC4, reason });
        while !seg.is_empty() {
            if seg.len() < 17 {
                return bad("a table header is cut short");
            }
            let (class, id) = (seg[0] >> 4, seg[0] & 15);
            if class > 1 || id > 3 {
                return bad("table class above 1 or id above 3");
            }
            let mut counts = [0u8; 16];
            counts.copy_from_slice(&seg[1..17]);
            let total: usize = counts.iter().map(|&c| usize::from(c)).sum();
            let Some(symbols) = seg.get(17..17 + total) else {
                return bad("the table's symbols run past the segment");
            };
            let dc = class == 0;
            let table = Huffman::build(&counts, symbols, dc).map_err(|reason| JpegCorruption {
                offset: off,
                kind: Corruption::BadHuffmanTable { class: if dc { "DC" } else { "AC" }, id, reason },
            })?;
            let slot = if dc { &mut self.dc[usize::from(id)] } else { &mut self.ac[usize::from(id)] };
            *slot = Some(Box::new(table));
            seg = &seg[17 + total..];
        }
        Ok(())
    }

    fn dqt(&mut self, off: usize, mut seg: &[u8]) -> Result<(), JpegCorruption> {
        while !seg.is_empty() {
            let (precision, id) = (seg[0] >> 4, seg[0] & 15);
            if precision > 1 || id > 3 {
                return err(off, Corruption::BadSegment { marker: 0xDB, reason: "precision above 1 or table id above 3" });
            }
            let n = 1 + 64 * (usize::from(precision) + 1);
            if seg.len() < n {
                return err(off, Corruption::BadSegment { marker: 0xDB, reason: "a table is cut short" });
            }
            self.quant[usize::from(id)] = true;
            seg = &seg[n..];
        }
        Ok(())
    }

    fn sof(&mut self, off: usize, m: u8, seg: &[u8]) -> Result<(), JpegCorruption> {
        let bad = |reason| err(off, Corruption::BadSegment { marker: m, reason });
        if self.frame.is_some() {
            return err(off, Corruption::Structure("a second SOF marker"));
        }
        if seg.len() < 6 {
            return bad("SOF header cut short");
        }
        let (precision, height, width, n) =
            (seg[0], u16::from_be_bytes([seg[1], seg[2]]), u16::from_be_bytes([seg[3], seg[4]]), usize::from(seg[5]));
        if seg.len() != 6 + 3 * n {
            return bad("SOF length does not match its component count");
        }
        if (0xC0..=0xC2).contains(&m) && !(precision == 8 || (m != 0xC0 && precision == 12)) {
            return bad("sample precision is not 8 (or 12 for extended / progressive)");
        }
        if width == 0 || height == 0 {
            return bad("zero width or height (DNL is not supported)");
        }
        if !(1..=4).contains(&n) {
            return bad("component count is not 1 to 4");
        }
        let mut components = Vec::with_capacity(n);
        for c in seg[6..].chunks_exact(3) {
            let (h, v) = (c[1] >> 4, c[1] & 15);
            if !(1..=4).contains(&h) || !(1..=4).contains(&v) {
                return bad("sampling factor not in 1..4");
            }
            if c[2] > 3 {
                return bad("quantization table id above 3");
            }
            components.push(Component { id: c[0], h, v, tq: c[2] });
        }
        let hmax = components.iter().map(|c| c.h).max().unwrap_or(1);
        let vmax = components.iter().map(|c| c.v).max().unwrap_or(1);
        self.frame = Some(Frame { sof: m, width, height, components, hmax, vmax });
        Ok(())
    }

    /// Parses an SOS segment and checks (or, for non-sequential frames, skips) its entropy-coded
    /// data, which starts at `pos`. Returns where the next marker starts.
    fn sos(&mut self, off: usize, seg: &[u8], pos: usize) -> Result<usize, JpegCorruption> {
        let bad = |reason| err(off, Corruption::BadSegment { marker: SOS, reason });
        let Some(frame) = &self.frame else {
            return err(off, Corruption::Structure("SOS before any SOF"));
        };
        let (sof, w, h) = (frame.sof, usize::from(frame.width), usize::from(frame.height));
        let (hmax, vmax) = (usize::from(frame.hmax), usize::from(frame.vmax));
        let components = frame.components.clone();
        self.scans += 1;
        let n = usize::from(*seg.first().unwrap_or(&0));
        if !(1..=4).contains(&n) || seg.len() != 1 + 2 * n + 3 {
            return bad("SOS length does not match its component count (1 to 4)");
        }
        if let Some(c) = components.iter().find(|c| !self.quant[usize::from(c.tq)]) {
            return err(off, Corruption::UndefinedQuantTable(c.tq));
        }
        if !matches!(sof, 0xC0 | 0xC1) {
            // Progressive, lossless, hierarchical, arithmetic: skip the data (RSTn included).
            let mut p = pos;
            loop {
                let (_, moff, m) = next_marker(self.data, p);
                match m.0 {
                    Some(0xD0..=0xD7) => p = moff + 2,
                    _ => return Ok(moff),
                }
            }
        }
        let (ss, se, ah_al) = (seg[1 + 2 * n], seg[2 + 2 * n], seg[3 + 2 * n]);
        if (ss, se, ah_al) != (0, 63, 0) {
            return bad("invalid SOS parameters for sequential JPEG (Ss, Se, Ah/Al not 0, 63, 0)");
        }
        // Blocks of one MCU: (DC table, AC table), at most 10.
        let mut blocks = [(0u8, 0u8); 10];
        let mut nblocks = 0;
        let mut used = [false; 4];
        let mut first = components[0];
        for sel in seg[1..1 + 2 * n].chunks_exact(2) {
            let Some(ci) = components.iter().position(|c| c.id == sel[0]) else {
                return bad("a scan component is not in the frame");
            };
            if used[ci] {
                return bad("a component appears twice in the scan");
            }
            used[ci] = true;
            let (td, ta) = (sel[1] >> 4, sel[1] & 15);
            if td > 3 || ta > 3 {
                return bad("Huffman table id above 3");
            }
            for (dc, id) in [(true, td), (false, ta)] {
                let slot = if dc { &mut self.dc[usize::from(id)] } else { &mut self.ac[usize::from(id)] };
                if slot.is_none() {
                    let Some(t) = Huffman::standard(dc, id) else {
                        return err(off, Corruption::UndefinedHuffmanTable { class: if dc { "DC" } else { "AC" }, id });
                    };
                    *slot = Some(Box::new(t));
                }
            }
            let c = components[ci];
            if nblocks == 0 {
                first = c;
            }
            let per_mcu = if n == 1 { 1 } else { usize::from(c.h) * usize::from(c.v) };
            if nblocks + per_mcu > blocks.len() {
                return bad("more than 10 blocks per MCU");
            }
            blocks[nblocks..nblocks + per_mcu].fill((td, ta));
            nblocks += per_mcu;
        }
        let (mcus_x, mcus_y) = if n == 1 {
            // A single-component scan is non-interleaved: one block per MCU, the component's
            // own size in blocks.
            ((w * usize::from(first.h)).div_ceil(hmax).div_ceil(8), (h * usize::from(first.v)).div_ceil(vmax).div_ceil(8))
        } else {
            (w.div_ceil(8 * hmax), h.div_ceil(8 * vmax))
        };
        self.entropy(pos, &blocks[..nblocks], (mcus_x * mcus_y) as u64)
    }

    /// Decodes `total` MCUs of `blocks` from `pos`, with the restart interval in force.
    fn entropy(&mut self, pos: usize, blocks: &[(u8, u8)], total: u64) -> Result<usize, JpegCorruption> {
        // `sos` made the tables present; take references once, outside the loop.
        let mut tables: [Option<(&Huffman, &Huffman)>; 10] = [None; 10];
        for (slot, &(td, ta)) in tables.iter_mut().zip(blocks) {
            *slot = self.dc[usize::from(td)].as_deref().zip(self.ac[usize::from(ta)].as_deref());
        }
        let tables = &tables[..blocks.len()];
        let interval = u64::from(self.restart_interval);
        let mut r = BitReader::new(self.data, pos);
        let mut next_rst = 0u8;
        let mut restarts = 0;
        for mcu in 0..total {
            if interval > 0 && mcu > 0 && mcu % interval == 0 {
                let (count, moff, m) = r.finish();
                if count > 0 {
                    return err(moff, Corruption::Extraneous { count, marker: m });
                }
                if m.0 != Some(0xD0 + next_rst) {
                    return err(moff, Corruption::WrongRestart { found: m, expected: next_rst });
                }
                r = BitReader::new(self.data, moff + 2);
                next_rst = (next_rst + 1) & 7;
                restarts += 1;
            }
            for &t in tables {
                let Some((dc, ac)) = t else {
                    return err(pos, Corruption::Structure("Huffman table missing at scan start"));
                };
                if let Err(stop) = block(&mut r, dc, ac) {
                    let kind = match stop {
                        Stop::NeedBits => {
                            let (moff, m) = r.marker.unwrap_or((r.pos, Marker(None)));
                            return err(moff, Corruption::PrematureEnd { marker: m, decoded: mcu, total });
                        }
                        Stop::BadCode => Corruption::BadHuffmanCode,
                        Stop::Past63(k) => Corruption::CoefficientPast63(k),
                    };
                    return err(r.offset(), kind);
                }
            }
        }
        let (count, moff, m) = r.finish();
        if count > 0 {
            return err(moff, Corruption::Extraneous { count, marker: m });
        }
        if m.0.is_none() {
            return err(moff, Corruption::MissingEoi);
        }
        self.mcus += total;
        self.restarts += restarts;
        Ok(moff)
    }
}

/// Decodes one block's DC and AC codes, skipping the magnitude bits.
#[inline]
fn block(r: &mut BitReader, dc: &Huffman, ac: &Huffman) -> Result<(), Stop> {
    let s = r.decode(dc)?;
    if s > 0 {
        r.skip(u32::from(s))?;
    }
    let mut k = 1usize;
    while k < 64 {
        let rs = r.decode(ac)?;
        let (run, size) = (usize::from(rs >> 4), u32::from(rs & 15));
        if size == 0 {
            if run != 15 {
                return Ok(()); // EOB
            }
            k += 16; // ZRL: 16 zeros
            if k > 64 {
                return Err(Stop::Past63(k - 1));
            }
            continue;
        }
        k += run;
        if k > 63 {
            return Err(Stop::Past63(k));
        }
        r.skip(size)?;
        k += 1;
    }
    Ok(())
}

// Annex K tables (K.3 to K.6), for scans whose tables 0 and 1 no DHT defined.
const STD_DC_LUMA_COUNTS: [u8; 16] = [0, 1, 5, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0, 0, 0];
const STD_DC_CHROMA_COUNTS: [u8; 16] = [0, 3, 1, 1, 1, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0, 0];
const STD_DC_SYMBOLS: [u8; 12] = [0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11];
const STD_AC_LUMA_COUNTS: [u8; 16] = [0, 2, 1, 3, 3, 2, 4, 3, 5, 5, 4, 4, 0, 0, 1, 0x7D];
#[rustfmt::skip]
const STD_AC_LUMA_SYMBOLS: [u8; 162] = [
    0x01, 0x02, 0x03, 0x00, 0x04, 0x11, 0x05, 0x12, 0x21, 0x31, 0x41, 0x06, 0x13, 0x51, 0x61, 0x07,
    0x22, 0x71, 0x14, 0x32, 0x81, 0x91, 0xA1, 0x08, 0x23, 0x42, 0xB1, 0xC1, 0x15, 0x52, 0xD1, 0xF0,
    0x24, 0x33, 0x62, 0x72, 0x82, 0x09, 0x0A, 0x16, 0x17, 0x18, 0x19, 0x1A, 0x25, 0x26, 0x27, 0x28,
    0x29, 0x2A, 0x34, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3A, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48, 0x49,
    0x4A, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5A, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68, 0x69,
    0x6A, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7A, 0x83, 0x84, 0x85, 0x86, 0x87, 0x88, 0x89,
    0x8A, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9A, 0xA2, 0xA3, 0xA4, 0xA5, 0xA6, 0xA7,
    0xA8, 0xA9, 0xAA, 0xB2, 0xB3, 0xB4, 0xB5, 0xB6, 0xB7, 0xB8, 0xB9, 0xBA, 0xC2, 0xC3, 0xC4, 0xC5,
    0xC6, 0xC7, 0xC8, 0xC9, 0xCA, 0xD2, 0xD3, 0xD4, 0xD5, 0xD6, 0xD7, 0xD8, 0xD9, 0xDA, 0xE1, 0xE2,
    0xE3, 0xE4, 0xE5, 0xE6, 0xE7, 0xE8, 0xE9, 0xEA, 0xF1, 0xF2, 0xF3, 0xF4, 0xF5, 0xF6, 0xF7, 0xF8,
    0xF9, 0xFA,
];
const STD_AC_CHROMA_COUNTS: [u8; 16] = [0, 2, 1, 2, 4, 4, 3, 4, 7, 5, 4, 4, 0, 1, 2, 0x77];
#[rustfmt::skip]
const STD_AC_CHROMA_SYMBOLS: [u8; 162] = [
    0x00, 0x01, 0x02, 0x03, 0x11, 0x04, 0x05, 0x21, 0x31, 0x06, 0x12, 0x41, 0x51, 0x07, 0x61, 0x71,
    0x13, 0x22, 0x32, 0x81, 0x08, 0x14, 0x42, 0x91, 0xA1, 0xB1, 0xC1, 0x09, 0x23, 0x33, 0x52, 0xF0,
    0x15, 0x62, 0x72, 0xD1, 0x0A, 0x16, 0x24, 0x34, 0xE1, 0x25, 0xF1, 0x17, 0x18, 0x19, 0x1A, 0x26,
    0x27, 0x28, 0x29, 0x2A, 0x35, 0x36, 0x37, 0x38, 0x39, 0x3A, 0x43, 0x44, 0x45, 0x46, 0x47, 0x48,
    0x49, 0x4A, 0x53, 0x54, 0x55, 0x56, 0x57, 0x58, 0x59, 0x5A, 0x63, 0x64, 0x65, 0x66, 0x67, 0x68,
    0x69, 0x6A, 0x73, 0x74, 0x75, 0x76, 0x77, 0x78, 0x79, 0x7A, 0x82, 0x83, 0x84, 0x85, 0x86, 0x87,
    0x88, 0x89, 0x8A, 0x92, 0x93, 0x94, 0x95, 0x96, 0x97, 0x98, 0x99, 0x9A, 0xA2, 0xA3, 0xA4, 0xA5,
    0xA6, 0xA7, 0xA8, 0xA9, 0xAA, 0xB2, 0xB3, 0xB4, 0xB5, 0xB6, 0xB7, 0xB8, 0xB9, 0xBA, 0xC2, 0xC3,
    0xC4, 0xC5, 0xC6, 0xC7, 0xC8, 0xC9, 0xCA, 0xD2, 0xD3, 0xD4, 0xD5, 0xD6, 0xD7, 0xD8, 0xD9, 0xDA,
    0xE2, 0xE3, 0xE4, 0xE5, 0xE6, 0xE7, 0xE8, 0xE9, 0xEA, 0xF2, 0xF3, 0xF4, 0xF5, 0xF6, 0xF7, 0xF8,
    0xF9, 0xFA,
];

#[cfg(test)]
mod tests {
    use super::*;

    /// A hand-made greyscale baseline JPEG of `w` x 8 pixels (one block per 8 columns) whose
    /// tables are tiny: DC `0` -> category 0; AC `0` -> EOB, `10` -> run 15 / size 1. So a block
    /// of a flat image is the two bits `00`.
    fn tiny(w: u16, dri: Option<u16>, dc_table: u8, scan: &[u8]) -> Vec<u8> {
        let mut f = vec![0xFF, 0xD8];
        f.extend_from_slice(&[0xFF, 0xDB, 0x00, 0x43, 0x00]);
        f.extend_from_slice(&[1; 64]);
        f.extend_from_slice(&[0xFF, 0xC0, 0x00, 0x0B, 8, 0x00, 0x08]);
        f.extend_from_slice(&w.to_be_bytes());
        f.extend_from_slice(&[1, 1, 0x11, 0]);
        // DHT: DC table 0 (one code of length 1), AC table 0 (lengths 1 and 2).
        f.extend_from_slice(&[0xFF, 0xC4, 0x00, 0x14, 0x00, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x00]);
        f.extend_from_slice(&[0xFF, 0xC4, 0x00, 0x15, 0x10, 1, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x00, 0xF1]);
        if let Some(ri) = dri {
            f.extend_from_slice(&[0xFF, 0xDD, 0x00, 0x04]);
            f.extend_from_slice(&ri.to_be_bytes());
        }
        f.extend_from_slice(&[0xFF, 0xDA, 0x00, 0x08, 1, 1, dc_table << 4, 0, 63, 0]);
        f.extend_from_slice(scan);
        f
    }

    fn with_eoi(mut f: Vec<u8>) -> Vec<u8> {
        f.extend_from_slice(&[0xFF, 0xD9]);
        f
    }

    fn kind(data: &[u8]) -> Corruption {
        check_jpeg(data).expect_err("corrupt").kind
    }

    #[test]
    fn hand_made_files_pass_with_fill_bytes_runs_and_restarts() {
        // One block: `00` + padding ones.
        let r = check_jpeg(&with_eoi(tiny(8, None, 0, &[0x3F]))).expect("valid");
        assert_eq!((r.sof, r.size, r.scans, r.mcus, r.restarts, r.entropy_checked), (0xC0, (8, 8), 1, 1, 0, true));
        // Two blocks in one byte; fill bytes before EOI.
        let r = check_jpeg(&with_eoi(tiny(16, None, 0, &[0x0F, 0xFF, 0xFF]))).expect("fill bytes before a marker");
        assert_eq!(r.mcus, 2);
        // Restart interval 1: RST0 between the two blocks, then RST1 would follow a third.
        let r = check_jpeg(&with_eoi(tiny(24, Some(1), 0, &[0x3F, 0xFF, 0xD0, 0x3F, 0xFF, 0xFF, 0xD1, 0x3F]))).expect("restarts");
        assert_eq!((r.mcus, r.restarts), (3, 2));
        // DC `0`, then (15,1) three times (code `10`, value bit `1`: k = 16, 32, 48), then EOB
        // `0`, then padding: 0 101 101 101 0 11111.
        let r = check_jpeg(&with_eoi(tiny(8, None, 0, &[0b0101_1011, 0b0101_1111]))).expect("runs up to 48");
        assert_eq!(r.mcus, 1);
    }

    #[test]
    fn a_bad_huffman_code_is_reported() {
        // DC table 0 has only the code `0`: sixteen one bits (stuffed FF 00 FF 00) are no code.
        let f = with_eoi(tiny(8, None, 0, &[0xFF, 0x00, 0xFF, 0x00, 0xFF, 0x00]));
        let e = check_jpeg(&f).expect_err("bad code");
        assert_eq!(e.kind, Corruption::BadHuffmanCode);
        assert!(e.to_string().starts_with("corrupt JPEG data at byte ") && e.to_string().ends_with(": bad Huffman code"), "{e}");
    }

    #[test]
    fn a_coefficient_past_63_is_reported() {
        // DC `0`, then (15,1) four times: the fourth run starts at 49 and lands on 64.
        let f = with_eoi(tiny(8, None, 0, &[0b0101_1011, 0b0110_1111]));
        assert_eq!(kind(&f), Corruption::CoefficientPast63(64));
    }

    #[test]
    fn extraneous_bytes_before_eoi_are_counted() {
        let f = with_eoi(tiny(8, None, 0, &[0x3F, 0x12, 0x34, 0x56]));
        let e = check_jpeg(&f).expect_err("extraneous");
        assert_eq!(e.kind, Corruption::Extraneous { count: 3, marker: Marker(Some(0xD9)) });
        assert_eq!(e.offset, f.len() - 2, "the offset names the marker");
        assert!(e.to_string().ends_with(": 3 extraneous bytes before marker 0xD9"), "{e}");
    }

    #[test]
    fn a_wrong_or_missing_restart_marker_is_reported() {
        let e = check_jpeg(&with_eoi(tiny(16, Some(1), 0, &[0x3F, 0xFF, 0xD1, 0x3F]))).expect_err("wrong RST");
        assert_eq!(e.kind, Corruption::WrongRestart { found: Marker(Some(0xD1)), expected: 0 });
        assert!(e.to_string().ends_with("found marker 0xD1 instead of RST0"), "{e}");
        // The RSTn cycle: RST0, RST1, then RST2 expected, RST0 found.
        let f = with_eoi(tiny(32, Some(1), 0, &[0x3F, 0xFF, 0xD0, 0x3F, 0xFF, 0xD1, 0x3F, 0xFF, 0xD0, 0x3F]));
        assert_eq!(kind(&f), Corruption::WrongRestart { found: Marker(Some(0xD0)), expected: 2 });
        // No RST at all: the interval ends at EOI.
        let f = with_eoi(tiny(16, Some(1), 0, &[0x3F]));
        assert_eq!(kind(&f), Corruption::WrongRestart { found: Marker(Some(0xD9)), expected: 0 });
    }

    #[test]
    fn a_missing_eoi_is_reported() {
        assert_eq!(kind(&tiny(8, None, 0, &[0x3F])), Corruption::MissingEoi);
        let e = check_jpeg(&tiny(8, None, 0, &[0x3F])).expect_err("no EOI");
        assert!(e.to_string().ends_with("no EOI marker (premature end of JPEG file)"), "{e}");
    }

    #[test]
    fn a_marker_in_the_middle_of_the_scan_is_a_premature_end() {
        // Two blocks, but the data stops after the first at an RST5 marker.
        let f = with_eoi(tiny(16, None, 0, &[0x3F, 0xFF, 0xD5, 0x0F]));
        let e = check_jpeg(&f).expect_err("premature");
        assert_eq!(e.kind, Corruption::PrematureEnd { marker: Marker(Some(0xD5)), decoded: 1, total: 2 });
        assert_eq!(e.offset, f.iter().position(|&b| b == 0xD5).expect("marker") - 1);
        assert!(e.to_string().contains("premature end of data segment (marker 0xD5 after 1 of 2 MCUs)"), "{e}");
        // The end of the file in the middle of the scan.
        let e = check_jpeg(&tiny(16, None, 0, &[0x3F])).expect_err("truncated");
        assert_eq!(e.kind, Corruption::PrematureEnd { marker: Marker(None), decoded: 1, total: 2 });
    }

    #[test]
    fn undefined_and_malformed_tables_are_reported() {
        let f = with_eoi(tiny(8, None, 2, &[0x3F]));
        assert_eq!(kind(&f), Corruption::UndefinedHuffmanTable { class: "DC", id: 2 });
        // AC table 0 with two codes of length 1: the second is all ones, which libjpeg refuses.
        let mut f = with_eoi(tiny(8, None, 0, &[0x3F]));
        let dht: Vec<usize> = f.windows(2).enumerate().filter(|(_, w)| *w == [0xFF, 0xC4]).map(|(i, _)| i).collect();
        f[dht[1] + 5] = 2;
        f[dht[1] + 6] = 0;
        let e = check_jpeg(&f).expect_err("bad table");
        assert!(matches!(e.kind, Corruption::BadHuffmanTable { class: "AC", id: 0, .. }), "{e}");
        // Table class 2.
        let mut f = with_eoi(tiny(8, None, 0, &[0x3F]));
        f[dht[0] + 4] = 0x20;
        assert!(matches!(kind(&f), Corruption::BadSegment { marker: 0xC4, .. }));
    }

    #[test]
    fn standard_tables_stand_in_for_missing_dht_0_and_1() {
        // Motion-JPEG frames carry no DHT: an image-crate JPEG with its DHT segments removed.
        let rgb: Vec<u8> = (0..24 * 16 * 3).map(|i| (i * 7 % 251) as u8).collect();
        let mut jpg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpg, 80)
            .encode(&rgb, 24, 16, image::ExtendedColorType::Rgb8)
            .expect("encode");
        let mut stripped = jpg[..2].to_vec();
        let mut p = 2;
        while jpg[p + 1] != 0xDA {
            let end = p + 2 + usize::from(u16::from_be_bytes([jpg[p + 2], jpg[p + 3]]));
            if jpg[p + 1] != 0xC4 {
                stripped.extend_from_slice(&jpg[p..end]);
            }
            p = end;
        }
        stripped.extend_from_slice(&jpg[p..]);
        assert!(stripped.len() < jpg.len());
        assert_eq!(check_jpeg(&stripped).expect("Annex K tables").mcus, 3 * 2);
    }

    /// An image-crate JPEG of `w` x `h` with texture, and the byte range of its scan data.
    fn real_jpeg(w: u32, h: u32) -> (Vec<u8>, std::ops::Range<usize>) {
        let mut s = 1u32;
        let rgb: Vec<u8> = (0..w * h * 3)
            .map(|i| {
                s ^= s << 13;
                s ^= s >> 17;
                s ^= s << 5;
                ((i / 3 % w / 6 % 2) as u8 * 100).saturating_add((s & 63) as u8)
            })
            .collect();
        let mut jpg = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpg, 85)
            .encode(&rgb, w, h, image::ExtendedColorType::Rgb8)
            .expect("encode");
        let sos = jpg.windows(2).position(|x| x == [0xFF, 0xDA]).expect("SOS");
        let start = sos + 2 + usize::from(u16::from_be_bytes([jpg[sos + 2], jpg[sos + 3]]));
        let end = jpg.len() - 2;
        (jpg, start..end)
    }

    #[test]
    fn real_files_with_fill_bytes_pass_and_with_inserted_bytes_fail() {
        let (jpg, scan) = real_jpeg(96, 64);
        let ok = check_jpeg(&jpg).expect("clean");
        assert_eq!(ok.mcus, 12 * 8);
        // Every stuffed FF 00 written as FF FF 00 (a fill byte, then the stuffed byte).
        let mut filled = jpg[..scan.start].to_vec();
        let mut stuffed = 0;
        for (i, &b) in jpg[scan.clone()].iter().enumerate() {
            filled.push(b);
            if b == 0xFF && jpg[scan.start + i + 1] == 0 {
                filled.push(0xFF);
                stuffed += 1;
            }
        }
        filled.extend_from_slice(&jpg[scan.end..]);
        assert!(stuffed > 0, "the test image has stuffed bytes");
        assert_eq!(check_jpeg(&filled).expect("fill bytes are not data").mcus, ok.mcus);
        // Five bytes inserted before EOI.
        let mut extra = jpg[..scan.end].to_vec();
        extra.extend_from_slice(&[1, 2, 3, 4, 5, 0xFF, 0xD9]);
        let e = check_jpeg(&extra).expect_err("extraneous");
        assert_eq!(e.kind, Corruption::Extraneous { count: 5, marker: Marker(Some(0xD9)) });
        // A marker in the middle of the scan.
        let mid = scan.start + scan.len() / 2;
        let mut cut = jpg[..mid].to_vec();
        cut.extend_from_slice(&[0xFF, 0xD9]);
        assert!(matches!(kind(&cut), Corruption::PrematureEnd { marker: Marker(Some(0xD9)), .. }), "{:?}", kind(&cut));
        // Bytes between segments.
        let mut junk = jpg.clone();
        junk.insert(2, 0x00);
        assert!(matches!(kind(&junk), Corruption::Extraneous { count: 1, .. }));
        assert_eq!(kind(b"not a jpeg"), Corruption::NotJpeg);
    }
}
