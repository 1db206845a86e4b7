//! Property tests: encode then decode is the identity (floats compared bit for bit, so any
//! NaN payload counts), and decode never panics on any input.

use fri_protocol::{
    CMD_SIZE, CartVector, CmdDatagram, CommandData, CommandFlags, ControlStrategy, Frame, FriState,
    Header, InterfaceState, InterfaceStatistics, Jacobian, KrlData, MSR_SIZE, MassMatrix,
    MsrDatagram, Quality, RobotData, RobotState,
};
use proptest::prelude::*;

/// Any f32, from any 32 bits (NaNs with payloads, subnormals, ±0, ±∞ included).
fn any_f32() -> impl Strategy<Value = f32> {
    any::<u32>().prop_map(f32::from_bits)
}

fn f32s<const N: usize>() -> impl Strategy<Value = [f32; N]> {
    prop::collection::vec(any_f32(), N).prop_map(|v| v.try_into().unwrap())
}

fn krl() -> impl Strategy<Value = KrlData> {
    (f32s::<16>(), any::<[i32; 16]>(), any::<u16>())
        .prop_map(|(real_data, int_data, bool_data)| KrlData { real_data, int_data, bool_data })
}

fn fri_state() -> impl Strategy<Value = FriState> {
    (0u16..=2).prop_map(|v| FriState::from_u16(v).unwrap())
}

fn quality() -> impl Strategy<Value = Quality> {
    (0u16..=3).prop_map(|v| Quality::from_u16(v).unwrap())
}

fn control() -> impl Strategy<Value = ControlStrategy> {
    (0u16..=3).prop_map(|v| ControlStrategy::from_u16(v).unwrap())
}

fn interface() -> impl Strategy<Value = InterfaceState> {
    (any_f32(), fri_state(), quality(), f32s::<3>(), f32s::<4>(), any::<u32>()).prop_map(
        |(timestamp, state, quality, t, s, miss_counter)| InterfaceState {
            timestamp,
            state,
            quality,
            desired_msr_sample_time: t[0],
            desired_cmd_sample_time: t[1],
            safety_limits: t[2],
            statistics: InterfaceStatistics {
                answer_rate: s[0],
                latency: s[1],
                jitter: s[2],
                miss_rate: s[3],
                miss_counter,
            },
        },
    )
}

fn robot() -> impl Strategy<Value = RobotState> {
    (any::<[u16; 3]>(), control(), f32s::<7>()).prop_map(|(w, control, temperature)| RobotState {
        power: w[0],
        control,
        error: w[1],
        warning: w[2],
        temperature,
    })
}

fn data() -> impl Strategy<Value = RobotData> {
    (
        (f32s::<7>(), f32s::<12>(), f32s::<7>(), f32s::<7>()),
        (f32s::<12>(), f32s::<12>(), f32s::<7>(), f32s::<7>()),
        (f32s::<6>(), f32s::<42>(), f32s::<49>(), f32s::<7>()),
    )
        .prop_map(|(a, b, c)| RobotData {
            msr_jnt_pos: a.0,
            msr_cart_pos: Frame(a.1),
            cmd_jnt_pos: a.2,
            cmd_jnt_pos_fri_offset: a.3,
            cmd_cart_pos: Frame(b.0),
            cmd_cart_pos_fri_offset: Frame(b.1),
            msr_jnt_trq: b.2,
            est_ext_jnt_trq: b.3,
            est_ext_tcp_ft: CartVector(c.0),
            jacobian: Jacobian(c.1),
            mass_matrix: MassMatrix(c.2),
            gravity: c.3,
        })
}

fn msr() -> impl Strategy<Value = MsrDatagram> {
    (any::<(u16, u16)>(), krl(), interface(), robot(), data()).prop_map(
        |((send, refl), krl, interface, robot, data)| MsrDatagram {
            header: Header::msr(send, refl),
            krl,
            interface,
            robot,
            data,
        },
    )
}

fn cmd() -> impl Strategy<Value = CmdDatagram> {
    (
        any::<(u16, u16)>(),
        krl(),
        any::<u32>(),
        (f32s::<7>(), f32s::<12>(), f32s::<7>(), f32s::<6>()),
        (f32s::<7>(), f32s::<7>(), f32s::<6>(), f32s::<6>()),
    )
        .prop_map(|((send, refl), krl, flags, a, b)| CmdDatagram {
            header: Header::cmd(send, refl),
            krl,
            command: CommandData {
                flags: CommandFlags::from_bits_retain(flags),
                jnt_pos: a.0,
                cart_pos: Frame(a.1),
                add_jnt_trq: a.2,
                add_tcp_ft: CartVector(a.3),
                jnt_stiffness: b.0,
                jnt_damping: b.1,
                cart_stiffness: CartVector(b.2),
                cart_damping: CartVector(b.3),
            },
        })
}

