//! `panorama`: a 360° image. The service is a `[u8]` slice service (the pixels) with a
//! [`PanoramaHeader`] user header:
//! `publish_subscribe::<[u8]>().user_header::<PanoramaHeader>()`.

use std::f64::consts::TAU;

use crate::zero_copy::ZeroCopySend;

use super::error::{FieldName, MessageError, check};
use super::stamp::StampChain;

code_enum! {
    /// Pixel layout of a panorama payload.
    pub enum PixelEncoding in "PanoramaHeader.encoding" {
        /// 3 bytes per pixel, R, G, B.
        Rgb8 = 1,
        /// 1 byte per pixel, grey.
        Mono8 = 2,
    }
}

impl PixelEncoding {
    /// Bytes per pixel.
    pub const fn channels(self) -> u32 {
        match self {
            Self::Rgb8 => 3,
            Self::Mono8 => 1,
        }
    }
}

/// Describes the pixel slice that travels with it: `height` rows of `width` pixels,
/// row-major, top row first, tightly packed (`width * channels` bytes a row).
///
/// The image is a full 360° equirectangular panorama seen from inside: the centre of
/// column `c` looks in the direction `heading + c * 2π / width` (radians, odometry frame,
/// counter-clockwise): column angles grow counter-clockwise, like the headings and the
/// scan. A camera-style image (left to right = clockwise) is flipped horizontally by the
/// gateway before publishing. See [`PanoramaHeader::column_direction`].
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("aifnav::PanoramaHeader")]
pub struct PanoramaHeader {
    /// Stamps: `sensor_ns` is the capture stamp.
    pub stamps: StampChain,
    /// Direction of column 0's centre in the odometry frame at capture, radians (robot yaw
    /// plus the camera's mount yaw).
    pub heading: f64,
    /// Columns, `1..=MAX_WIDTH`.
    pub width: u32,
    /// Rows, `1..=MAX_HEIGHT`.
    pub height: u32,
    /// [`PixelEncoding`] code.
    pub encoding: u32,
    /// Explicit padding; write 0.
    pub _reserved: u32,
}

const _: () = assert!(size_of::<PanoramaHeader>() == 64);
const _: () = assert!(align_of::<PanoramaHeader>() == 8);

impl PanoramaHeader {
    /// Largest accepted width, pixels.
    pub const MAX_WIDTH: u32 = 8192;
    /// Largest accepted height, pixels.
    pub const MAX_HEIGHT: u32 = 4096;
    /// Largest accepted payload, bytes (64 MiB).
    pub const MAX_PAYLOAD_BYTES: usize = 64 << 20;

    /// A validated header.
    pub fn new(
        stamps: StampChain,
        heading: f64,
        width: u32,
        height: u32,
        encoding: PixelEncoding,
    ) -> Result<Self, MessageError> {
        let h = Self {
            stamps,
            heading,
            width,
            height,
            encoding: encoding.code(),
            _reserved: 0,
        };
        h.validate()?;
        Ok(h)
    }

    /// The encoding, if its code is known.
    pub fn encoding(&self) -> Result<PixelEncoding, MessageError> {
        PixelEncoding::try_from(self.encoding)
    }

    /// Bytes a row (`width * channels`); `None` for an unknown encoding.
    pub fn row_bytes(&self) -> Option<usize> {
        let c = self.encoding().ok()?.channels() as usize;
        Some(self.width as usize * c)
    }

    /// Bytes the payload must have (`width * height * channels`); `None` for an unknown
    /// encoding.
    pub fn payload_len(&self) -> Option<usize> {
        Some(self.row_bytes()? * self.height as usize)
    }

    /// Direction of the centre of column `c` in the odometry frame, radians (unwrapped).
    pub fn column_direction(&self, c: f64) -> f64 {
        self.heading + c * TAU / f64::from(self.width.max(1))
    }

