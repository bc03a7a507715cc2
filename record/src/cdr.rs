//! The little-endian CDR encoding (ROS 2's, XCDR1 plain) of every recorded message, and the
//! ros2msg schema text that describes it, so Foxglove and Lichtblick decode hawkeye's own
//! messages as well as the images.
//!
//! A message is a 4-byte encapsulation header (`00 01 00 00`: CDR, little endian) followed by
//! its fields in order, each primitive aligned to its own size counted from the end of the
//! header. Fixed arrays are their elements back to back (no length); sequences (`uint8[]`) and
//! strings carry a `uint32` length first (a string's counts its closing NUL).

/// The encapsulation header of a little-endian CDR message.
pub const CDR_LE: [u8; 4] = [0, 1, 0, 0];

/// Why bytes could not be decoded as a message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    /// The bytes end before the message does.
    #[error("message ends after {0} bytes, before its last field")]
    Short(usize),
    /// The encapsulation header is not little-endian CDR.
    #[error("encapsulation header {0:02x?} is not little-endian CDR (00 01 00 00)")]
    Encapsulation([u8; 4]),
    /// A string is not UTF-8 or lacks its NUL.
    #[error("a string field is not NUL-terminated UTF-8")]
    BadString,
}

/// Builds one CDR message.
#[derive(Debug, Default)]
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl CdrWriter {
    /// An empty message (the encapsulation header only).
    pub fn new() -> Self {
        Self::with_capacity(64)
    }

    /// An empty message with room for `n` bytes.
    pub fn with_capacity(n: usize) -> Self {
        let mut buf = Vec::with_capacity(n + 4);
        buf.extend_from_slice(&CDR_LE);
        CdrWriter { buf }
    }

    fn align(&mut self, n: usize) {
        while !(self.buf.len() - 4).is_multiple_of(n) {
            self.buf.push(0);
        }
    }

    /// Appends a primitive's little-endian bytes, aligned to their size.
    pub fn prim<const N: usize>(&mut self, bytes: [u8; N]) {
        self.align(N);
        self.buf.extend_from_slice(&bytes);
    }

    /// Appends a `uint8[]` sequence.
    pub fn bytes(&mut self, data: &[u8]) {
        self.prim((data.len() as u32).to_le_bytes());
        self.buf.extend_from_slice(data);
    }

    /// Appends a string.
    pub fn string(&mut self, s: &str) {
        self.prim((s.len() as u32 + 1).to_le_bytes());
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// The encoded message.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads one CDR message.
#[derive(Debug)]
pub struct CdrReader<'a> {
    buf: &'a [u8],
    pos: usize,
}

impl<'a> CdrReader<'a> {
    /// A reader of `buf`, checking its encapsulation header.
    ///
    /// # Errors
    /// The header is missing or not little-endian CDR.
    pub fn new(buf: &'a [u8]) -> Result<Self, DecodeError> {
        let head: [u8; 4] = buf
            .get(..4)
            .and_then(|h| h.try_into().ok())
            .ok_or(DecodeError::Short(buf.len()))?;
        if head != CDR_LE {
            return Err(DecodeError::Encapsulation(head));
        }
        Ok(CdrReader { buf, pos: 4 })
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8], DecodeError> {
        let s = self
            .buf
            .get(self.pos..self.pos + n)
            .ok_or(DecodeError::Short(self.buf.len()))?;
        self.pos += n;
        Ok(s)
    }

    /// Reads a primitive's little-endian bytes, aligned to their size.
    ///
    /// # Errors
    /// The message ends first.
    pub fn prim<const N: usize>(&mut self) -> Result<[u8; N], DecodeError> {
        while !(self.pos - 4).is_multiple_of(N) {
            self.pos += 1;
        }
        let s = self.take(N)?;
        Ok(s.try_into().expect("N bytes"))
    }

    /// Reads a `uint8[]` sequence.
    ///
    /// # Errors
    /// The message ends first.
    pub fn bytes(&mut self) -> Result<&'a [u8], DecodeError> {
        let n = u32::from_le_bytes(self.prim()?) as usize;
        self.take(n)
    }

    /// Reads a string.
    ///
    /// # Errors
    /// The message ends first, or the string is not NUL-terminated UTF-8.
    pub fn string(&mut self) -> Result<&'a str, DecodeError> {
        let n = u32::from_le_bytes(self.prim()?) as usize;
        let s = self.take(n)?;
        match s.split_last() {
            Some((0, text)) => std::str::from_utf8(text).map_err(|_| DecodeError::BadString),
            _ => Err(DecodeError::BadString),
        }
    }
}