/// Every field of a measurement as raw bits, in a fixed order (independent of the codec).
fn msr_bits(m: &MsrDatagram) -> Vec<u64> {
    let mut v: Vec<u64> = vec![
        m.header.send_seq_count.into(),
        m.header.refl_seq_count.into(),
        m.header.packet_size.into(),
        m.header.datagram_id.into(),
    ];
    krl_bits(&m.krl, &mut v);
    let i = &m.interface;
    v.extend::<[u64; 11]>([
        i.timestamp.to_bits().into(),
        i.state.as_u16().into(),
        i.quality.as_u16().into(),
        i.desired_msr_sample_time.to_bits().into(),
        i.desired_cmd_sample_time.to_bits().into(),
        i.safety_limits.to_bits().into(),
        i.statistics.answer_rate.to_bits().into(),
        i.statistics.latency.to_bits().into(),
        i.statistics.jitter.to_bits().into(),
        i.statistics.miss_rate.to_bits().into(),
        i.statistics.miss_counter.into(),
    ]);
    let r = &m.robot;
    v.extend::<[u64; 4]>([
        r.power.into(),
        r.control.as_u16().into(),
        r.error.into(),
        r.warning.into(),
    ]);
    let d = &m.data;
    for arr in [
        &r.temperature[..],
        &d.msr_jnt_pos,
        &d.msr_cart_pos.0,
        &d.cmd_jnt_pos,
        &d.cmd_jnt_pos_fri_offset,
        &d.cmd_cart_pos.0,
        &d.cmd_cart_pos_fri_offset.0,
        &d.msr_jnt_trq,
        &d.est_ext_jnt_trq,
        &d.est_ext_tcp_ft.0,
        &d.jacobian.0,
        &d.mass_matrix.0,
        &d.gravity,
    ] {
        v.extend(arr.iter().map(|f| u64::from(f.to_bits())));
    }
    v
}

fn cmd_bits(c: &CmdDatagram) -> Vec<u64> {
    let mut v: Vec<u64> = vec![
        c.header.send_seq_count.into(),
        c.header.refl_seq_count.into(),
        c.header.packet_size.into(),
        c.header.datagram_id.into(),
    ];
    krl_bits(&c.krl, &mut v);
    let k = &c.command;
    v.push(k.flags.bits().into());
    for arr in [
        &k.jnt_pos[..],
        &k.cart_pos.0,
        &k.add_jnt_trq,
        &k.add_tcp_ft.0,
        &k.jnt_stiffness,
        &k.jnt_damping,
        &k.cart_stiffness.0,
        &k.cart_damping.0,
    ] {
        v.extend(arr.iter().map(|f| u64::from(f.to_bits())));
    }
    v
}

fn krl_bits(k: &KrlData, v: &mut Vec<u64>) {
    v.extend(k.real_data.iter().map(|f| u64::from(f.to_bits())));
    v.extend(k.int_data.iter().map(|i| u64::from(*i as u32)));
    v.push(k.bool_data.into());
}

proptest! {
    #[test]
    fn msr_encode_decode_is_identity(m in msr()) {
        let mut buf = [0u8; MSR_SIZE];
        m.encode(&mut buf);
        let back = MsrDatagram::decode(&buf).unwrap();
        prop_assert_eq!(msr_bits(&back), msr_bits(&m));
        prop_assert_eq!(back.to_bytes(), buf);
    }

    #[test]
    fn cmd_encode_decode_is_identity(c in cmd()) {
        let mut buf = [0u8; CMD_SIZE];
        c.encode(&mut buf);
        let back = CmdDatagram::decode(&buf).unwrap();
        prop_assert_eq!(cmd_bits(&back), cmd_bits(&c));
        prop_assert_eq!(back.command.flags.bits(), c.command.flags.bits());
        prop_assert_eq!(back.to_bytes(), buf);
    }

    #[test]
    fn decode_never_panics_on_any_length(bytes in prop::collection::vec(any::<u8>(), 0..2000)) {
        let m = MsrDatagram::decode(&bytes);
        let c = CmdDatagram::decode(&bytes);
        if bytes.len() != MSR_SIZE {
            prop_assert!(m.is_err());
        }
        if bytes.len() != CMD_SIZE {
            prop_assert!(c.is_err());
        }
    }

    #[test]
    fn decode_never_panics_on_any_msr_sized_content(bytes in prop::collection::vec(any::<u8>(), MSR_SIZE)) {
        if let Ok(m) = MsrDatagram::decode(&bytes) {
            let _ = m.check_finite();
        }
    }

    #[test]
    fn decode_never_panics_on_any_cmd_sized_content(bytes in prop::collection::vec(any::<u8>(), CMD_SIZE)) {
        if let Ok(c) = CmdDatagram::decode(&bytes) {
            let _ = c.check_finite();
        }
    }

    /// Arbitrary content behind a valid header and valid enums reaches the field decoding;
    /// it decodes and re-encodes to the same bytes, except the padding, which becomes 0.
    #[test]
    fn msr_arbitrary_body_round_trips(
        mut bytes in prop::collection::vec(any::<u8>(), MSR_SIZE),
        state in 0u16..=2, quality in 0u16..=3, control in 0u16..=3,
    ) {
        bytes[4..8].copy_from_slice(&[0x94, 0x03, 0x06, 0x20]);
        bytes[144..146].copy_from_slice(&state.to_le_bytes());
        bytes[146..148].copy_from_slice(&quality.to_le_bytes());
        bytes[182..184].copy_from_slice(&control.to_le_bytes());
        let m = MsrDatagram::decode(&bytes).unwrap();
        let _ = m.check_finite();
        bytes[138..140].copy_from_slice(&[0, 0]);
        prop_assert_eq!(&m.to_bytes()[..], &bytes[..]);
    }

    #[test]
    fn cmd_arbitrary_body_round_trips(mut bytes in prop::collection::vec(any::<u8>(), CMD_SIZE)) {
        bytes[4..8].copy_from_slice(&[0x78, 0x01, 0x05, 0x10]);
        let c = CmdDatagram::decode(&bytes).unwrap();
        bytes[138..140].copy_from_slice(&[0, 0]);
        prop_assert_eq!(&c.to_bytes()[..], &bytes[..]);
    }
}