    /// The (fractional) column looking in `direction` (radians, odometry frame), in
    /// `[0, width)`.
    pub fn column_of_direction(&self, direction: f64) -> f64 {
        let w = f64::from(self.width.max(1));
        ((direction - self.heading) * w / TAU).rem_euclid(w)
    }

    /// Checks the header alone: sizes in range, heading finite, encoding known.
    pub fn validate(&self) -> Result<(), MessageError> {
        let f = FieldName::new;
        check::finite(f("PanoramaHeader.heading"), self.heading)?;
        for (name, v, max) in [
            ("PanoramaHeader.width", self.width, Self::MAX_WIDTH),
            ("PanoramaHeader.height", self.height, Self::MAX_HEIGHT),
        ] {
            if v == 0 || v > max {
                return Err(check::out_of_range(
                    f(name),
                    v.into(),
                    format!("within [1, {max}]"),
                ));
            }
        }
        let encoding = self.encoding()?;
        let len = self.payload_len().unwrap_or(usize::MAX);
        if len > Self::MAX_PAYLOAD_BYTES {
            return Err(MessageError::Inconsistent {
                field: f("PanoramaHeader.height"),
                value: self.height.into(),
                reason: format!(
                    "{} x {} x {} = {len} bytes exceeds the maximum of {} bytes",
                    self.width,
                    self.height,
                    encoding.channels(),
                    Self::MAX_PAYLOAD_BYTES
                ),
            });
        }
        Ok(())
    }

    /// Checks the header and that the pixel slice has exactly the bytes it describes.
    pub fn validate_payload(&self, len: usize) -> Result<(), MessageError> {
        self.validate()?;
        let expected = self.payload_len().unwrap_or(0);
        if len == expected {
            Ok(())
        } else {
            Err(MessageError::PayloadLength {
                field: FieldName::new("PanoramaHeader.payload"),
                actual: len,
                expected,
                width: self.width,
                height: self.height,
                channels: self.encoding()?.channels(),
            })
        }
    }
}

impl Default for PanoramaHeader {
    /// A zero-sized RGB header (does not validate until the sizes are set).
    fn default() -> Self {
        Self {
            stamps: StampChain::default(),
            heading: 0.0,
            width: 0,
            height: 0,
            encoding: PixelEncoding::Rgb8.code(),
            _reserved: 0,
        }
    }
}

/// Where a panorama's pixels are written: a buffer of bytes, or one not initialised yet
/// (a sample loaned in shared memory, see the transport's `PanoramaPub::send_with`),
/// which the writer initialises byte by byte.
pub trait ByteSink {
    fn len(&self) -> usize;
    fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Writes byte `i` (panics out of bounds, like indexing).
    fn set(&mut self, i: usize, v: u8);
    /// Writes `src` at `at..at + src.len()` (panics out of bounds, like indexing); one
    /// copy where the sink allows it.
    fn write_at(&mut self, at: usize, src: &[u8]) {
        for (k, &v) in src.iter().enumerate() {
            self.set(at + k, v);
        }
    }
}

impl ByteSink for [u8] {
    fn len(&self) -> usize {
        <[u8]>::len(self)
    }
    fn set(&mut self, i: usize, v: u8) {
        self[i] = v;
    }
    fn write_at(&mut self, at: usize, src: &[u8]) {
        self[at..at + src.len()].copy_from_slice(src);
    }
}

impl ByteSink for Vec<u8> {
    fn len(&self) -> usize {
        Vec::len(self)
    }
    fn set(&mut self, i: usize, v: u8) {
        self[i] = v;
    }
    fn write_at(&mut self, at: usize, src: &[u8]) {
        self[at..at + src.len()].copy_from_slice(src);
    }
}

