//! Error types. Both are `Copy` and hold no `String`, so the real-time thread can create,
//! store and pass them on without allocating; formatting happens elsewhere.

use thiserror::Error;

/// Why a received datagram was rejected by `decode`.
///
/// Each variant carries the numbers that were seen, so a log line can say exactly what
/// arrived. The checks run in this order: length, datagram id, `packetSize`, then the
/// enumerated fields in wire order; the first failing check is reported.
#[derive(Error, Clone, Copy, PartialEq, Eq, Debug)]
#[non_exhaustive]
pub enum DecodeError {
    /// The UDP payload does not have the size of the expected datagram.
    #[error("wrong datagram length: expected {expected} bytes, got {actual}")]
    WrongLength {
        /// Size of the expected datagram in bytes (916 or 376).
        expected: usize,
        /// Size of what was received.
        actual: usize,
    },
    /// The header field `datagramId` (offset 6) is not the expected id.
    #[error("wrong datagram id: expected {expected:#06x}, got {actual:#06x}")]
    WrongDatagramId {
        /// The expected id (0x2006 or 0x1005).
        expected: u16,
        /// The id found in the header.
        actual: u16,
    },
    /// The header field `packetSize` (offset 4) disagrees with the datagram size.
    #[error("header packetSize mismatch: expected {expected}, got {actual}")]
    PacketSizeMismatch {
        /// The size of the datagram (916 or 376).
        expected: u16,
        /// The value found in the header.
        actual: u16,
    },
    /// An enumerated field holds a number outside its defined range.
    #[error("invalid value {value} in field {field}")]
    InvalidEnum {
        /// Path of the field, e.g. `"interface.state"`, `"interface.quality"`,
        /// `"robot.control"`.
        field: &'static str,
        /// The number found on the wire.
        value: u16,
    },
}

/// The first non-finite (NaN or ±∞) float found by a `check_finite` method.
#[derive(Error, Clone, Copy, PartialEq, Debug)]
#[error("non-finite value {value} in {field}[{index}]")]
pub struct NonFinite {
    /// Path of the field, e.g. `"data.msr_jnt_pos"` or `"command.add_jnt_trq"`; a scalar
    /// field reports index 0.
    pub field: &'static str,
    /// Index of the bad element inside the field.
    pub index: usize,
    /// The offending value (NaN or ±∞).
    pub value: f32,
}

/// Returns the first non-finite element of `values` as a [`NonFinite`] for `field`.
#[inline]
pub(crate) fn check_finite_slice(field: &'static str, values: &[f32]) -> Result<(), NonFinite> {
    for (index, &value) in values.iter().enumerate() {
        if !value.is_finite() {
            return Err(NonFinite { field, index, value });
        }
    }
    Ok(())
}
