//! The command datagram (remote → controller, 376 bytes, id 0x1005).

use crate::error::{DecodeError, NonFinite, check_finite_slice};
use crate::geometry::{CartVector, Frame};
use crate::header::{Header, KrlData};
use crate::offsets::cmd as off;
use crate::types::CommandFlags;
use crate::wire::{get_f32s, get_u32, put_f32s, put_u32};
use crate::{CMD_DATAGRAM_ID, CMD_SIZE, NUM_JOINTS};

/// The commanded values (236 bytes at offset 140).
///
/// Only the arrays selected by [`flags`](Self::flags) are used by the controller, but all
/// are always sent. Cartesian quantities are in the task frame (`$stiffness.taskframe`).
#[derive(Clone, Copy, PartialEq, Debug, Default)]
pub struct CommandData {
    /// `cmdFlags`: which of the arrays below are valid; u32, offset 140. Change only in
    /// monitor mode.
    pub flags: CommandFlags,
    /// `jntPos`: commanded joint angles \[rad\]; f32 ×7, offset 144. Flag `JNT_POS`.
    pub jnt_pos: [f32; NUM_JOINTS],
    /// `cartPos`: commanded TCP frame (translation \[m\]); f32 ×12, offset 172.
    /// Flag `CART_POS`.
    pub cart_pos: Frame,
    /// `addJntTrq`: torque added to the controller's own joint torque \[Nm\]; f32 ×7,
    /// offset 220. Flag `JNT_TRQ`.
    pub add_jnt_trq: [f32; NUM_JOINTS],
    /// `addTcpFT`: wrench added at the TCP, Fx Fy Fz \[N\] then Tz Ty Tx \[Nm\]; f32 ×6,
    /// offset 248. Flag `TCP_FT`.
    pub add_tcp_ft: CartVector,
    /// `jntStiffness`: joint stiffness [Nm/rad]; f32 ×7, offset 272. Flag `JNT_STIFF`.
    pub jnt_stiffness: [f32; NUM_JOINTS],
    /// `jntDamping`: normalised joint damping (dimensionless, typically 0.7); f32 ×7,
    /// offset 300. Flag `JNT_DAMP`.
    pub jnt_damping: [f32; NUM_JOINTS],
    /// `cartStiffness`: Cartesian stiffness, Cx Cy Cz [N/m] then Ca (about z), Cb (about y),
    /// Cc (about x) [Nm/rad]; f32 ×6, offset 328. Flag `CART_STIFF`.
    pub cart_stiffness: CartVector,
    /// `cartDamping`: normalised Cartesian damping (dimensionless), Dx Dy Dz then Da (about
    /// z), Db (about y), Dc (about x); f32 ×6, offset 352. Flag `CART_DAMP`.
    pub cart_damping: CartVector,
}

impl CommandData {
    /// Checks every float of the command block (fields `"command.*"`), in wire order.
    ///
    /// # Errors
    ///
    /// [`NonFinite`] naming the first NaN or infinite value.
    pub fn check_finite(&self) -> Result<(), NonFinite> {
        check_finite_slice("command.jnt_pos", &self.jnt_pos)?;
        check_finite_slice("command.cart_pos", &self.cart_pos.0)?;
        check_finite_slice("command.add_jnt_trq", &self.add_jnt_trq)?;
        check_finite_slice("command.add_tcp_ft", &self.add_tcp_ft.0)?;
        check_finite_slice("command.jnt_stiffness", &self.jnt_stiffness)?;
        check_finite_slice("command.jnt_damping", &self.jnt_damping)?;
        check_finite_slice("command.cart_stiffness", &self.cart_stiffness.0)?;
        check_finite_slice("command.cart_damping", &self.cart_damping.0)
    }
}

/// The command datagram, sent by the remote in answer to every measurement (376 bytes,
/// id 0x1005).
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct CmdDatagram {
    /// Header, offset 0..8. `refl_seq_count` must be the `send_seq_count` of the
    /// measurement being answered; [`SendCounter::reply_header`](crate::SendCounter::reply_header)
    /// builds it.
    pub header: Header,
    /// KRL user data (`$FRI_FRM_*`), offset 8..140.
    pub krl: KrlData,
    /// The commanded values, offset 140..376.
    pub command: CommandData,
}

impl Default for CmdDatagram {
    /// All zeros and no flags, with a valid command header (size 376, id 0x1005,
    /// counters 0).
    fn default() -> Self {
        Self { header: Header::cmd(0, 0), krl: KrlData::default(), command: CommandData::default() }
    }
}

