//! The datagrams of FRI 1.x, the UDP interface of the KUKA KRC2lr controller (KUKA System
//! Software 5.x "lr", FRI 1.0) for the LWR IV+: typed structs, allocation-free encode and
//! decode, and the sequence-counter rules.
//!
//! This crate does no I/O. The daemon decodes [`MsrDatagram`]s and encodes
//! [`CmdDatagram`]s; the simulated controller does the opposite. It is *not* the
//! Sunrise/iiwa "Fast Robot Interface", which is a different protocol.
//!
//! # The exchange
//!
//! The controller is the clocked side: once the KRL program calls `friOpen(T)` it sends a
//! measurement datagram every `T` ms to the remote (UDP port [`DEFAULT_PORT`] = 49938 by
//! default). The remote answers each one at once with a command datagram, sent to the
//! source address of that measurement, whose header reflects the measurement's counter
//! ([`SendCounter::reply_header`]).
//!
//! | Datagram | Direction | Size | `datagramId` | Blocks (offset) |
//! |---|---|---:|---:|---|
//! | [`MsrDatagram`] | controller → remote | [`MSR_SIZE`] = 916 | [`MSR_DATAGRAM_ID`] = 0x2006 | [`Header`] (0), [`KrlData`] (8), [`InterfaceState`] (140), [`RobotState`] (180), [`RobotData`] (216) |
//! | [`CmdDatagram`] | remote → controller | [`CMD_SIZE`] = 376 | [`CMD_DATAGRAM_ID`] = 0x1005 | [`Header`] (0), [`KrlData`] (8), [`CommandData`] (140) |
//!
//! The byte offset of every field is a constant in [`offsets`], which the codec uses, and
//! is repeated in the field's doc comment together with its type and unit.
//!
//! # Byte order and types
//!
//! Every field is **little-endian**. Floats are IEEE-754 single precision (f32); integers
//! are u16, u32 and i32. The layout has no implicit padding: the only padding is the
//! explicit 2-byte `fill` after the KRL `bool_data` (offset 138), written as 0 and ignored
//! when read. Floats are copied bit for bit, so a NaN survives decode and encode unchanged;
//! use the `check_finite` methods to reject them.
//!
//! # Orders and frames
//!
//! Cartesian quantities are expressed in the frames the KRL program configures
//! (`$stiffness.base`, `$stiffness.tool`, `$stiffness.taskframe`); this crate never
//! changes frames, only orders. Units are SI: m, rad, N, Nm.
//!
//! - **Frame** ([`Frame`]: `msrCartPos`, `cmdCartPos`, `cartPos`, …): 12 f32, the top three
//!   rows of the 4×4 homogeneous matrix, **row-major**:
//!   `[r00 r01 r02 px, r10 r11 r12 py, r20 r21 r22 pz]`. The translation \[m\] is at indices
//!   3, 7, 11; the bottom row `0 0 0 1` is not sent.
//! - **Cartesian 6-vectors** ([`CartVector`]: `estExtTcpFT`, `addTcpFT`, `cartStiffness`,
//!   `cartDamping`): linear x y z first, then rotational **about z, about y, about x**. A
//!   wrench is `Fx Fy Fz Tz Ty Tx`. The conventional order used by the conversions is
//!   x y z, rx ry rz.
//! - **Jacobian** ([`Jacobian`]): 6×7 **row-major** (`J[i][j]` at `7 i + j`), rows
//!   **x y z, rz ry rx**. [`Jacobian::to_conventional`] swaps rows 3 and 5 to give rows
//!   x y z, rx ry rz.
//! - **Mass matrix** ([`MassMatrix`]): 7×7 row-major (`M[i][j]` at `7 i + j`), symmetric.
//! - **Joint arrays**: 7 f32, joint A1 first; KRL arrays `[1..16]` map to Rust indices
//!   `0..16`.
//!
//! # Sequence counters
//!
//! Each side numbers its own packets in `send_seq_count` (+1 per packet, u16, 65535 → 0)
//! and echoes the peer's last number in `refl_seq_count`. See [`seq_diff`],
//! [`SendCounter`] and [`SeqTracker`].
//!
//! # Real-time use
//!
//! Decoding, encoding, `check_finite` and the sequence helpers never allocate, lock or make
//! a system call, and never panic on any input: decode checks the length first and then
//! reads a fixed-size array at constant offsets. The error types are `Copy` and hold no
//! `String`.
//!
//! ```
//! use fri_protocol::{CmdDatagram, CommandFlags, MsrDatagram, SendCounter, CMD_SIZE};
//!
//! # let received = MsrDatagram::default().to_bytes();
//! let msr = MsrDatagram::decode(&received)?;
//! msr.check_finite()?;
//!
//! let mut counter = SendCounter::new(0);
//! let mut cmd = CmdDatagram {
//!     header: counter.reply_header(&msr.header),
//!     ..CmdDatagram::default()
//! };
//! cmd.command.flags = CommandFlags::JOINT_IMPEDANCE;
//! cmd.command.jnt_pos = msr.data.mirror_jnt_pos();
//! cmd.check_finite()?;
//!
//! let mut out = [0u8; CMD_SIZE];
//! cmd.encode(&mut out);
//! assert_eq!(&out[4..8], &[0x78, 0x01, 0x05, 0x10]);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod cmd;
mod error;
mod geometry;
mod header;
pub mod krl;
mod msr;
pub mod offsets;
mod seq;
mod types;
mod wire;

pub use cmd::{CmdDatagram, CommandData};
pub use error::{DecodeError, NonFinite};
pub use geometry::{CartVector, Frame, Jacobian, MassMatrix};
pub use header::{Header, KrlData};
pub use krl::KrlProgram;
pub use msr::{InterfaceState, InterfaceStatistics, MsrDatagram, RobotData, RobotState};
pub use seq::{SendCounter, SeqEvent, SeqStats, SeqTracker, seq_diff};
pub use types::{CommandFlags, ControlStrategy, FriState, Quality};

/// Size of the measurement datagram \[bytes\].
pub const MSR_SIZE: usize = 916;
/// Size of the command datagram \[bytes\].
pub const CMD_SIZE: usize = 376;
/// `datagramId` of the measurement datagram (bytes `06 20` on the wire).
pub const MSR_DATAGRAM_ID: u16 = 0x2006;
/// `datagramId` of the command datagram (bytes `05 10` on the wire).
pub const CMD_DATAGRAM_ID: u16 = 0x1005;
/// Default UDP port of the remote side.
pub const DEFAULT_PORT: u16 = 49938;
/// Number of joints of the LWR.
pub const NUM_JOINTS: usize = 7;
/// Number of entries in each KRL user-data array.
pub const USER_DATA_SIZE: usize = 16;
