//! [`GrayImage`]: the 8-bit grayscale image every perception stage exchanges.
//!
//! Pixel `(x, y)` is `pixels()[y * width + x]`; row 0 is the top row. Values are 0‥255;
//! as a float image they mean `value / 255` in [0, 1], so SSIM with `data_range = 255` on
//! the bytes equals SSIM with `data_range = 1.0` on the float image (see [`crate::core::ssim`](mod@crate::core::ssim)).

use crate::core::error::{PerceptionError, Result};

/// An owned 8-bit grayscale image, row-major, no padding.
#[derive(Clone, PartialEq, Eq)]
pub struct GrayImage {
    width: usize,
    height: usize,
    data: Vec<u8>,
}

impl std::fmt::Debug for GrayImage {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GrayImage")
            .field("width", &self.width)
            .field("height", &self.height)
            .finish_non_exhaustive()
    }
}

pub(crate) fn checked_len(width: usize, height: usize, channels: usize) -> Result<usize> {
    let bad = PerceptionError::InvalidSize {
        width,
        height,
        channels,
    };
    if width == 0 || height == 0 || channels == 0 {
        return Err(bad);
    }
    width
        .checked_mul(height)
        .and_then(|n| n.checked_mul(channels))
        .ok_or(bad)
}

impl GrayImage {
    /// Wraps `data` (row-major, `width × height` bytes). A length mismatch or a zero
    /// size is an error, never a panic.
    pub fn new(width: usize, height: usize, data: Vec<u8>) -> Result<Self> {
        let expected = checked_len(width, height, 1)?;
        if data.len() != expected {
            return Err(PerceptionError::BufferLength {
                expected,
                actual: data.len(),
                width,
                height,
                channels: 1,
            });
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    /// A `width × height` image with every pixel `value`.
    pub fn filled(width: usize, height: usize, value: u8) -> Result<Self> {
        let n = checked_len(width, height, 1)?;
        Ok(Self {
            width,
            height,
            data: vec![value; n],
        })
    }

    /// An image whose pixel `(x, y)` is `f(x, y)`.
    pub fn from_fn(
        width: usize,
        height: usize,
        mut f: impl FnMut(usize, usize) -> u8,
    ) -> Result<Self> {
        let n = checked_len(width, height, 1)?;
        let mut data = Vec::with_capacity(n);
        for y in 0..height {
            for x in 0..width {
                data.push(f(x, y));
            }
        }
        Ok(Self {
            width,
            height,
            data,
        })
    }

    pub fn width(&self) -> usize {
        self.width
    }
    pub fn height(&self) -> usize {
        self.height
    }
    /// All pixels, row-major.
    pub fn pixels(&self) -> &[u8] {
        &self.data
    }
    /// All pixels, row-major, mutable (the size cannot change).
    pub fn pixels_mut(&mut self) -> &mut [u8] {
        &mut self.data
    }
    /// Row `y` (panics if `y >= height`, like slice indexing).
    pub fn row(&self, y: usize) -> &[u8] {
        &self.data[y * self.width..(y + 1) * self.width]
    }
    /// Pixel `(x, y)`, or `None` outside the image.
    pub fn get(&self, x: usize, y: usize) -> Option<u8> {
        (x < self.width && y < self.height).then(|| self.data[y * self.width + x])
    }
    pub fn into_raw(self) -> Vec<u8> {
        self.data
    }

    /// Circular column shift with `numpy.roll(img, shift, axis=1)` semantics: output
    /// column `c` is input column `(c − shift) mod width` (positive = content moves to
    /// higher column indices).
    pub fn rolled(&self, shift: isize) -> GrayImage {
        let w = self.width;
        let s = shift.rem_euclid(w as isize) as usize;
        let mut data = Vec::with_capacity(self.data.len());
        for row in self.data.chunks_exact(w) {
            data.extend_from_slice(&row[w - s..]);
            data.extend_from_slice(&row[..w - s]);
        }
        GrayImage {
            width: w,
            height: self.height,
            data,
        }
    }

    /// Mean and (population) standard deviation of the pixel values, in 0‥255 units.
    pub fn mean_std(&self) -> (f64, f64) {
        let (mut s, mut ss) = (0u64, 0u64);
        for &v in &self.data {
            s += u64::from(v);
            ss += u64::from(v) * u64::from(v);
        }
        let n = self.data.len() as f64;
        let mean = s as f64 / n;
        let var = (ss as f64 / n - mean * mean).max(0.0);
        (mean, var.sqrt())
    }

    /// Parses a binary PGM (`P5`, maxval ≤ 255).
    pub fn from_pgm(bytes: &[u8]) -> Result<Self> {
        let (w, h, ch, data) = parse_pnm(bytes)?;
        if ch != 1 {
            return Err(PerceptionError::BadPnm("not a P5 (grayscale) file"));
        }
        GrayImage::new(w, h, data.to_vec())
    }

    /// Encodes as a binary PGM (`P5`, maxval 255).
    pub fn to_pgm(&self) -> Vec<u8> {
        let mut out = format!("P5\n{} {}\n255\n", self.width, self.height).into_bytes();
        out.extend_from_slice(&self.data);
        out
    }
}

/// Parses a binary PGM (`P5`) or PPM (`P6`) with maxval ≤ 255: returns width, height,
/// channels (1 or 3) and the pixel bytes.
pub fn parse_pnm(bytes: &[u8]) -> Result<(usize, usize, usize, &[u8])> {
    let channels = match bytes.get(..2) {
        Some(b"P5") => 1,
        Some(b"P6") => 3,
        _ => return Err(PerceptionError::BadPnm("magic is not P5 or P6")),
    };
    let mut pos = 2;
    let mut fields = [0usize; 3];
    for field in &mut fields {
        // Skip whitespace and comments.
        loop {
            match bytes.get(pos) {
                Some(b) if b.is_ascii_whitespace() => pos += 1,
                Some(b'#') => {
                    while bytes.get(pos).is_some_and(|&b| b != b'\n') {
                        pos += 1;
                    }
                }
                Some(_) => break,
                None => return Err(PerceptionError::BadPnm("truncated header")),
            }
        }
        let start = pos;
        while bytes.get(pos).is_some_and(u8::is_ascii_digit) {
            pos += 1;
        }
        *field = std::str::from_utf8(&bytes[start..pos])
            .ok()
            .and_then(|s| s.parse().ok())
            .ok_or(PerceptionError::BadPnm("bad number in header"))?;
    }
    if !bytes.get(pos).is_some_and(u8::is_ascii_whitespace) {
        return Err(PerceptionError::BadPnm("no whitespace after maxval"));
    }
    pos += 1;
    let [w, h, maxval] = fields;
    if maxval == 0 || maxval > 255 {
        return Err(PerceptionError::BadPnm("maxval must be 1..=255"));
    }
    let n = checked_len(w, h, channels)?;
    let data = bytes
        .get(pos..pos + n)
        .ok_or(PerceptionError::BadPnm("truncated pixel data"))?;
    Ok((w, h, channels, data))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn new_rejects_wrong_length_with_both_numbers() {
        let e = GrayImage::new(4, 3, vec![0; 11]).unwrap_err();
        assert!(matches!(
            e,
            PerceptionError::BufferLength {
                expected: 12,
                actual: 11,
                ..
            }
        ));
        let msg = e.to_string();
        assert!(msg.contains("11") && msg.contains("12"), "{msg}");
        assert!(GrayImage::new(0, 3, vec![]).is_err());
    }

    #[test]
    fn rolled_matches_numpy_roll() {
        let img = GrayImage::new(4, 2, vec![0, 1, 2, 3, 10, 11, 12, 13]).unwrap();
        assert_eq!(img.rolled(1).pixels(), &[3, 0, 1, 2, 13, 10, 11, 12]);
        assert_eq!(img.rolled(-1).pixels(), &[1, 2, 3, 0, 11, 12, 13, 10]);
        assert_eq!(img.rolled(4), img);
    }

    #[test]
    fn pgm_round_trip() {
        let img = GrayImage::from_fn(5, 3, |x, y| (x * 40 + y) as u8).unwrap();
        let bytes = img.to_pgm();
        assert_eq!(GrayImage::from_pgm(&bytes).unwrap(), img);
        let with_comment = b"P5 # c\n2 1\n255\n\x01\x02";
        assert_eq!(GrayImage::from_pgm(with_comment).unwrap().pixels(), &[1, 2]);
        assert!(GrayImage::from_pgm(b"P5\n2 2\n255\n\x01").is_err());
    }
}
