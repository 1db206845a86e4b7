//! Golden datagrams built byte by byte from the layout table in
//! FRI 1.x measurement and command datagrams (`fri-protocol`'s crate docs), with the offsets written here as literal
//! numbers (deliberately not taken from `fri_protocol::offsets`), then decoded, checked
//! field by field, and re-encoded.
//!
//! Each float array at offset `o` holds `o + 0.25 * i` in element `i`, so every float in
//! the datagram is distinct and names its own offset. Every byte is written exactly once;
//! the builder checks that the table has no overlap and no hole.

use fri_protocol::{
    CMD_DATAGRAM_ID, CMD_SIZE, CmdDatagram, CommandFlags, ControlStrategy, FriState,
    MSR_DATAGRAM_ID, MSR_SIZE, MsrDatagram, Quality,
};

/// A zeroed datagram buffer that records which bytes were written.
struct Golden<const N: usize> {
    buf: [u8; N],
    written: [bool; N],
}

impl<const N: usize> Golden<N> {
    fn new() -> Self {
        Self { buf: [0; N], written: [false; N] }
    }

    fn bytes(&mut self, off: usize, bytes: &[u8]) {
        for (k, b) in bytes.iter().enumerate() {
            assert!(!self.written[off + k], "byte {} written twice", off + k);
            self.written[off + k] = true;
            self.buf[off + k] = *b;
        }
    }

    fn u16(&mut self, off: usize, v: u16) {
        self.bytes(off, &v.to_le_bytes());
    }

    fn u32(&mut self, off: usize, v: u32) {
        self.bytes(off, &v.to_le_bytes());
    }

    fn f32(&mut self, off: usize, v: f32) {
        self.bytes(off, &v.to_le_bytes());
    }

    /// `n` floats at `off`, element `i` = `off + 0.25 i`.
    fn ramp(&mut self, off: usize, n: usize) {
        for i in 0..n {
            self.f32(off + 4 * i, ramp_value(off, i));
        }
    }

    fn finish(self) -> [u8; N] {
        let holes: Vec<usize> = (0..N).filter(|&k| !self.written[k]).collect();
        assert!(holes.is_empty(), "bytes never written: {holes:?}");
        self.buf
    }
}

fn ramp_value(off: usize, i: usize) -> f32 {
    off as f32 + 0.25 * i as f32
}

fn ramp<const K: usize>(off: usize) -> [f32; K] {
    core::array::from_fn(|i| ramp_value(off, i))
}

fn assert_ramp(actual: &[f32], off: usize, what: &str) {
    for (i, v) in actual.iter().enumerate() {
        assert_eq!(
            v.to_bits(),
            ramp_value(off, i).to_bits(),
            "{what}[{i}]: got {v}, expected {}",
            ramp_value(off, i)
        );
    }
}

/// The KRL block (offsets 8..140) shared by both datagrams; `fill` is `fill`.
fn write_krl<const N: usize>(g: &mut Golden<N>, fill: u16) {
    g.ramp(8, 16); // realData[16]
    for i in 0..16 {
        g.bytes(72 + 4 * i, &(-1000 - 72 - i as i32).to_le_bytes()); // intData[16]
    }
    g.u16(136, 0xA5C3); // boolData
    g.u16(138, fill); // fill
}

