//! Every error path of decode and check_finite, with its exact value and message.

use fri_protocol::{CmdDatagram, DecodeError, MsrDatagram, NonFinite};

fn valid_msr() -> [u8; 916] {
    MsrDatagram::default().to_bytes()
}

fn valid_cmd() -> [u8; 376] {
    CmdDatagram::default().to_bytes()
}

fn set_u16(buf: &mut [u8], off: usize, v: u16) {
    buf[off..off + 2].copy_from_slice(&v.to_le_bytes());
}

fn set_f32(buf: &mut [u8], off: usize, v: f32) {
    buf[off..off + 4].copy_from_slice(&v.to_le_bytes());
}

#[test]
fn error_types_are_copy_and_comparable() {
    fn assert_traits<T: Copy + PartialEq + core::fmt::Debug + std::error::Error>() {}
    assert_traits::<DecodeError>();
    assert_traits::<NonFinite>();
    fn assert_eq_trait<T: Eq>() {}
    assert_eq_trait::<DecodeError>();
}

#[test]
fn msr_wrong_length() {
    for len in [0usize, 1, 8, 376, 915, 917, 1832] {
        let bytes = vec![0u8; len];
        let err = MsrDatagram::decode(&bytes).unwrap_err();
        assert_eq!(err, DecodeError::WrongLength { expected: 916, actual: len });
    }
    assert_eq!(
        MsrDatagram::decode(&[]).unwrap_err().to_string(),
        "wrong datagram length: expected 916 bytes, got 0"
    );
    // A command datagram arriving where a measurement is expected.
    assert_eq!(
        MsrDatagram::decode(&valid_cmd()).unwrap_err().to_string(),
        "wrong datagram length: expected 916 bytes, got 376"
    );
}

#[test]
fn cmd_wrong_length() {
    let err = CmdDatagram::decode(&valid_msr()).unwrap_err();
    assert_eq!(err, DecodeError::WrongLength { expected: 376, actual: 916 });
    assert_eq!(err.to_string(), "wrong datagram length: expected 376 bytes, got 916");
    assert_eq!(
        CmdDatagram::decode(&[0u8; 375]).unwrap_err(),
        DecodeError::WrongLength { expected: 376, actual: 375 }
    );
}

#[test]
fn msr_wrong_datagram_id() {
    let mut b = valid_msr();
    set_u16(&mut b, 6, 0x1005);
    let err = MsrDatagram::decode(&b).unwrap_err();
    assert_eq!(err, DecodeError::WrongDatagramId { expected: 0x2006, actual: 0x1005 });
    assert_eq!(err.to_string(), "wrong datagram id: expected 0x2006, got 0x1005");
    // Byte-swapped id (a big-endian sender).
    let mut b = valid_msr();
    b[6..8].copy_from_slice(&[0x20, 0x06]);
    assert_eq!(
        MsrDatagram::decode(&b).unwrap_err(),
        DecodeError::WrongDatagramId { expected: 0x2006, actual: 0x0620 }
    );
}

#[test]
fn cmd_wrong_datagram_id() {
    let mut b = valid_cmd();
    set_u16(&mut b, 6, 0x0007);
    let err = CmdDatagram::decode(&b).unwrap_err();
    assert_eq!(err, DecodeError::WrongDatagramId { expected: 0x1005, actual: 0x0007 });
    assert_eq!(err.to_string(), "wrong datagram id: expected 0x1005, got 0x0007");
}

#[test]
fn msr_packet_size_mismatch() {
    let mut b = valid_msr();
    set_u16(&mut b, 4, 917);
    let err = MsrDatagram::decode(&b).unwrap_err();
    assert_eq!(err, DecodeError::PacketSizeMismatch { expected: 916, actual: 917 });
    assert_eq!(err.to_string(), "header packetSize mismatch: expected 916, got 917");
}

#[test]
fn cmd_packet_size_mismatch() {
    let mut b = valid_cmd();
    set_u16(&mut b, 4, 0);
    let err = CmdDatagram::decode(&b).unwrap_err();
    assert_eq!(err, DecodeError::PacketSizeMismatch { expected: 376, actual: 0 });
    assert_eq!(err.to_string(), "header packetSize mismatch: expected 376, got 0");
}

