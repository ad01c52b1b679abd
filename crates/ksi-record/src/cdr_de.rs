//! A bounded serde deserializer for OMG CDR (XCDR1, "classic" CDR), the ROS 2 wire format.
//!
//! Hand-written on purpose. Encoding still goes through the `cdr` crate (well kept, and its output
//! is what ROS 2 middlewares read), but its decoder zero-fills a string's or byte vector's
//! declared length *before* checking the size bound: fuzzing found that 16 corrupt bytes make it
//! allocate and touch about 2 GB before it reports an error. This decoder checks every declared
//! length against the bytes that are actually left before it allocates anything, so the memory it
//! uses is bounded by the input size, and every error names the byte offset.
//!
//! Wire rules (XCDR1, as `rmw_fastrtps` and `rmw_cyclonedds` write them):
//! - a 4-byte encapsulation header: representation id `00 00` (big-endian) or `00 01`
//!   (little-endian), then two option bytes, ignored;
//! - primitives are aligned to their own size (8 at most), relative to the first byte after the
//!   header;
//! - strings: `u32` length including the terminating NUL, the bytes, the NUL;
//! - sequences: `u32` element count, then the elements; fixed arrays: the elements only;
//! - structs: the fields in order, no padding beyond alignment.

use std::fmt;

use serde::de::{self, DeserializeSeed, IntoDeserializer, SeqAccess, Visitor};

/// A CDR decoding error with the byte offset (from the start of the message, header included).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CdrDecodeError {
    /// Offset of the first byte of the element that failed.
    pub offset: usize,
    /// What was wrong.
    pub message: String,
}

impl fmt::Display for CdrDecodeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "at byte {}: {}", self.offset, self.message)
    }
}

impl std::error::Error for CdrDecodeError {}

impl de::Error for CdrDecodeError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        Self { offset: usize::MAX, message: msg.to_string() }
    }
}

type Result<T> = std::result::Result<T, CdrDecodeError>;

/// Decodes one CDR message with its encapsulation header. Trailing bytes are ignored: some
/// middlewares pad messages to a multiple of 4 bytes.
pub fn from_bytes<'de, T: de::Deserialize<'de>>(bytes: &'de [u8]) -> Result<T> {
    if bytes.len() < 4 {
        return Err(CdrDecodeError {
            offset: 0,
            message: format!("{} bytes is too short for the 4-byte encapsulation header", bytes.len()),
        });
    }
    let big_endian = match (bytes[0], bytes[1]) {
        (0, 0) => true,
        (0, 1) => false,
        (a, b) => {
            return Err(CdrDecodeError {
                offset: 0,
                message: format!("unsupported encapsulation {a:02x} {b:02x} (only plain CDR, 00 00 or 00 01)"),
            });
        }
    };
    let mut d = CdrDeserializer { buf: bytes, pos: 4, big_endian };
    T::deserialize(&mut d).map_err(|mut e| {
        if e.offset == usize::MAX {
            e.offset = d.pos;
        }
        e
    })
}

struct CdrDeserializer<'de> {
    buf: &'de [u8],
    pos: usize,
    big_endian: bool,
}

impl<'de> CdrDeserializer<'de> {
    fn err(&self, message: impl Into<String>) -> CdrDecodeError {
        CdrDecodeError { offset: self.pos, message: message.into() }
    }

    fn remaining(&self) -> usize {
        self.buf.len() - self.pos
    }

    fn align(&mut self, n: usize) -> Result<()> {
        let rel = self.pos - 4;
        let pad = (n - rel % n) % n;
        if pad > self.remaining() {
            return Err(self.err("message ends inside alignment padding"));
        }
        self.pos += pad;
        Ok(())
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'de [u8]> {
        if n > self.remaining() {
            return Err(self.err(format!("{what} needs {n} bytes but only {} are left", self.remaining())));
        }
        let s = &self.buf[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    fn fixed<const N: usize>(&mut self, what: &str) -> Result<[u8; N]> {
        self.align(N.min(8))?;
        let s = self.take(N, what)?;
        let mut a = [0u8; N];
        a.copy_from_slice(s);
        if self.big_endian {
            a.reverse();
        }
        Ok(a) // now little-endian
    }

    fn u32(&mut self, what: &str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.fixed::<4>(what)?))
    }

    fn string(&mut self) -> Result<&'de str> {
        let start = self.pos;
        let len = self.u32("string length")? as usize;
        if len == 0 {
            return Ok(""); // some writers send an empty string as length 0, without the NUL
        }
        let raw = self.take(len, "string")?;
        let (body, nul) = raw.split_at(len - 1);
        if nul != [0] {
            return Err(CdrDecodeError { offset: start, message: "string is not NUL-terminated".into() });
        }
        std::str::from_utf8(body).map_err(|e| CdrDecodeError { offset: start, message: format!("string is not UTF-8: {e}") })
    }
}

