//! The CDR encoding of ROS 2 messages (plain CDR, little-endian, the `CDR_LE`
//! encapsulation that rmw implementations and rosbag2 use): a 4-byte encapsulation
//! header, then each field at an offset aligned to its own size, counted from the end of
//! the header; strings as a `u32` length that counts a closing NUL, the bytes and the
//! NUL; sequences as a `u32` count and their elements; fixed arrays as their elements.

/// The encapsulation header of little-endian plain CDR.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Writes one message.
#[derive(Debug, Clone)]
pub struct CdrWriter {
    bytes: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::new()
    }
}

impl CdrWriter {
    /// A message with its header written.
    pub fn new() -> Self {
        Self {
            bytes: CDR_LE_HEADER.to_vec(),
        }
    }

    fn align(&mut self, size: usize) {
        let offset = self.bytes.len() - CDR_LE_HEADER.len();
        let pad = (size - offset % size) % size;
        self.bytes.resize(self.bytes.len() + pad, 0);
    }

    /// A `uint32`.
    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    /// An `int32`.
    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`.
    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.bytes.extend_from_slice(&v.to_le_bytes());
    }

    /// A `string` (no NUL inside: one is cut there).
    pub fn string(&mut self, s: &str) {
        let s = s.split('\0').next().unwrap_or_default();
        self.u32(s.len() as u32 + 1);
        self.bytes.extend_from_slice(s.as_bytes());
        self.bytes.push(0);
    }

    /// A sequence's length, before its elements.
    pub fn sequence_len(&mut self, len: usize) {
        self.u32(len as u32);
    }

    /// The encoded message.
    pub fn finish(self) -> Vec<u8> {
        self.bytes
    }
}

/// Why a message did not decode.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// Not little-endian plain CDR.
    #[error("not a CDR_LE message")]
    Header,
    /// Ends before its fields do.
    #[error("truncated")]
    Truncated,
    /// A string that is not NUL-terminated UTF-8.
    #[error("bad string")]
    String,
    /// A number the robot cannot use (NaN or infinite).
    #[error("a non-finite number")]
    NotFinite,
}

/// Reads one message (little-endian plain CDR), field by field.
#[derive(Debug, Clone)]
pub struct CdrReader<'a> {
    body: &'a [u8],
    at: usize,
}

impl<'a> CdrReader<'a> {
    /// A reader past the header of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Result<Self, CdrError> {
        match bytes.split_at_checked(CDR_LE_HEADER.len()) {
            Some((header, body)) if header[..2] == CDR_LE_HEADER[..2] => Ok(Self { body, at: 0 }),
            _ => Err(CdrError::Header),
        }
    }

    fn take(&mut self, size: usize, align: usize) -> Result<&'a [u8], CdrError> {
        let start = self.at.div_ceil(align) * align;
        let end = start.checked_add(size).ok_or(CdrError::Truncated)?;
        let bytes = self.body.get(start..end).ok_or(CdrError::Truncated)?;
        self.at = end;
        Ok(bytes)
    }

    /// A `uint32`.
    pub fn u32(&mut self) -> Result<u32, CdrError> {
        let b = self.take(4, 4)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    /// An `int32`.
    pub fn i32(&mut self) -> Result<i32, CdrError> {
        Ok(self.u32()? as i32)
    }

    /// A `float64`.
    pub fn f64(&mut self) -> Result<f64, CdrError> {
        let b = self.take(8, 8)?;
        let mut a = [0; 8];
        a.copy_from_slice(b);
        Ok(f64::from_le_bytes(a))
    }

    /// A `string`.
    pub fn string(&mut self) -> Result<&'a str, CdrError> {
        let len = self.u32()? as usize;
        let b = self.take(len, 1)?;
        match b.split_last() {
            Some((0, text)) => std::str::from_utf8(text).map_err(|_| CdrError::String),
            _ => Err(CdrError::String),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_aligned_from_the_end_of_the_header() {
        let mut w = CdrWriter::new();
        w.i32(-2);
        w.string("ab");
        w.f64(1.5);
        let b = w.finish();
        assert_eq!(&b[..4], &CDR_LE_HEADER);
        assert_eq!(&b[4..8], &(-2i32).to_le_bytes());
        assert_eq!(&b[8..12], &3u32.to_le_bytes());
        assert_eq!(&b[12..15], b"ab\0");
        // 11 bytes of body so far: five of padding to the next multiple of eight.
        assert_eq!(&b[15..20], &[0; 5]);
        assert_eq!(&b[20..28], &1.5f64.to_le_bytes());
        assert_eq!(b.len(), 28);
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!((r.i32(), r.string(), r.f64()), (Ok(-2), Ok("ab"), Ok(1.5)));
        assert_eq!(r.f64(), Err(CdrError::Truncated));
        assert_eq!(CdrReader::new(&[0, 0, 0, 0]).unwrap_err(), CdrError::Header);
        let mut cut = CdrReader::new(&b[..13]).unwrap();
        assert_eq!((cut.i32(), cut.string()), (Ok(-2), Err(CdrError::Truncated)));
    }
}
