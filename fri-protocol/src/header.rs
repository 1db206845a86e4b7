//! The two blocks both datagrams start with: the header and the KRL user data.

use crate::error::{DecodeError, NonFinite, check_finite_slice};
use crate::offsets::{header as off, krl as krl_off};
use crate::wire::{get_f32s, get_i32s, get_u16, put_f32s, put_i32s, put_u16};
use crate::{CMD_DATAGRAM_ID, CMD_SIZE, MSR_DATAGRAM_ID, MSR_SIZE, USER_DATA_SIZE};

/// The 8-byte header at the start of both datagrams.
///
/// Encode writes all four fields as they are; decode only accepts a header whose
/// `packet_size` and `datagram_id` match the datagram. Build headers with
/// [`Header::msr`] / [`Header::cmd`], or with
/// [`SendCounter`](crate::SendCounter), which also keeps the counter.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub struct Header {
    /// The sender's own packet counter, +1 per packet, wraps 65535 → 0; u16, offset 0.
    pub send_seq_count: u16,
    /// The `send_seq_count` of the last packet received from the peer; u16, offset 2.
    /// A command answers a measurement by reflecting its counter here.
    pub refl_seq_count: u16,
    /// Size of the whole datagram \[bytes\]: 916 (`94 03`) or 376 (`78 01`); u16, offset 4.
    pub packet_size: u16,
    /// Datagram id: 0x2006 (`06 20`) measurement, 0x1005 (`05 10`) command; u16, offset 6.
    pub datagram_id: u16,
}

impl Header {
    /// A measurement-datagram header (size 916, id 0x2006) with the given counters.
    pub const fn msr(send_seq_count: u16, refl_seq_count: u16) -> Self {
        Self {
            send_seq_count,
            refl_seq_count,
            packet_size: MSR_SIZE as u16,
            datagram_id: MSR_DATAGRAM_ID,
        }
    }

    /// A command-datagram header (size 376, id 0x1005) with the given counters.
    pub const fn cmd(send_seq_count: u16, refl_seq_count: u16) -> Self {
        Self {
            send_seq_count,
            refl_seq_count,
            packet_size: CMD_SIZE as u16,
            datagram_id: CMD_DATAGRAM_ID,
        }
    }

    /// Reads the header and checks the datagram id, then the packet size.
    pub(crate) fn decode_checked<const N: usize>(
        buf: &[u8; N],
        expected_id: u16,
    ) -> Result<Self, DecodeError> {
        let header = Self {
            send_seq_count: get_u16(buf, off::SEND_SEQ_COUNT),
            refl_seq_count: get_u16(buf, off::REFL_SEQ_COUNT),
            packet_size: get_u16(buf, off::PACKET_SIZE),
            datagram_id: get_u16(buf, off::DATAGRAM_ID),
        };
        if header.datagram_id != expected_id {
            return Err(DecodeError::WrongDatagramId {
                expected: expected_id,
                actual: header.datagram_id,
            });
        }
        // N is 916 or 376, both fit a u16.
        let expected_size = N as u16;
        if header.packet_size != expected_size {
            return Err(DecodeError::PacketSizeMismatch {
                expected: expected_size,
                actual: header.packet_size,
            });
        }
        Ok(header)
    }

    pub(crate) fn encode<const N: usize>(&self, buf: &mut [u8; N]) {
        put_u16(buf, off::SEND_SEQ_COUNT, self.send_seq_count);
        put_u16(buf, off::REFL_SEQ_COUNT, self.refl_seq_count);
        put_u16(buf, off::PACKET_SIZE, self.packet_size);
        put_u16(buf, off::DATAGRAM_ID, self.datagram_id);
    }
}