macro_rules! primitive {
    ($method:ident, $visit:ident, $ty:ty, $n:literal) => {
        fn $method<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
            let b = self.fixed::<$n>(stringify!($ty))?;
            visitor.$visit(<$ty>::from_le_bytes(b))
        }
    };
}

impl<'de> de::Deserializer<'de> for &mut CdrDeserializer<'de> {
    type Error = CdrDecodeError;

    fn deserialize_any<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value> {
        Err(self.err("CDR is not self-describing: the message type must name every field's type"))
    }

    fn deserialize_bool<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        match self.take(1, "bool")?[0] {
            0 => visitor.visit_bool(false),
            1 => visitor.visit_bool(true),
            b => Err(CdrDecodeError { offset: self.pos - 1, message: format!("bool byte is {b}, not 0 or 1") }),
        }
    }

    primitive!(deserialize_i8, visit_i8, i8, 1);
    primitive!(deserialize_u8, visit_u8, u8, 1);
    primitive!(deserialize_i16, visit_i16, i16, 2);
    primitive!(deserialize_u16, visit_u16, u16, 2);
    primitive!(deserialize_i32, visit_i32, i32, 4);
    primitive!(deserialize_u32, visit_u32, u32, 4);
    primitive!(deserialize_i64, visit_i64, i64, 8);
    primitive!(deserialize_u64, visit_u64, u64, 8);
    primitive!(deserialize_f32, visit_f32, f32, 4);
    primitive!(deserialize_f64, visit_f64, f64, 8);

    fn deserialize_char<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        let b = self.take(1, "char")?[0];
        visitor.visit_char(char::from(b))
    }

    fn deserialize_str<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        let s = self.string()?;
        visitor.visit_borrowed_str(s)
    }

    fn deserialize_string<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        self.deserialize_str(visitor)
    }

    fn deserialize_bytes<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        let len = self.u32("byte sequence length")? as usize;
        let b = self.take(len, "byte sequence")?;
        visitor.visit_borrowed_bytes(b)
    }

    fn deserialize_byte_buf<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        self.deserialize_bytes(visitor)
    }

    fn deserialize_option<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value> {
        Err(self.err("optional fields are not part of ROS 2 CDR messages"))
    }

    fn deserialize_unit<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        visitor.visit_unit()
    }

    fn deserialize_unit_struct<V: Visitor<'de>>(self, _name: &'static str, visitor: V) -> Result<V::Value> {
        visitor.visit_unit()
    }

    fn deserialize_newtype_struct<V: Visitor<'de>>(self, _name: &'static str, visitor: V) -> Result<V::Value> {
        visitor.visit_newtype_struct(self)
    }

    fn deserialize_seq<V: Visitor<'de>>(self, visitor: V) -> Result<V::Value> {
        let start = self.pos;
        let count = self.u32("sequence length")? as usize;
        // Every element takes at least one byte on the wire, so a count above the bytes left is
        // corrupt; rejecting it here bounds what a visitor may pre-allocate.
        if count > self.remaining() {
            return Err(CdrDecodeError {
                offset: start,
                message: format!("sequence claims {count} elements but only {} bytes are left", self.remaining()),
            });
        }
        visitor.visit_seq(Elements { de: self, left: count })
    }

    fn deserialize_tuple<V: Visitor<'de>>(self, len: usize, visitor: V) -> Result<V::Value> {
        visitor.visit_seq(Elements { de: self, left: len })
    }

    fn deserialize_tuple_struct<V: Visitor<'de>>(self, _name: &'static str, len: usize, visitor: V) -> Result<V::Value> {
        visitor.visit_seq(Elements { de: self, left: len })
    }

    fn deserialize_map<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value> {
        Err(self.err("maps are not part of ROS 2 CDR messages"))
    }

    fn deserialize_struct<V: Visitor<'de>>(self, _name: &'static str, fields: &'static [&'static str], visitor: V) -> Result<V::Value> {
        visitor.visit_seq(Elements { de: self, left: fields.len() })
    }

    fn deserialize_enum<V: Visitor<'de>>(self, _name: &'static str, _variants: &'static [&'static str], visitor: V) -> Result<V::Value> {
        let index = self.u32("enum discriminant")?;
        visitor.visit_enum(EnumAccess { de: self, index })
    }

    fn deserialize_identifier<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value> {
        Err(self.err("CDR has no field names"))
    }

    fn deserialize_ignored_any<V: Visitor<'de>>(self, _visitor: V) -> Result<V::Value> {
        Err(self.err("CDR cannot skip a value of unknown type"))
    }

    fn is_human_readable(&self) -> bool {
        false
    }
}

