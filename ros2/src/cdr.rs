//! Little-endian CDR (XCDR1, encapsulation `CDR_LE`), as ROS 2's Fast CDR writes it: every
//! primitive aligned to its size from the end of the 4-byte encapsulation header, strings as a
//! `u32` length counting the terminating NUL, sequences as a `u32` count, fixed arrays bare.

use thiserror::Error;

/// The encapsulation header of a little-endian CDR payload (`CDR_LE`, options 0).
pub const CDR_LE: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

#[derive(Debug, Error, PartialEq, Eq)]
pub enum CdrError {
    #[error("CDR payload of {0} bytes: shorter than its 4-byte encapsulation header")]
    NoHeader(usize),
    #[error("CDR encapsulation {0:02x?}: expected little-endian CDR (00 01 00 00)")]
    Encapsulation([u8; 2]),
    #[error("CDR payload ends at byte {at} reading {what} ({len} bytes)")]
    Short { at: usize, what: &'static str, len: usize },
    #[error("CDR string at byte {at}: {why}")]
    BadString { at: usize, why: &'static str },
}

/// Writes one message.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    pub fn new() -> Self {
        Self::with_buffer(Vec::with_capacity(256))
    }

    /// Reuses `buf` (cleared): a publisher writes every message into the same allocation.
    pub fn with_buffer(mut buf: Vec<u8>) -> Self {
        buf.clear();
        buf.extend_from_slice(&CDR_LE);
        Self { buf }
    }

    fn align(&mut self, n: usize) {
        let off = self.buf.len() - CDR_LE.len();
        let pad = (n - off % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }
    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f32(&mut self, v: f32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }
    pub fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }
    /// The length of a sequence, before its elements.
    pub fn len(&mut self, n: usize) {
        self.u32(n as u32);
    }
    pub fn bytes(&mut self, b: &[u8]) {
        self.len(b.len());
        self.buf.extend_from_slice(b);
    }

    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
    pub fn as_slice(&self) -> &[u8] {
        &self.buf
    }
}

/// Reads one message.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    body: &'a [u8],
    at: usize,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header (little-endian CDR only: what every ROS 2 RMW on a
    /// little-endian host writes).
    pub fn new(payload: &'a [u8]) -> Result<Self, CdrError> {
        if payload.len() < CDR_LE.len() {
            return Err(CdrError::NoHeader(payload.len()));
        }
        if payload[..2] != CDR_LE[..2] {
            return Err(CdrError::Encapsulation([payload[0], payload[1]]));
        }
        Ok(Self { body: &payload[CDR_LE.len()..], at: 0 })
    }

    fn take(&mut self, align: usize, len: usize, what: &'static str) -> Result<&'a [u8], CdrError> {
        let start = self.at.div_ceil(align) * align;
        let end = start.checked_add(len).filter(|&e| e <= self.body.len());
        let Some(end) = end else { return Err(CdrError::Short { at: start + 4, what, len }) };
        self.at = end;
        Ok(&self.body[start..end])
    }

    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1, 1, "u8")?[0])
    }
    pub fn bool(&mut self) -> Result<bool, CdrError> {
        Ok(self.u8()? != 0)
    }
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.take(4, 4, "u32")?.try_into().expect("4 bytes")))
    }
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        Ok(i32::from_le_bytes(self.take(4, 4, "i32")?.try_into().expect("4 bytes")))
    }
    pub fn f32(&mut self) -> Result<f32, CdrError> {
        Ok(f32::from_le_bytes(self.take(4, 4, "f32")?.try_into().expect("4 bytes")))
    }
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.take(8, 8, "f64")?.try_into().expect("8 bytes")))
    }
    pub fn string(&mut self) -> Result<String, CdrError> {
        let n = self.u32()? as usize;
        let at = self.at + 4;
        if n == 0 {
            return Err(CdrError::BadString { at, why: "length 0 (no terminating NUL)" });
        }
        let b = self.take(1, n, "string")?;
        if b[n - 1] != 0 {
            return Err(CdrError::BadString { at, why: "not NUL-terminated" });
        }
        String::from_utf8(b[..n - 1].to_vec()).map_err(|_| CdrError::BadString { at, why: "not UTF-8" })
    }
    /// A sequence's length; refused when the payload cannot hold that many elements of
    /// `min_size` bytes (a corrupt length must not allocate gigabytes).
    pub fn len(&mut self, min_size: usize) -> Result<usize, CdrError> {
        let n = self.u32()? as usize;
        if n.saturating_mul(min_size.max(1)) > self.body.len() - self.at {
            return Err(CdrError::Short { at: self.at + 4, what: "sequence", len: n });
        }
        Ok(n)
    }
    pub fn bytes(&mut self) -> Result<Vec<u8>, CdrError> {
        let n = self.len(1)?;
        Ok(self.take(1, n, "bytes")?.to_vec())
    }
    /// Bytes not read (0 for a whole message: a message may carry up to 3 bytes of padding).
    pub fn remaining(&self) -> usize {
        self.body.len() - self.at
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alignment_counts_from_after_the_header() {
        let mut w = CdrWriter::new();
        w.u8(7);
        w.f64(1.5);
        w.string("ab");
        w.u32(9);
        let b = w.finish();
        assert_eq!(&b[..4], &CDR_LE);
        assert_eq!(b[4], 7);
        assert_eq!(&b[5..12], &[0; 7], "padding to 8 from the body's start");
        assert_eq!(&b[12..20], &1.5f64.to_le_bytes());
        assert_eq!(&b[20..24], &3u32.to_le_bytes());
        assert_eq!(&b[24..27], b"ab\0");
        assert_eq!(&b[28..32], &9u32.to_le_bytes());
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!((r.u8().unwrap(), r.f64().unwrap()), (7, 1.5));
        assert_eq!(r.string().unwrap(), "ab");
        assert_eq!(r.u32().unwrap(), 9);
        assert_eq!(r.remaining(), 0);
    }

    #[test]
    fn bad_payloads_say_where() {
        assert_eq!(CdrReader::new(&[0, 1]).unwrap_err(), CdrError::NoHeader(2));
        assert_eq!(CdrReader::new(&[0, 0, 0, 0]).unwrap_err(), CdrError::Encapsulation([0, 0]));
        let mut r = CdrReader::new(&[0, 1, 0, 0, 1, 2]).unwrap();
        assert!(matches!(r.f64(), Err(CdrError::Short { what: "f64", .. })));
        let mut r = CdrReader::new(&[0, 1, 0, 0, 0xff, 0xff, 0xff, 0x7f]).unwrap();
        assert!(matches!(r.len(8), Err(CdrError::Short { what: "sequence", .. })));
    }
}
