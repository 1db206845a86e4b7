//! Absolute byte offset of every field in the two datagrams.
//!
//! These constants *are* the layout: the encoder and decoder read and write through them,
//! and each field's doc comment in [`MsrDatagram`](crate::MsrDatagram) and
//! [`CmdDatagram`](crate::CmdDatagram) names the same number. Offsets count from the first
//! byte of the UDP payload. Array fields store their elements back to back (4 bytes each),
//! so element `i` of an array at offset `o` starts at `o + 4 * i`.
//!
//! The header ([`header`]) and the KRL user data ([`krl`]) sit at the same place in both
//! datagrams; the rest differs ([`msr`], [`cmd`]). Compile-time assertions at the bottom
//! of this file check that the fields follow each other without gaps and end exactly at
//! [`MSR_SIZE`](crate::MSR_SIZE) and [`CMD_SIZE`](crate::CMD_SIZE), so no field can lie
//! outside its datagram.

/// Header, 8 bytes, the same in both datagrams.
pub mod header {
    /// `sendSeqCount`, u16: the sender's own packet counter.
    pub const SEND_SEQ_COUNT: usize = 0;
    /// `reflSeqCount`, u16: the last `sendSeqCount` received from the peer.
    pub const REFL_SEQ_COUNT: usize = 2;
    /// `packetSize`, u16: size of the whole datagram in bytes.
    pub const PACKET_SIZE: usize = 4;
    /// `datagramId`, u16: which datagram (and protocol version) this is.
    pub const DATAGRAM_ID: usize = 6;
    /// Size of the header in bytes.
    pub const SIZE: usize = 8;
}

/// KRL user data, 132 bytes, the same place in both datagrams.
pub mod krl {
    /// `realData[16]`, f32 ×16.
    pub const REAL_DATA: usize = 8;
    /// `intData[16]`, i32 ×16.
    pub const INT_DATA: usize = 72;
    /// `boolData`, u16 bit set.
    pub const BOOL_DATA: usize = 136;
    /// `fill`, u16 padding (written as 0, ignored when read).
    pub const FILL: usize = 138;
    /// End of the KRL block (first byte after it).
    pub const END: usize = 140;
}

/// Fields of the measurement datagram after the KRL block.
pub mod msr {
    /// `intf.timestamp`, f32 \[s\].
    pub const TIMESTAMP: usize = 140;
    /// `intf.state`, u16 FRI state.
    pub const STATE: usize = 144;
    /// `intf.quality`, u16 communication quality.
    pub const QUALITY: usize = 146;
    /// `intf.desiredMsrSampleTime`, f32 \[s\].
    pub const DESIRED_MSR_SAMPLE_TIME: usize = 148;
    /// `intf.desiredCmdSampleTime`, f32 \[s\].
    pub const DESIRED_CMD_SAMPLE_TIME: usize = 152;
    /// `intf.safetyLimits`, f32.
    pub const SAFETY_LIMITS: usize = 156;
    /// `intf.stat.answerRate`, f32.
    pub const ANSWER_RATE: usize = 160;
    /// `intf.stat.latency`, f32 \[s\].
    pub const LATENCY: usize = 164;
    /// `intf.stat.jitter`, f32 \[s\].
    pub const JITTER: usize = 168;
    /// `intf.stat.missRate`, f32.
    pub const MISS_RATE: usize = 172;
    /// `intf.stat.missCounter`, u32.
    pub const MISS_COUNTER: usize = 176;
    /// `robot.power`, u16 drive power bits.
    pub const POWER: usize = 180;
    /// `robot.control`, u16 active control strategy.
    pub const CONTROL: usize = 182;
    /// `robot.error`, u16 drive error bits.
    pub const ERROR: usize = 184;
    /// `robot.warning`, u16 drive warning bits.
    pub const WARNING: usize = 186;
    /// `robot.temperature[7]`, f32 ×7.
    pub const TEMPERATURE: usize = 188;
    /// `data.msrJntPos[7]`, f32 ×7 \[rad\].
    pub const MSR_JNT_POS: usize = 216;
    /// `data.msrCartPos[12]`, f32 ×12 frame.
    pub const MSR_CART_POS: usize = 244;
    /// `data.cmdJntPos[7]`, f32 ×7 \[rad\].
    pub const CMD_JNT_POS: usize = 292;
    /// `data.cmdJntPosFriOffset[7]`, f32 ×7 \[rad\].
    pub const CMD_JNT_POS_FRI_OFFSET: usize = 320;
    /// `data.cmdCartPos[12]`, f32 ×12 frame.
    pub const CMD_CART_POS: usize = 348;
    /// `data.cmdCartPosFriOffset[12]`, f32 ×12 frame.
    pub const CMD_CART_POS_FRI_OFFSET: usize = 396;
    /// `data.msrJntTrq[7]`, f32 ×7 \[Nm\].
    pub const MSR_JNT_TRQ: usize = 444;
    /// `data.estExtJntTrq[7]`, f32 ×7 \[Nm\].
    pub const EST_EXT_JNT_TRQ: usize = 472;
    /// `data.estExtTcpFT[6]`, f32 ×6 [N, Nm].
    pub const EST_EXT_TCP_FT: usize = 500;
    /// `data.jacobian[42]`, f32 ×42, 6×7 row-major.
    pub const JACOBIAN: usize = 524;
    /// `data.massMatrix[49]`, f32 ×49, 7×7 row-major.
    pub const MASS_MATRIX: usize = 692;
    /// `data.gravity[7]`, f32 ×7 \[Nm\].
    pub const GRAVITY: usize = 888;
}