struct Elements<'a, 'de> {
    de: &'a mut CdrDeserializer<'de>,
    left: usize,
}

impl<'de> SeqAccess<'de> for Elements<'_, 'de> {
    type Error = CdrDecodeError;

    fn next_element_seed<T: DeserializeSeed<'de>>(&mut self, seed: T) -> Result<Option<T::Value>> {
        if self.left == 0 {
            return Ok(None);
        }
        self.left -= 1;
        seed.deserialize(&mut *self.de).map(Some)
    }

    fn size_hint(&self) -> Option<usize> {
        Some(self.left)
    }
}

struct EnumAccess<'a, 'de> {
    de: &'a mut CdrDeserializer<'de>,
    index: u32,
}

impl<'de> de::EnumAccess<'de> for EnumAccess<'_, 'de> {
    type Error = CdrDecodeError;
    type Variant = Self;

    fn variant_seed<V: DeserializeSeed<'de>>(self, seed: V) -> Result<(V::Value, Self)> {
        let v = seed.deserialize(self.index.into_deserializer())?;
        Ok((v, self))
    }
}

impl<'de> de::VariantAccess<'de> for EnumAccess<'_, 'de> {
    type Error = CdrDecodeError;

    fn unit_variant(self) -> Result<()> {
        Ok(())
    }

    fn newtype_variant_seed<T: DeserializeSeed<'de>>(self, seed: T) -> Result<T::Value> {
        seed.deserialize(&mut *self.de)
    }

    fn tuple_variant<V: Visitor<'de>>(self, len: usize, visitor: V) -> Result<V::Value> {
        visitor.visit_seq(Elements { de: self.de, left: len })
    }

    fn struct_variant<V: Visitor<'de>>(self, fields: &'static [&'static str], visitor: V) -> Result<V::Value> {
        visitor.visit_seq(Elements { de: self.de, left: fields.len() })
    }
}

#[cfg(test)]
mod tests {
    use serde::{Deserialize, Serialize};

    use super::*;

    #[derive(Debug, PartialEq, Serialize, Deserialize)]
    struct Sample {
        flag: bool,
        small: u8,
        wide: f64,
        name: String,
        values: Vec<u16>,
        fixed: (i32, i32, i32),
        empty: String,
    }

    fn sample() -> Sample {
        Sample {
            flag: true,
            small: 7,
            wide: -1.25,
            name: "base_link".into(),
            values: vec![1, 2, 65535],
            fixed: (-1, 0, 9),
            empty: String::new(),
        }
    }

    #[test]
    fn agrees_with_the_cdr_crate_in_both_byte_orders() {
        let le = cdr::serialize::<_, _, cdr::CdrLe>(&sample(), cdr::Infinite).expect("le");
        let be = cdr::serialize::<_, _, cdr::CdrBe>(&sample(), cdr::Infinite).expect("be");
        assert_eq!(&le[..2], &[0, 1]);
        assert_eq!(&be[..2], &[0, 0]);
        assert_eq!(from_bytes::<Sample>(&le).expect("decode le"), sample());
        assert_eq!(from_bytes::<Sample>(&be).expect("decode be"), sample());
    }

    #[test]
    fn huge_declared_lengths_fail_before_allocating() {
        // header, then a string claiming 4 GiB
        let mut bytes = vec![0, 1, 0, 0];
        bytes.extend_from_slice(&u32::MAX.to_le_bytes());
        bytes.extend_from_slice(b"abcd");
        let e = from_bytes::<String>(&bytes).unwrap_err();
        assert_eq!(e.offset, 8);
        assert!(e.message.contains("only 4 are left"), "{e}");
        let e = from_bytes::<Vec<u8>>(&bytes).unwrap_err();
        assert_eq!(e.offset, 4, "{e}");
        assert!(e.message.contains("sequence claims"), "{e}");
    }

    #[test]
    fn malformed_values_name_their_offset() {
        let mut bytes = cdr::serialize::<_, _, cdr::CdrLe>(&sample(), cdr::Infinite).expect("le");
        bytes[4] = 2; // bool
        let e = from_bytes::<Sample>(&bytes).unwrap_err();
        assert_eq!(e.offset, 4);
        assert!(e.message.contains("bool"));
        assert!(from_bytes::<Sample>(&[0, 1]).is_err());
        assert!(from_bytes::<Sample>(&[9, 9, 0, 0, 1]).unwrap_err().message.contains("encapsulation"));
        let ok = cdr::serialize::<_, _, cdr::CdrLe>(&sample(), cdr::Infinite).expect("le");
        for cut in 4..ok.len() - 4 {
            assert!(from_bytes::<Sample>(&ok[..cut]).is_err(), "truncated at {cut} must fail");
        }
    }
}