/// A value with a fixed CDR layout and a ros2msg field type.
pub trait Cdr: Sized + Copy + Default {
    /// ros2msg type of one element (`float32`, `hawkeye_msgs/Armor`).
    const ROS_TYPE: &'static str;
    /// Elements of [`Cdr::ROS_TYPE`] it takes: 1, or the flattened length of an array.
    const COUNT: usize = 1;
    /// Appends the value.
    fn put(&self, w: &mut CdrWriter);
    /// Reads the value.
    ///
    /// # Errors
    /// The message ends first.
    fn get(r: &mut CdrReader<'_>) -> Result<Self, DecodeError>;
}

macro_rules! prim {
    ($t:ty, $ros:literal) => {
        impl Cdr for $t {
            const ROS_TYPE: &'static str = $ros;
            fn put(&self, w: &mut CdrWriter) {
                w.prim(self.to_le_bytes());
            }
            fn get(r: &mut CdrReader<'_>) -> Result<Self, DecodeError> {
                Ok(<$t>::from_le_bytes(r.prim()?))
            }
        }
    };
}
prim!(u8, "uint8");
prim!(u32, "uint32");
prim!(u64, "uint64");
prim!(f32, "float32");
prim!(f64, "float64");

impl<T: Cdr, const N: usize> Cdr for [T; N]
where
    [T; N]: Default,
{
    const ROS_TYPE: &'static str = T::ROS_TYPE;
    const COUNT: usize = N * T::COUNT;
    fn put(&self, w: &mut CdrWriter) {
        for v in self {
            v.put(w);
        }
    }
    fn get(r: &mut CdrReader<'_>) -> Result<Self, DecodeError> {
        let mut a = <[T; N]>::default();
        for v in &mut a {
            *v = T::get(r)?;
        }
        Ok(a)
    }
}

/// The ros2msg line of a field: `float32[8] corners` or `uint64 seq`.
pub fn field_line<T: Cdr>(name: &str) -> String {
    if T::COUNT == 1 {
        format!("{} {name}", T::ROS_TYPE)
    } else {
        format!("{}[{}] {name}", T::ROS_TYPE, T::COUNT)
    }
}

/// Implements [`Cdr`] for a struct of [`Cdr`] fields and gives it a ros2msg definition
/// (`fn ros2msg_fields() -> String`, one line per field).
#[macro_export]
macro_rules! cdr_struct {
    ($t:ty, $ros:literal, { $($f:ident: $ft:ty),* $(,)? }) => {
        impl $crate::cdr::Cdr for $t {
            const ROS_TYPE: &'static str = $ros;
            fn put(&self, w: &mut $crate::cdr::CdrWriter) {
                $( $crate::cdr::Cdr::put(&self.$f, w); )*
            }
            fn get(r: &mut $crate::cdr::CdrReader<'_>) -> Result<Self, $crate::cdr::DecodeError> {
                Ok(Self { $( $f: <$ft as $crate::cdr::Cdr>::get(r)?, )* })
            }
        }
        impl $crate::cdr::RosFields for $t {
            fn ros2msg_fields() -> String {
                let lines: Vec<String> = vec![$( $crate::cdr::field_line::<$ft>(stringify!($f)) ),*];
                lines.join("\n")
            }
        }
    };
}

/// The field lines of a struct's ros2msg definition.
pub trait RosFields {
    /// One line per field.
    fn ros2msg_fields() -> String;
}

/// Encodes a whole message.
pub fn encode<T: Cdr>(v: &T) -> Vec<u8> {
    let mut w = CdrWriter::with_capacity(std::mem::size_of::<T>() + 16);
    v.put(&mut w);
    w.finish()
}

/// Decodes a whole message.
///
/// # Errors
/// Not CDR, or too short for `T`.
pub fn decode<T: Cdr>(buf: &[u8]) -> Result<T, DecodeError> {
    T::get(&mut CdrReader::new(buf)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    struct Inner {
        a: u8,
        b: f64,
    }
    crate::cdr_struct!(Inner, "t/Inner", { a: u8, b: f64 });

    #[derive(Debug, Clone, Copy, Default, PartialEq)]
    struct Outer {
        x: u8,
        y: u32,
        p: [[f32; 2]; 3],
        i: [Inner; 2],
    }
    crate::cdr_struct!(Outer, "t/Outer", { x: u8, y: u32, p: [[f32; 2]; 3], i: [Inner; 2] });

    #[test]
    fn primitives_are_aligned_to_their_size_after_the_header() {
        let mut w = CdrWriter::new();
        w.prim(7u8.to_le_bytes());
        w.prim(1u32.to_le_bytes());
        w.prim(2u64.to_le_bytes());
        let b = w.finish();
        assert_eq!(&b[..4], &CDR_LE);
        assert_eq!(b[4], 7);
        assert_eq!(&b[8..12], &[1, 0, 0, 0]);
        assert_eq!(
            &b[12..20],
            &2u64.to_le_bytes(),
            "u64 at offset 8 of the body"
        );
        let mut w = CdrWriter::new();
        w.prim(7u8.to_le_bytes());
        w.prim(2u64.to_le_bytes());
        assert_eq!(
            w.finish().len(),
            4 + 16,
            "u64 after a u8 padded to offset 8"
        );
    }

    #[test]
    fn structs_round_trip_and_name_their_fields() {
        let v = Outer {
            x: 3,
            y: 9,
            p: [[1.5, -2.0], [f32::NAN, 4.0], [5.0, 6.0]],
            i: [Inner { a: 1, b: 0.25 }, Inner { a: 2, b: -1.0 }],
        };
        let bytes = encode(&v);
        let back: Outer = decode(&bytes).unwrap();
        assert_eq!(back.p[1][0].to_bits(), f32::NAN.to_bits());
        assert_eq!((back.x, back.y, back.i), (v.x, v.y, v.i));
        assert_eq!(
            Outer::ros2msg_fields(),
            "uint8 x\nuint32 y\nfloat32[6] p\nt/Inner[2] i"
        );
        assert_eq!(
            decode::<Outer>(&bytes[..bytes.len() - 1]),
            Err(DecodeError::Short(bytes.len() - 1))
        );
        assert!(matches!(
            decode::<Outer>(&[0, 0, 0, 0, 1]),
            Err(DecodeError::Encapsulation(_))
        ));
    }

    #[test]
    fn strings_and_sequences_carry_their_length() {
        let mut w = CdrWriter::new();
        w.string("bgr8");
        w.bytes(&[9, 8, 7]);
        let b = w.finish();
        let mut r = CdrReader::new(&b).unwrap();
        assert_eq!(r.string().unwrap(), "bgr8");
        assert_eq!(r.bytes().unwrap(), &[9, 8, 7]);
    }
}