fn golden_msr(fill: u16) -> [u8; 916] {
    let mut g = Golden::<916>::new();
    // Header.
    g.u16(0, 0x1234); // sendSeqCount
    g.u16(2, 0xABCD); // reflSeqCount
    g.u16(4, 916); // packetSize
    g.u16(6, 0x2006); // datagramId
    write_krl(&mut g, fill);
    // Interface state.
    g.f32(140, 140.0); // timestamp
    g.u16(144, 2); // state = CMD
    g.u16(146, 3); // quality = PERFECT
    g.f32(148, 148.0); // desiredMsrSampleTime
    g.f32(152, 152.0); // desiredCmdSampleTime
    g.f32(156, 156.0); // safetyLimits
    g.f32(160, 160.0); // stat.answerRate
    g.f32(164, 164.0); // stat.latency
    g.f32(168, 168.0); // stat.jitter
    g.f32(172, 172.0); // stat.missRate
    g.u32(176, 0xDEAD_BEEF); // stat.missCounter
    // Robot state.
    g.u16(180, 0x007F); // power
    g.u16(182, 3); // control = JNT_IMP
    g.u16(184, 0x0102); // error
    g.u16(186, 0x0304); // warning
    g.ramp(188, 7); // temperature[7]
    // Robot data.
    g.ramp(216, 7); // msrJntPos
    g.ramp(244, 12); // msrCartPos
    g.ramp(292, 7); // cmdJntPos
    g.ramp(320, 7); // cmdJntPosFriOffset
    g.ramp(348, 12); // cmdCartPos
    g.ramp(396, 12); // cmdCartPosFriOffset
    g.ramp(444, 7); // msrJntTrq
    g.ramp(472, 7); // estExtJntTrq
    g.ramp(500, 6); // estExtTcpFT
    g.ramp(524, 42); // jacobian
    g.ramp(692, 49); // massMatrix
    g.ramp(888, 7); // gravity
    g.finish()
}

fn golden_cmd(fill: u16) -> [u8; 376] {
    let mut g = Golden::<376>::new();
    g.u16(0, 0x4321); // sendSeqCount
    g.u16(2, 0x1234); // reflSeqCount
    g.u16(4, 376); // packetSize
    g.u16(6, 0x1005); // datagramId
    write_krl(&mut g, fill);
    g.u32(140, 0x8000_3537); // cmdFlags, with bits that have no name
    g.ramp(144, 7); // jntPos
    g.ramp(172, 12); // cartPos
    g.ramp(220, 7); // addJntTrq
    g.ramp(248, 6); // addTcpFT
    g.ramp(272, 7); // jntStiffness
    g.ramp(300, 7); // jntDamping
    g.ramp(328, 6); // cartStiffness
    g.ramp(352, 6); // cartDamping
    g.finish()
}

#[test]
fn sizes_and_ids_match_the_reference() {
    assert_eq!(MSR_SIZE, 916);
    assert_eq!(CMD_SIZE, 376);
    assert_eq!(MSR_DATAGRAM_ID, 0x2006);
    assert_eq!(CMD_DATAGRAM_ID, 0x1005);
    assert_eq!(fri_protocol::DEFAULT_PORT, 49938);
    assert_eq!(fri_protocol::NUM_JOINTS, 7);
    assert_eq!(fri_protocol::USER_DATA_SIZE, 16);
}