impl CmdDatagram {
    /// Decodes a received UDP payload (used by the simulated controller).
    ///
    /// # Errors
    ///
    /// Checked in this order, the first failure is returned:
    /// - [`DecodeError::WrongLength`] if `bytes.len() != 376`;
    /// - [`DecodeError::WrongDatagramId`] if the id at offset 6 is not 0x1005;
    /// - [`DecodeError::PacketSizeMismatch`] if `packetSize` at offset 4 is not 376.
    ///
    /// The flags are kept as they are, unknown bits included. Floats are not checked here;
    /// call [`check_finite`](Self::check_finite).
    ///
    /// # Panics
    ///
    /// Never, whatever the input.
    ///
    /// # Real-time
    ///
    /// No allocation, no lock, no system call; a fixed amount of work.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let buf: &[u8; CMD_SIZE] = bytes
            .try_into()
            .map_err(|_| DecodeError::WrongLength { expected: CMD_SIZE, actual: bytes.len() })?;
        Self::decode_array(buf)
    }

    /// Decodes a buffer already known to be 376 bytes long.
    ///
    /// # Errors
    ///
    /// As [`decode`](Self::decode), except that the length is right by type.
    ///
    /// # Panics
    ///
    /// Never.
    ///
    /// # Real-time
    ///
    /// No allocation, no lock, no system call.
    pub fn decode_array(buf: &[u8; CMD_SIZE]) -> Result<Self, DecodeError> {
        let header = Header::decode_checked(buf, CMD_DATAGRAM_ID)?;
        let krl = KrlData::decode(buf);
        let command = CommandData {
            flags: CommandFlags::from_bits_retain(get_u32(buf, off::CMD_FLAGS)),
            jnt_pos: get_f32s(buf, off::JNT_POS),
            cart_pos: Frame(get_f32s(buf, off::CART_POS)),
            add_jnt_trq: get_f32s(buf, off::ADD_JNT_TRQ),
            add_tcp_ft: CartVector(get_f32s(buf, off::ADD_TCP_FT)),
            jnt_stiffness: get_f32s(buf, off::JNT_STIFFNESS),
            jnt_damping: get_f32s(buf, off::JNT_DAMPING),
            cart_stiffness: CartVector(get_f32s(buf, off::CART_STIFFNESS)),
            cart_damping: CartVector(get_f32s(buf, off::CART_DAMPING)),
        };
        Ok(Self { header, krl, command })
    }

    /// Encodes the datagram into `buf`, overwriting all 376 bytes.
    ///
    /// Every field is written as it is, the header included (use
    /// [`SendCounter::reply_header`](crate::SendCounter::reply_header) or [`Header::cmd`]
    /// for a valid one); the KRL `fill` bytes are written as 0. Nothing is checked: call
    /// [`check_finite`](Self::check_finite) before sending.
    ///
    /// # Panics
    ///
    /// Never.
    ///
    /// # Real-time
    ///
    /// No allocation, no lock, no system call.
    pub fn encode(&self, buf: &mut [u8; CMD_SIZE]) {
        self.header.encode(buf);
        self.krl.encode(buf);
        let c = &self.command;
        put_u32(buf, off::CMD_FLAGS, c.flags.bits());
        put_f32s(buf, off::JNT_POS, &c.jnt_pos);
        put_f32s(buf, off::CART_POS, &c.cart_pos.0);
        put_f32s(buf, off::ADD_JNT_TRQ, &c.add_jnt_trq);
        put_f32s(buf, off::ADD_TCP_FT, &c.add_tcp_ft.0);
        put_f32s(buf, off::JNT_STIFFNESS, &c.jnt_stiffness);
        put_f32s(buf, off::JNT_DAMPING, &c.jnt_damping);
        put_f32s(buf, off::CART_STIFFNESS, &c.cart_stiffness.0);
        put_f32s(buf, off::CART_DAMPING, &c.cart_damping.0);
    }

    /// Encodes the datagram into a new array (see [`encode`](Self::encode)).
    ///
    /// # Real-time
    ///
    /// No allocation (the array is returned by value).
    pub fn to_bytes(&self) -> [u8; CMD_SIZE] {
        let mut buf = [0u8; CMD_SIZE];
        self.encode(&mut buf);
        buf
    }

    /// Checks every float of the datagram, in wire order, for NaN and ±∞. The daemon must
    /// never send a non-finite value.
    ///
    /// # Errors
    ///
    /// [`NonFinite`] naming the first bad value: `"krl.real_data"` or one of the
    /// `"command.*"` fields (the Rust field names), its index and the value.
    ///
    /// # Real-time
    ///
    /// No allocation, no lock, no system call.
    pub fn check_finite(&self) -> Result<(), NonFinite> {
        self.krl.check_finite()?;
        self.command.check_finite()
    }
}