#[test]
fn id_is_checked_before_packet_size() {
    let mut b = valid_msr();
    set_u16(&mut b, 4, 1);
    set_u16(&mut b, 6, 2);
    assert_eq!(
        MsrDatagram::decode(&b).unwrap_err(),
        DecodeError::WrongDatagramId { expected: 0x2006, actual: 2 }
    );
}

#[test]
fn invalid_interface_state() {
    for v in [3u16, 0xFFFF] {
        let mut b = valid_msr();
        set_u16(&mut b, 144, v);
        assert_eq!(
            MsrDatagram::decode(&b).unwrap_err(),
            DecodeError::InvalidEnum { field: "interface.state", value: v }
        );
    }
    let mut b = valid_msr();
    set_u16(&mut b, 144, 0xFFFF); // FRI_STATE_INVALID (-1)
    assert_eq!(
        MsrDatagram::decode(&b).unwrap_err().to_string(),
        "invalid value 65535 in field interface.state"
    );
}

#[test]
fn invalid_quality() {
    let mut b = valid_msr();
    set_u16(&mut b, 146, 4);
    let err = MsrDatagram::decode(&b).unwrap_err();
    assert_eq!(err, DecodeError::InvalidEnum { field: "interface.quality", value: 4 });
    assert_eq!(err.to_string(), "invalid value 4 in field interface.quality");
}

#[test]
fn invalid_control_strategy() {
    let mut b = valid_msr();
    set_u16(&mut b, 182, 30); // a KRL strategy number instead of FRI_CTRL
    let err = MsrDatagram::decode(&b).unwrap_err();
    assert_eq!(err, DecodeError::InvalidEnum { field: "robot.control", value: 30 });
    assert_eq!(err.to_string(), "invalid value 30 in field robot.control");
}

#[test]
fn enums_are_checked_in_wire_order() {
    let mut b = valid_msr();
    set_u16(&mut b, 144, 9);
    set_u16(&mut b, 146, 9);
    set_u16(&mut b, 182, 9);
    assert_eq!(
        MsrDatagram::decode(&b).unwrap_err(),
        DecodeError::InvalidEnum { field: "interface.state", value: 9 }
    );
    set_u16(&mut b, 144, 1);
    assert_eq!(
        MsrDatagram::decode(&b).unwrap_err(),
        DecodeError::InvalidEnum { field: "interface.quality", value: 9 }
    );
    set_u16(&mut b, 146, 1);
    assert_eq!(
        MsrDatagram::decode(&b).unwrap_err(),
        DecodeError::InvalidEnum { field: "robot.control", value: 9 }
    );
    set_u16(&mut b, 182, 1);
    assert!(MsrDatagram::decode(&b).is_ok());
}

#[test]
fn decode_array_skips_only_the_length_check() {
    let mut b = valid_msr();
    set_u16(&mut b, 6, 0);
    assert_eq!(
        MsrDatagram::decode_array(&b).unwrap_err(),
        DecodeError::WrongDatagramId { expected: 0x2006, actual: 0 }
    );
    let mut c = valid_cmd();
    set_u16(&mut c, 4, 916);
    assert_eq!(
        CmdDatagram::decode_array(&c).unwrap_err(),
        DecodeError::PacketSizeMismatch { expected: 376, actual: 916 }
    );
}

/// Every float field of the measurement datagram: (offset, count, reported name), from the
/// reference table.
const MSR_FLOATS: &[(usize, usize, &str)] = &[
    (8, 16, "krl.real_data"),
    (140, 1, "interface.timestamp"),
    (148, 1, "interface.desired_msr_sample_time"),
    (152, 1, "interface.desired_cmd_sample_time"),
    (156, 1, "interface.safety_limits"),
    (160, 1, "interface.statistics.answer_rate"),
    (164, 1, "interface.statistics.latency"),
    (168, 1, "interface.statistics.jitter"),
    (172, 1, "interface.statistics.miss_rate"),
    (188, 7, "robot.temperature"),
    (216, 7, "data.msr_jnt_pos"),
    (244, 12, "data.msr_cart_pos"),
    (292, 7, "data.cmd_jnt_pos"),
    (320, 7, "data.cmd_jnt_pos_fri_offset"),
    (348, 12, "data.cmd_cart_pos"),
    (396, 12, "data.cmd_cart_pos_fri_offset"),
    (444, 7, "data.msr_jnt_trq"),
    (472, 7, "data.est_ext_jnt_trq"),
    (500, 6, "data.est_ext_tcp_ft"),
    (524, 42, "data.jacobian"),
    (692, 49, "data.mass_matrix"),
    (888, 7, "data.gravity"),
];

