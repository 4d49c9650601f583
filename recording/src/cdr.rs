//! OMG CDR, little-endian, as ROS 2 and Foxglove decode it (`cdr` message encoding): a 4-byte
//! encapsulation header, then each field in order, every primitive aligned to its own size from
//! the end of the header, fixed-size arrays without a length, strings as a 32-bit length
//! (counting the closing NUL), the bytes and a NUL.

/// The encapsulation header of little-endian plain CDR.
const HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Writes one message into a reused buffer.
pub(crate) struct CdrWriter<'a>(&'a mut Vec<u8>);

impl<'a> CdrWriter<'a> {
    /// Starts a message in `buf`, clearing what it held.
    pub(crate) fn new(buf: &'a mut Vec<u8>) -> CdrWriter<'a> {
        buf.clear();
        buf.extend_from_slice(&HEADER);
        CdrWriter(buf)
    }

    fn align(&mut self, n: usize) {
        while !(self.0.len() - HEADER.len()).is_multiple_of(n) {
            self.0.push(0);
        }
    }

    /// A `uint8`.
    pub(crate) fn u8(&mut self, v: u8) {
        self.0.push(v);
    }

    /// A `uint16`.
    pub(crate) fn u16(&mut self, v: u16) {
        self.align(2);
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    /// A `uint32`.
    pub(crate) fn u32(&mut self, v: u32) {
        self.align(4);
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    /// A `uint64`.
    pub(crate) fn u64(&mut self, v: u64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    /// A `float64`.
    pub(crate) fn f64(&mut self, v: f64) {
        self.align(8);
        self.0.extend_from_slice(&v.to_le_bytes());
    }

    /// A `string`.
    pub(crate) fn string(&mut self, s: &str) {
        self.u32(s.len() as u32 + 1);
        self.0.extend_from_slice(s.as_bytes());
        self.0.push(0);
    }
}

/// Why a message could not be read.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum CdrError {
    /// The message is not little-endian plain CDR.
    #[error("not little-endian CDR (header {0:02x?})")]
    Header([u8; 4]),
    /// The message ends before its fields do.
    #[error("the message ends at byte {0}, inside a field")]
    Short(usize),
    /// A string is not UTF-8 or lacks its NUL.
    #[error("a malformed string at byte {0}")]
    String(usize),
}

/// Reads one message's fields in order.
pub(crate) struct CdrReader<'a> {
    data: &'a [u8],
    at: usize,
}

impl<'a> CdrReader<'a> {
    /// A reader of `data`, past its header.
    pub(crate) fn new(data: &'a [u8]) -> Result<CdrReader<'a>, CdrError> {
        match data.get(..HEADER.len()) {
            Some(h) if h == HEADER => Ok(CdrReader {
                data,
                at: HEADER.len(),
            }),
            Some(h) => Err(CdrError::Header(h.try_into().expect("four bytes"))),
            None => Err(CdrError::Short(data.len())),
        }
    }

    fn take<const N: usize>(&mut self) -> Result<[u8; N], CdrError> {
        let pad = (N - (self.at - HEADER.len()) % N) % N;
        let start = self.at + pad;
        let bytes = self
            .data
            .get(start..start + N)
            .ok_or(CdrError::Short(self.data.len()))?;
        self.at = start + N;
        Ok(bytes.try_into().expect("N bytes"))
    }

    /// A `uint8`.
    pub(crate) fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take::<1>()?[0])
    }

    /// A `uint16`.
    pub(crate) fn u16(&mut self) -> Result<u16, CdrError> {
        Ok(u16::from_le_bytes(self.take()?))
    }

    /// A `uint32`.
    pub(crate) fn u32(&mut self) -> Result<u32, CdrError> {
        Ok(u32::from_le_bytes(self.take()?))
    }

    /// A `uint64`.
    pub(crate) fn u64(&mut self) -> Result<u64, CdrError> {
        Ok(u64::from_le_bytes(self.take()?))
    }

    /// A `float64`.
    pub(crate) fn f64(&mut self) -> Result<f64, CdrError> {
        Ok(f64::from_le_bytes(self.take()?))
    }

    /// A `string`.
    pub(crate) fn string(&mut self) -> Result<&'a str, CdrError> {
        let n = self.u32()? as usize;
        let start = self.at;
        let bytes = self
            .data
            .get(start..start + n)
            .ok_or(CdrError::Short(self.data.len()))?;
        self.at = start + n;
        match bytes.split_last() {
            Some((0, text)) => std::str::from_utf8(text).map_err(|_| CdrError::String(start)),
            _ => Err(CdrError::String(start)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fields_are_aligned_from_the_header_and_read_back() {
        let mut buf = Vec::new();
        let mut w = CdrWriter::new(&mut buf);
        w.u8(7);
        w.u64(0x0102_0304_0506_0708);
        w.u16(9);
        w.string("gps");
        w.f64(-0.5);
        // as a CDR decoder lays them out: u8 at 0, u64 at 8, u16 at 16, the string's length at
        // 20 and its 4 bytes at 24, the f64 at 32
        assert_eq!(buf.len(), 4 + 40);
        assert_eq!(&buf[4 + 8..4 + 16], &0x0102_0304_0506_0708u64.to_le_bytes());
        assert_eq!(&buf[4 + 20..4 + 28], b"\x04\0\0\0gps\0");
        let mut r = CdrReader::new(&buf).unwrap();
        assert_eq!(r.u8(), Ok(7));
        assert_eq!(r.u64(), Ok(0x0102_0304_0506_0708));
        assert_eq!(r.u16(), Ok(9));
        assert_eq!(r.string(), Ok("gps"));
        assert_eq!(r.f64(), Ok(-0.5));
        assert_eq!(r.u8(), Err(CdrError::Short(44)));
        assert!(matches!(
            CdrReader::new(&[1, 0, 0, 0]),
            Err(CdrError::Header(_))
        ));
    }
}