impl ByteSink for [std::mem::MaybeUninit<u8>] {
    fn len(&self) -> usize {
        <[std::mem::MaybeUninit<u8>]>::len(self)
    }
    fn set(&mut self, i: usize, v: u8) {
        self[i].write(v);
    }
    fn write_at(&mut self, at: usize, src: &[u8]) {
        for (d, &v) in self[at..at + src.len()].iter_mut().zip(src) {
            d.write(v);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sink_writes_a_slice_where_it_is_told() {
        let src = [7u8, 8, 9];
        let mut bytes = vec![0u8; 6];
        bytes.write_at(2, &src);
        assert_eq!(bytes, [0, 0, 7, 8, 9, 0]);
        let mut slice = [0u8; 6];
        slice[..].write_at(3, &src);
        assert_eq!(slice, [0, 0, 0, 7, 8, 9]);
        let mut uninit = [std::mem::MaybeUninit::new(0u8); 6];
        uninit[..].write_at(1, &src);
        // SAFETY: every element was initialised by `new` or `write_at`.
        let got: Vec<u8> = uninit.iter().map(|b| unsafe { b.assume_init() }).collect();
        assert_eq!(got, [0, 7, 8, 9, 0, 0]);
    }

    #[test]
    fn payload_length_is_checked() {
        let h =
            PanoramaHeader::new(StampChain::default(), 0.0, 256, 64, PixelEncoding::Rgb8).unwrap();
        assert_eq!(h.payload_len(), Some(256 * 64 * 3));
        h.validate_payload(256 * 64 * 3).unwrap();
        let e = h.validate_payload(256 * 64).unwrap_err();
        assert!(
            matches!(
                e,
                MessageError::PayloadLength {
                    actual: 16384,
                    expected: 49152,
                    ..
                }
            ),
            "{e}"
        );
        let msg = e.to_string();
        assert!(
            msg.contains("PanoramaHeader.payload") && msg.contains("256 x 64 x 3"),
            "{msg}"
        );

        let mono =
            PanoramaHeader::new(StampChain::default(), 0.0, 256, 64, PixelEncoding::Mono8).unwrap();
        mono.validate_payload(256 * 64).unwrap();
    }

    #[test]
    fn inconsistent_headers() {
        let ok =
            PanoramaHeader::new(StampChain::default(), 1.0, 64, 16, PixelEncoding::Rgb8).unwrap();
        let e = PanoramaHeader { width: 0, ..ok }.validate().unwrap_err();
        assert_eq!(e.field(), FieldName::new("PanoramaHeader.width"));
        let e = PanoramaHeader { height: 5000, ..ok }
            .validate()
            .unwrap_err();
        assert!(
            e.to_string().contains("PanoramaHeader.height = 5000"),
            "{e}"
        );
        let e = PanoramaHeader { encoding: 7, ..ok }
            .validate_payload(64 * 16 * 3)
            .unwrap_err();
        assert!(
            matches!(e, MessageError::UnknownCode { code: 7, .. }),
            "{e}"
        );
        let e = PanoramaHeader {
            heading: f64::NAN,
            ..ok
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.field(), FieldName::new("PanoramaHeader.heading"));
        let big = PanoramaHeader {
            width: 8192,
            height: 4096,
            ..ok
        };
        assert!(matches!(
            big.validate(),
            Err(MessageError::Inconsistent { .. })
        ));
    }

    #[test]
    fn column_geometry() {
        let h =
            PanoramaHeader::new(StampChain::default(), 1.0, 360, 10, PixelEncoding::Mono8).unwrap();
        assert!((h.column_direction(0.0) - 1.0).abs() < 1e-12);
        // 90 columns further is 90° counter-clockwise.
        let d = h.column_direction(90.0);
        assert!((d - (1.0 + std::f64::consts::FRAC_PI_2)).abs() < 1e-12);
        assert!((h.column_of_direction(d) - 90.0).abs() < 1e-9);
        assert!((h.column_of_direction(1.0 - 0.1) - (360.0 - 0.1 * 360.0 / TAU)).abs() < 1e-9);
    }
}