const CMD_FLOATS: &[(usize, usize, &str)] = &[
    (8, 16, "krl.real_data"),
    (144, 7, "command.jnt_pos"),
    (172, 12, "command.cart_pos"),
    (220, 7, "command.add_jnt_trq"),
    (248, 6, "command.add_tcp_ft"),
    (272, 7, "command.jnt_stiffness"),
    (300, 7, "command.jnt_damping"),
    (328, 6, "command.cart_stiffness"),
    (352, 6, "command.cart_damping"),
];

#[test]
fn msr_check_finite_names_every_float_field() {
    assert_eq!(MsrDatagram::default().check_finite(), Ok(()));
    for &(off, n, field) in MSR_FLOATS {
        for index in 0..n {
            for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
                let mut b = valid_msr();
                set_f32(&mut b, off + 4 * index, bad);
                let m = MsrDatagram::decode(&b).expect("floats are not checked by decode");
                let err = m.check_finite().unwrap_err();
                assert_eq!(err.field, field, "offset {}", off + 4 * index);
                assert_eq!(err.index, index, "offset {}", off + 4 * index);
                assert_eq!(err.value.to_bits(), bad.to_bits());
            }
        }
    }
}

#[test]
fn cmd_check_finite_names_every_float_field() {
    assert_eq!(CmdDatagram::default().check_finite(), Ok(()));
    for &(off, n, field) in CMD_FLOATS {
        for index in 0..n {
            let mut b = valid_cmd();
            set_f32(&mut b, off + 4 * index, f32::NEG_INFINITY);
            let c = CmdDatagram::decode(&b).unwrap();
            assert_eq!(c.check_finite(), Err(NonFinite { field, index, value: f32::NEG_INFINITY }));
        }
    }
}

#[test]
fn check_finite_reports_the_first_bad_value_in_wire_order() {
    let mut m = MsrDatagram::default();
    m.data.gravity[6] = f32::INFINITY;
    m.data.msr_jnt_pos[3] = f32::NAN;
    m.data.msr_jnt_pos[5] = f32::INFINITY;
    let err = m.check_finite().unwrap_err();
    assert_eq!((err.field, err.index), ("data.msr_jnt_pos", 3));
    assert!(err.value.is_nan());
    assert_eq!(err.to_string(), "non-finite value NaN in data.msr_jnt_pos[3]");

    m.data.msr_jnt_pos = [0.0; 7];
    let err = m.check_finite().unwrap_err();
    assert_eq!(err, NonFinite { field: "data.gravity", index: 6, value: f32::INFINITY });
    assert_eq!(err.to_string(), "non-finite value inf in data.gravity[6]");

    let mut c = CmdDatagram::default();
    c.command.add_jnt_trq[2] = f32::NEG_INFINITY;
    assert_eq!(
        c.check_finite().unwrap_err().to_string(),
        "non-finite value -inf in command.add_jnt_trq[2]"
    );
    c.krl.real_data[15] = f32::NAN;
    assert_eq!(c.check_finite().unwrap_err().field, "krl.real_data");
}

#[test]
fn sub_block_checks_agree_with_the_datagram_check() {
    let mut m = MsrDatagram::default();
    assert_eq!(m.interface.check_finite(), Ok(()));
    m.interface.statistics.jitter = f32::INFINITY;
    assert_eq!(m.interface.check_finite().unwrap_err().field, "interface.statistics.jitter");
    assert_eq!(m.check_finite(), m.interface.check_finite());
    m.robot.temperature[1] = f32::NAN;
    assert_eq!(m.robot.check_finite().unwrap_err().index, 1);
    m.data.mass_matrix.0[48] = f32::INFINITY;
    assert_eq!(
        m.data.check_finite(),
        Err(NonFinite { field: "data.mass_matrix", index: 48, value: f32::INFINITY })
    );
}