#[test]
fn golden_msr_decodes_field_by_field() {
    let bytes = golden_msr(0);
    assert_eq!(&bytes[4..6], &[0x94, 0x03]);
    assert_eq!(&bytes[6..8], &[0x06, 0x20]);
    let m = MsrDatagram::decode(&bytes).expect("golden measurement decodes");

    assert_eq!(m.header.send_seq_count, 0x1234);
    assert_eq!(m.header.refl_seq_count, 0xABCD);
    assert_eq!(m.header.packet_size, 916);
    assert_eq!(m.header.datagram_id, 0x2006);

    assert_ramp(&m.krl.real_data, 8, "krl.real_data");
    for (i, v) in m.krl.int_data.iter().enumerate() {
        assert_eq!(*v, -1072 - i as i32, "krl.int_data[{i}]");
    }
    assert_eq!(m.krl.bool_data, 0xA5C3);

    let intf = &m.interface;
    assert_eq!(intf.timestamp, 140.0);
    assert_eq!(intf.state, FriState::Command);
    assert_eq!(intf.quality, Quality::Perfect);
    assert_eq!(intf.desired_msr_sample_time, 148.0);
    assert_eq!(intf.desired_cmd_sample_time, 152.0);
    assert_eq!(intf.safety_limits, 156.0);
    assert_eq!(intf.statistics.answer_rate, 160.0);
    assert_eq!(intf.statistics.latency, 164.0);
    assert_eq!(intf.statistics.jitter, 168.0);
    assert_eq!(intf.statistics.miss_rate, 172.0);
    assert_eq!(intf.statistics.miss_counter, 0xDEAD_BEEF);

    assert_eq!(m.robot.power, 0x007F);
    assert!(m.robot.is_powered());
    assert_eq!(m.robot.control, ControlStrategy::JointImpedance);
    assert_eq!(m.robot.error, 0x0102);
    assert_eq!(m.robot.warning, 0x0304);
    assert_ramp(&m.robot.temperature, 188, "robot.temperature");

    let d = &m.data;
    assert_ramp(&d.msr_jnt_pos, 216, "msr_jnt_pos");
    assert_ramp(&d.msr_cart_pos.0, 244, "msr_cart_pos");
    assert_ramp(&d.cmd_jnt_pos, 292, "cmd_jnt_pos");
    assert_ramp(&d.cmd_jnt_pos_fri_offset, 320, "cmd_jnt_pos_fri_offset");
    assert_ramp(&d.cmd_cart_pos.0, 348, "cmd_cart_pos");
    assert_ramp(&d.cmd_cart_pos_fri_offset.0, 396, "cmd_cart_pos_fri_offset");
    assert_ramp(&d.msr_jnt_trq, 444, "msr_jnt_trq");
    assert_ramp(&d.est_ext_jnt_trq, 472, "est_ext_jnt_trq");
    assert_ramp(&d.est_ext_tcp_ft.0, 500, "est_ext_tcp_ft");
    assert_ramp(&d.jacobian.0, 524, "jacobian");
    assert_ramp(&d.mass_matrix.0, 692, "mass_matrix");
    assert_ramp(&d.gravity, 888, "gravity");

    // The helpers read the documented slots of the golden data.
    let p = d.msr_cart_pos.translation();
    assert_eq!((p.x, p.y, p.z), (244.75, 245.75, 246.75));
    let r = d.msr_cart_pos.rotation();
    assert_eq!((r[(0, 0)], r[(0, 2)], r[(1, 0)], r[(2, 2)]), (244.0, 244.5, 245.0, 246.5));
    let torque = d.est_ext_tcp_ft.angular(); // Tx Ty Tz from wire slots 5, 4, 3
    assert_eq!((torque.x, torque.y, torque.z), (501.25, 501.0, 500.75));
    let force = d.est_ext_tcp_ft.linear();
    assert_eq!((force.x, force.y, force.z), (500.0, 500.25, 500.5));
    let jk = d.jacobian.to_kuka_order();
    assert_eq!(jk[(0, 0)], 524.0);
    assert_eq!(jk[(1, 0)], 524.0 + 0.25 * 7.0);
    assert_eq!(jk[(5, 6)], 524.0 + 0.25 * 41.0);
    let jc = d.jacobian.to_conventional();
    assert_eq!(jc[(3, 0)], 524.0 + 0.25 * 35.0); // rx row = wire row 5
    assert_eq!(jc[(5, 0)], 524.0 + 0.25 * 21.0); // rz row = wire row 3
    let mm = d.mass_matrix.to_matrix();
    assert_eq!(mm[(0, 1)], 692.25);
    assert_eq!(mm[(1, 0)], 692.0 + 0.25 * 7.0);
    let mirror = d.mirror_jnt_pos();
    assert_eq!(mirror[0], 292.0 + 320.0);
    assert_eq!(mirror[6], 293.5 + 321.5);

    // Re-encoded to identical bytes.
    let mut out = [0xEEu8; MSR_SIZE];
    m.encode(&mut out);
    assert_eq!(out, bytes);
    assert_eq!(m.to_bytes(), bytes);
}

#[test]
fn golden_msr_fill_is_ignored_and_encoded_as_zero() {
    let with_fill = golden_msr(0xBEEF);
    let m = MsrDatagram::decode(&with_fill).unwrap();
    assert_eq!(m, MsrDatagram::decode(&golden_msr(0)).unwrap());
    let out = m.to_bytes();
    assert_eq!(&out[138..140], &[0, 0]);
    assert_eq!(out, golden_msr(0));
}

