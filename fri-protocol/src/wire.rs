//! Little-endian reads and writes at fixed offsets of a fixed-size datagram buffer.
//!
//! Every function takes the whole datagram as `&[u8; N]` (never a slice of unknown length)
//! and an offset from [`crate::offsets`]. The received bytes only ever become *values*; no
//! index depends on them. The compile-time checks in `offsets` place every field inside
//! its datagram, so the slicing below cannot go out of bounds.
//!
//! Floats are moved as raw bits (`from_le_bytes` / `to_le_bytes`), so NaN payloads and
//! signed zeros survive a round trip.

/// Copies `K` bytes starting at `off`.
#[inline(always)]
fn take<const K: usize, const N: usize>(buf: &[u8; N], off: usize) -> [u8; K] {
    let mut out = [0u8; K];
    out.copy_from_slice(&buf[off..off + K]);
    out
}

/// Reads a u16 at `off`.
#[inline]
pub(crate) fn get_u16<const N: usize>(buf: &[u8; N], off: usize) -> u16 {
    u16::from_le_bytes(take(buf, off))
}

/// Reads a u32 at `off`.
#[inline]
pub(crate) fn get_u32<const N: usize>(buf: &[u8; N], off: usize) -> u32 {
    u32::from_le_bytes(take(buf, off))
}

/// Reads an f32 at `off`.
#[inline]
pub(crate) fn get_f32<const N: usize>(buf: &[u8; N], off: usize) -> f32 {
    f32::from_le_bytes(take(buf, off))
}

/// Reads `K` consecutive f32 starting at `off`.
#[inline]
pub(crate) fn get_f32s<const K: usize, const N: usize>(buf: &[u8; N], off: usize) -> [f32; K] {
    core::array::from_fn(|i| get_f32(buf, off + 4 * i))
}

/// Reads `K` consecutive i32 starting at `off`.
#[inline]
pub(crate) fn get_i32s<const K: usize, const N: usize>(buf: &[u8; N], off: usize) -> [i32; K] {
    core::array::from_fn(|i| i32::from_le_bytes(take(buf, off + 4 * i)))
}

/// Writes `bytes` starting at `off`.
#[inline(always)]
fn put<const K: usize, const N: usize>(buf: &mut [u8; N], off: usize, bytes: [u8; K]) {
    buf[off..off + K].copy_from_slice(&bytes);
}

/// Writes a u16 at `off`.
#[inline]
pub(crate) fn put_u16<const N: usize>(buf: &mut [u8; N], off: usize, value: u16) {
    put(buf, off, value.to_le_bytes());
}

/// Writes a u32 at `off`.
#[inline]
pub(crate) fn put_u32<const N: usize>(buf: &mut [u8; N], off: usize, value: u32) {
    put(buf, off, value.to_le_bytes());
}

/// Writes an f32 at `off`.
#[inline]
pub(crate) fn put_f32<const N: usize>(buf: &mut [u8; N], off: usize, value: f32) {
    put(buf, off, value.to_le_bytes());
}

/// Writes `K` consecutive f32 starting at `off`.
#[inline]
pub(crate) fn put_f32s<const K: usize, const N: usize>(
    buf: &mut [u8; N],
    off: usize,
    values: &[f32; K],
) {
    for (i, value) in values.iter().enumerate() {
        put_f32(buf, off + 4 * i, *value);
    }
}

/// Writes `K` consecutive i32 starting at `off`.
#[inline]
pub(crate) fn put_i32s<const K: usize, const N: usize>(
    buf: &mut [u8; N],
    off: usize,
    values: &[i32; K],
) {
    for (i, value) in values.iter().enumerate() {
        put(buf, off + 4 * i, value.to_le_bytes());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn integers_are_little_endian() {
        let mut buf = [0u8; 8];
        put_u16(&mut buf, 0, 0x0394);
        put_u32(&mut buf, 4, 0x4049_0FDB);
        assert_eq!(buf, [0x94, 0x03, 0, 0, 0xDB, 0x0F, 0x49, 0x40]);
        assert_eq!(get_u16(&buf, 0), 916);
        assert_eq!(get_u32(&buf, 4), 0x4049_0FDB);
    }

    #[test]
    fn float_byte_order_self_check() {
        // The byte-order self-check of the protocol: 0x40490FDB is pi as an f32.
        let buf = [0xDB, 0x0F, 0x49, 0x40];
        let pi = get_f32(&buf, 0);
        assert_eq!(pi, core::f32::consts::PI);
    }

    #[test]
    fn arrays_round_trip_bitwise() {
        let mut buf = [0u8; 32];
        let floats = [f32::from_bits(0x7FC0_1234), -0.0, f32::INFINITY, 1.5];
        put_f32s(&mut buf, 0, &floats);
        put_i32s(&mut buf, 16, &[-1, i32::MIN, i32::MAX, 7]);
        let back: [f32; 4] = get_f32s(&buf, 0);
        for (a, b) in floats.iter().zip(back.iter()) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
        assert_eq!(get_i32s::<4, 32>(&buf, 16), [-1, i32::MIN, i32::MAX, 7]);
        assert_eq!(&buf[16..20], &[0xFF; 4]);
    }
}
