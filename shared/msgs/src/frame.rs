//! Camera images: a `[u8]` payload with a [`FrameHeader`] user header.

use crate::{Header, SampleError, ZeroCopySend, non_negative};

/// Pixel layout of a camera frame (`FrameHeader::pixel_format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum PixelFormat {
    /// 8-bit grey, 1 byte per pixel.
    Gray8 = 0,
    /// 8-bit RGB, 3 bytes per pixel, R first.
    Rgb8 = 1,
    /// 8-bit BGR (OpenCV's order), 3 bytes per pixel, B first.
    Bgr8 = 2,
}

impl PixelFormat {
    /// Bytes per pixel.
    pub fn bytes_per_pixel(self) -> u32 {
        match self {
            PixelFormat::Gray8 => 1,
            PixelFormat::Rgb8 | PixelFormat::Bgr8 => 3,
        }
    }
}

impl TryFrom<u32> for PixelFormat {
    type Error = SampleError;
    fn try_from(value: u32) -> Result<Self, SampleError> {
        match value {
            0 => Ok(PixelFormat::Gray8),
            1 => Ok(PixelFormat::Rgb8),
            2 => Ok(PixelFormat::Bgr8),
            other => Err(SampleError::InvalidEnum {
                field: "pixel_format",
                value: other.into(),
            }),
        }
    }
}

/// User header of a camera frame on [`crate::TOPIC_CAMERA_FRAME`]; the pixels are the sample's
/// `[u8]` payload, row after row, `stride_bytes` apart, top row first.
/// `Default` (all zero, invalid) exists because iceoryx2 initialises user headers on loan.
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
#[type_name("remora.FrameHeader.v1")]
#[repr(C)]
pub struct FrameHeader {
    /// Common header; `stamp_ns` = `origin_ns` = capture time (mid-exposure), CLOCK_MONOTONIC ns.
    pub header: Header,
    /// Image width, px, > 0.
    pub width_px: u32,
    /// Image height, px, > 0.
    pub height_px: u32,
    /// Bytes from the start of one row to the next, ≥ `width_px` × bytes per pixel.
    pub stride_bytes: u32,
    /// [`PixelFormat`] as u32: 0 GRAY8, 1 RGB8, 2 BGR8.
    pub pixel_format: u32,
    /// Exposure time, s, ≥ 0; 0 = unknown.
    pub exposure_s: f64,
    /// Analogue gain, dB, ≥ 0; 0 = unknown or none.
    pub gain_db: f64,
}

impl FrameHeader {
    /// A tightly packed (`stride = width × bytes per pixel`) frame captured at `capture_ns`.
    pub fn packed(capture_ns: u64, width_px: u32, height_px: u32, format: PixelFormat) -> Self {
        Self {
            header: Header::stamped(capture_ns, capture_ns),
            width_px,
            height_px,
            stride_bytes: width_px * format.bytes_per_pixel(),
            pixel_format: format as u32,
            exposure_s: 0.0,
            gain_db: 0.0,
        }
    }

    /// The pixel format, `None` if undefined (never after `validate`).
    pub fn format(&self) -> Option<PixelFormat> {
        PixelFormat::try_from(self.pixel_format).ok()
    }

    /// Bytes the payload must hold: `stride_bytes × height_px`.
    pub fn required_len(&self) -> usize {
        self.stride_bytes as usize * self.height_px as usize
    }

    /// Checks the header on its own: sizes positive, stride wide enough, format defined,
    /// exposure and gain finite and ≥ 0.
    pub fn validate(&self) -> Result<(), SampleError> {
        let format = PixelFormat::try_from(self.pixel_format)?;
        if self.width_px == 0 {
            return Err(SampleError::OutOfRange {
                field: "width_px",
                value: 0.0,
                expected: "> 0",
            });
        }
        if self.height_px == 0 {
            return Err(SampleError::OutOfRange {
                field: "height_px",
                value: 0.0,
                expected: "> 0",
            });
        }
        if u64::from(self.stride_bytes)
            < u64::from(self.width_px) * u64::from(format.bytes_per_pixel())
        {
            return Err(SampleError::OutOfRange {
                field: "stride_bytes",
                value: self.stride_bytes.into(),
                expected: ">= width_px * bytes per pixel",
            });
        }
        non_negative("exposure_s", self.exposure_s)?;
        non_negative("gain_db", self.gain_db)
    }

    /// [`FrameHeader::validate`] plus: the payload holds at least [`FrameHeader::required_len`]
    /// bytes.
    pub fn validate_with_payload(&self, payload_len: usize) -> Result<(), SampleError> {
        self.validate()?;
        if payload_len < self.required_len() {
            return Err(SampleError::OutOfRange {
                field: "payload length",
                value: payload_len as f64,
                expected: ">= stride_bytes * height_px",
            });
        }
        Ok(())
    }
}