#[test]
fn golden_cmd_decodes_field_by_field() {
    let bytes = golden_cmd(0);
    assert_eq!(&bytes[4..6], &[0x78, 0x01]);
    assert_eq!(&bytes[6..8], &[0x05, 0x10]);
    let c = CmdDatagram::decode(&bytes).expect("golden command decodes");

    assert_eq!(c.header.send_seq_count, 0x4321);
    assert_eq!(c.header.refl_seq_count, 0x1234);
    assert_eq!(c.header.packet_size, 376);
    assert_eq!(c.header.datagram_id, 0x1005);

    assert_ramp(&c.krl.real_data, 8, "krl.real_data");
    for (i, v) in c.krl.int_data.iter().enumerate() {
        assert_eq!(*v, -1072 - i as i32, "krl.int_data[{i}]");
    }
    assert_eq!(c.krl.bool_data, 0xA5C3);

    let k = &c.command;
    assert_eq!(k.flags.bits(), 0x8000_3537);
    assert!(k.flags.contains(CommandFlags::JOINT_IMPEDANCE));
    assert!(k.flags.contains(CommandFlags::CARTESIAN_IMPEDANCE));
    assert_ramp(&k.jnt_pos, 144, "jnt_pos");
    assert_ramp(&k.cart_pos.0, 172, "cart_pos");
    assert_ramp(&k.add_jnt_trq, 220, "add_jnt_trq");
    assert_ramp(&k.add_tcp_ft.0, 248, "add_tcp_ft");
    assert_ramp(&k.jnt_stiffness, 272, "jnt_stiffness");
    assert_ramp(&k.jnt_damping, 300, "jnt_damping");
    assert_ramp(&k.cart_stiffness.0, 328, "cart_stiffness");
    assert_ramp(&k.cart_damping.0, 352, "cart_damping");

    let mut out = [0xEEu8; CMD_SIZE];
    c.encode(&mut out);
    assert_eq!(out, bytes);
    assert_eq!(c.to_bytes(), bytes);
}

#[test]
fn golden_cmd_fill_is_ignored_and_encoded_as_zero() {
    let c = CmdDatagram::decode(&golden_cmd(0x0101)).unwrap();
    assert_eq!(c, CmdDatagram::decode(&golden_cmd(0)).unwrap());
    assert_eq!(c.to_bytes(), golden_cmd(0));
}

#[test]
fn struct_built_by_hand_encodes_to_the_golden_bytes() {
    // The other direction: fill the structs from the same table, encode, compare.
    let mut c = CmdDatagram::default();
    c.header.send_seq_count = 0x4321;
    c.header.refl_seq_count = 0x1234;
    c.krl.real_data = ramp(8);
    c.krl.int_data = core::array::from_fn(|i| -1072 - i as i32);
    c.krl.bool_data = 0xA5C3;
    c.command.flags = CommandFlags::from_bits_retain(0x8000_3537);
    c.command.jnt_pos = ramp(144);
    c.command.cart_pos.0 = ramp(172);
    c.command.add_jnt_trq = ramp(220);
    c.command.add_tcp_ft.0 = ramp(248);
    c.command.jnt_stiffness = ramp(272);
    c.command.jnt_damping = ramp(300);
    c.command.cart_stiffness.0 = ramp(328);
    c.command.cart_damping.0 = ramp(352);
    assert_eq!(c.to_bytes(), golden_cmd(0));

    let default_msr = MsrDatagram::default().to_bytes();
    assert_eq!(&default_msr[..8], &[0, 0, 0, 0, 0x94, 0x03, 0x06, 0x20]);
    assert!(default_msr[8..].iter().all(|&b| b == 0));
    let default_cmd = CmdDatagram::default().to_bytes();
    assert_eq!(&default_cmd[..8], &[0, 0, 0, 0, 0x78, 0x01, 0x05, 0x10]);
    assert!(default_cmd[8..].iter().all(|&b| b == 0));
}