/// Free-form data exchanged with the KRL program every cycle (132 bytes at offset 8).
///
/// In the measurement datagram these mirror the KRL variables `$FRI_TO_REA[1..16]`,
/// `$FRI_TO_INT[1..16]` and `$FRI_TO_BOOL[1..16]`; in the command datagram they appear in
/// KRL as `$FRI_FRM_REA`, `$FRI_FRM_INT` and `$FRI_FRM_BOOL`. KRL index `k` is Rust index
/// `k - 1`.
///
/// The 2-byte `fill` after `bool_data` (offset 138) is padding: it is not stored here, is
/// written as 0 and ignored when read.
#[derive(Clone, Copy, PartialEq, Debug, Default)]
pub struct KrlData {
    /// `realData`: KRL `…_REA[1..16]`, f32 ×16, offset 8.
    pub real_data: [f32; USER_DATA_SIZE],
    /// `intData`: KRL `…_INT[1..16]`, i32 ×16, offset 72.
    pub int_data: [i32; USER_DATA_SIZE],
    /// `boolData`: bit `i` is KRL `…_BOOL[i + 1]`, u16, offset 136. See
    /// [`bool_at`](Self::bool_at).
    pub bool_data: u16,
}

impl KrlData {
    /// Bit `index` of `bool_data`, i.e. KRL `…_BOOL[index + 1]`; `None` if `index >= 16`.
    pub const fn bool_at(&self, index: usize) -> Option<bool> {
        if index < USER_DATA_SIZE { Some(self.bool_data & (1 << index) != 0) } else { None }
    }

    /// Sets bit `index` of `bool_data` (KRL `…_BOOL[index + 1]`).
    ///
    /// Returns `false` and changes nothing if `index >= 16`.
    #[must_use = "an index >= 16 changes nothing and returns false"]
    pub const fn set_bool_at(&mut self, index: usize, value: bool) -> bool {
        if index >= USER_DATA_SIZE {
            return false;
        }
        if value {
            self.bool_data |= 1 << index;
        } else {
            self.bool_data &= !(1 << index);
        }
        true
    }

    /// The first non-finite element of `real_data` (field `"krl.real_data"`).
    ///
    /// # Errors
    ///
    /// [`NonFinite`] naming the first NaN or infinite value.
    pub fn check_finite(&self) -> Result<(), NonFinite> {
        check_finite_slice("krl.real_data", &self.real_data)
    }

    pub(crate) fn decode<const N: usize>(buf: &[u8; N]) -> Self {
        Self {
            real_data: get_f32s(buf, krl_off::REAL_DATA),
            int_data: get_i32s(buf, krl_off::INT_DATA),
            bool_data: get_u16(buf, krl_off::BOOL_DATA),
        }
    }

    pub(crate) fn encode<const N: usize>(&self, buf: &mut [u8; N]) {
        put_f32s(buf, krl_off::REAL_DATA, &self.real_data);
        put_i32s(buf, krl_off::INT_DATA, &self.int_data);
        put_u16(buf, krl_off::BOOL_DATA, self.bool_data);
        put_u16(buf, krl_off::FILL, 0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bool_bits_follow_krl_indices() {
        let mut krl = KrlData::default();
        assert!(krl.set_bool_at(0, true)); // $FRI_FRM_BOOL[1]
        assert!(krl.set_bool_at(15, true)); // $FRI_FRM_BOOL[16]
        assert_eq!(krl.bool_data, 0x8001);
        assert_eq!(krl.bool_at(0), Some(true));
        assert_eq!(krl.bool_at(1), Some(false));
        assert_eq!(krl.bool_at(15), Some(true));
        assert_eq!(krl.bool_at(16), None);
        assert!(!krl.set_bool_at(16, true));
        assert_eq!(krl.bool_data, 0x8001);
        assert!(krl.set_bool_at(0, false));
        assert_eq!(krl.bool_data, 0x8000);
    }

    #[test]
    fn header_constructors() {
        let m = Header::msr(1, 2);
        assert_eq!((m.packet_size, m.datagram_id), (916, 0x2006));
        let c = Header::cmd(3, 4);
        assert_eq!((c.packet_size, c.datagram_id), (376, 0x1005));
        assert_eq!((c.send_seq_count, c.refl_seq_count), (3, 4));
    }
}