/// Fields of the command datagram after the KRL block.
pub mod cmd {
    /// `cmd.cmdFlags`, u32 bit set.
    pub const CMD_FLAGS: usize = 140;
    /// `cmd.jntPos[7]`, f32 ×7 \[rad\].
    pub const JNT_POS: usize = 144;
    /// `cmd.cartPos[12]`, f32 ×12 frame.
    pub const CART_POS: usize = 172;
    /// `cmd.addJntTrq[7]`, f32 ×7 \[Nm\].
    pub const ADD_JNT_TRQ: usize = 220;
    /// `cmd.addTcpFT[6]`, f32 ×6 [N, Nm].
    pub const ADD_TCP_FT: usize = 248;
    /// `cmd.jntStiffness[7]`, f32 ×7 [Nm/rad].
    pub const JNT_STIFFNESS: usize = 272;
    /// `cmd.jntDamping[7]`, f32 ×7, normalised.
    pub const JNT_DAMPING: usize = 300;
    /// `cmd.cartStiffness[6]`, f32 ×6 [N/m, Nm/rad].
    pub const CART_STIFFNESS: usize = 328;
    /// `cmd.cartDamping[6]`, f32 ×6, normalised.
    pub const CART_DAMPING: usize = 352;
}

// ---- compile-time layout checks -------------------------------------------------------
//
// Each field must start where the previous one ends, and the last one must end at the
// datagram size. A wrong constant above fails the build here.

const F32: usize = 4;
const U16: usize = 2;
const U32: usize = 4;
const J: usize = crate::NUM_JOINTS;
const U: usize = crate::USER_DATA_SIZE;

const _: () = {
    assert!(header::SEND_SEQ_COUNT == 0);
    assert!(header::REFL_SEQ_COUNT == header::SEND_SEQ_COUNT + U16);
    assert!(header::PACKET_SIZE == header::REFL_SEQ_COUNT + U16);
    assert!(header::DATAGRAM_ID == header::PACKET_SIZE + U16);
    assert!(header::SIZE == header::DATAGRAM_ID + U16);

    assert!(krl::REAL_DATA == header::SIZE);
    assert!(krl::INT_DATA == krl::REAL_DATA + U * F32);
    assert!(krl::BOOL_DATA == krl::INT_DATA + U * 4);
    assert!(krl::FILL == krl::BOOL_DATA + U16);
    assert!(krl::END == krl::FILL + U16);
    assert!(krl::END - header::SIZE == 132);

    assert!(msr::TIMESTAMP == krl::END);
    assert!(msr::STATE == msr::TIMESTAMP + F32);
    assert!(msr::QUALITY == msr::STATE + U16);
    assert!(msr::DESIRED_MSR_SAMPLE_TIME == msr::QUALITY + U16);
    assert!(msr::DESIRED_CMD_SAMPLE_TIME == msr::DESIRED_MSR_SAMPLE_TIME + F32);
    assert!(msr::SAFETY_LIMITS == msr::DESIRED_CMD_SAMPLE_TIME + F32);
    assert!(msr::ANSWER_RATE == msr::SAFETY_LIMITS + F32);
    assert!(msr::LATENCY == msr::ANSWER_RATE + F32);
    assert!(msr::JITTER == msr::LATENCY + F32);
    assert!(msr::MISS_RATE == msr::JITTER + F32);
    assert!(msr::MISS_COUNTER == msr::MISS_RATE + F32);
    assert!(msr::POWER == msr::MISS_COUNTER + U32);
    assert!(msr::CONTROL == msr::POWER + U16);
    assert!(msr::ERROR == msr::CONTROL + U16);
    assert!(msr::WARNING == msr::ERROR + U16);
    assert!(msr::TEMPERATURE == msr::WARNING + U16);
    assert!(msr::MSR_JNT_POS == msr::TEMPERATURE + J * F32);
    assert!(msr::MSR_CART_POS == msr::MSR_JNT_POS + J * F32);
    assert!(msr::CMD_JNT_POS == msr::MSR_CART_POS + 12 * F32);
    assert!(msr::CMD_JNT_POS_FRI_OFFSET == msr::CMD_JNT_POS + J * F32);
    assert!(msr::CMD_CART_POS == msr::CMD_JNT_POS_FRI_OFFSET + J * F32);
    assert!(msr::CMD_CART_POS_FRI_OFFSET == msr::CMD_CART_POS + 12 * F32);
    assert!(msr::MSR_JNT_TRQ == msr::CMD_CART_POS_FRI_OFFSET + 12 * F32);
    assert!(msr::EST_EXT_JNT_TRQ == msr::MSR_JNT_TRQ + J * F32);
    assert!(msr::EST_EXT_TCP_FT == msr::EST_EXT_JNT_TRQ + J * F32);
    assert!(msr::JACOBIAN == msr::EST_EXT_TCP_FT + 6 * F32);
    assert!(msr::MASS_MATRIX == msr::JACOBIAN + 6 * J * F32);
    assert!(msr::GRAVITY == msr::MASS_MATRIX + J * J * F32);
    assert!(crate::MSR_SIZE == msr::GRAVITY + J * F32);

    assert!(cmd::CMD_FLAGS == krl::END);
    assert!(cmd::JNT_POS == cmd::CMD_FLAGS + U32);
    assert!(cmd::CART_POS == cmd::JNT_POS + J * F32);
    assert!(cmd::ADD_JNT_TRQ == cmd::CART_POS + 12 * F32);
    assert!(cmd::ADD_TCP_FT == cmd::ADD_JNT_TRQ + J * F32);
    assert!(cmd::JNT_STIFFNESS == cmd::ADD_TCP_FT + 6 * F32);
    assert!(cmd::JNT_DAMPING == cmd::JNT_STIFFNESS + J * F32);
    assert!(cmd::CART_STIFFNESS == cmd::JNT_DAMPING + J * F32);
    assert!(cmd::CART_DAMPING == cmd::CART_STIFFNESS + 6 * F32);
    assert!(crate::CMD_SIZE == cmd::CART_DAMPING + 6 * F32);
};
