//! `lwrd demo`: what the project runs so far, end to end without hardware.
//!
//! It builds the measurement datagram a KRC would send with the LWR standing at the paper's
//! start pose, filled from our own model (positions, flange frame, Jacobian in KUKA's row
//! order, mass matrix, gravity torques), encodes it to the 916 wire bytes, decodes them
//! again and checks the round trip; then it builds the daemon's answer in monitor mode
//! (joint-impedance flags, commanded position mirrored, no added torque) and shows how far
//! the f32 wire values are from the model's f64 ones. When the real-time loop exists this
//! becomes the simulated-robot demo.

use crate::model::{Model, ModelConfig, Workspace};
use fri_protocol::{
    CMD_SIZE, CommandFlags, ControlStrategy, Frame, FriState, Header, Jacobian, MSR_SIZE,
    MassMatrix, MsrDatagram, Quality, SendCounter,
};
use nalgebra::SVector;
use std::error::Error;

/// The Dietrich & Ott start pose of the LWR [rad].
pub const LWR_START_POSE: [f64; 7] = [-0.7, -0.554, 0.22, 1.45, -0.24, -1.1, 0.4];

fn f32s<const N: usize>(v: &SVector<f64, N>) -> [f32; N] {
    std::array::from_fn(|i| v[i] as f32)
}

fn show(values: &[f32]) -> String {
    values.iter().map(|v| format!("{v:9.4}")).collect::<Vec<_>>().join(" ")
}

/// Runs the demo on the model of `config` (a 7-joint LWR).
///
/// # Errors
/// If the model does not load or is not a 7-joint robot, or the round trip fails.
pub fn run(config: &ModelConfig) -> Result<(), Box<dyn Error>> {
    let model: Model<7> = config.build()?;
    let tcp = model.frame_id("tcp")?;
    let q = SVector::from(LWR_START_POSE);
    let mut ws = Workspace::<f64, 7, 1>::new([tcp]);
    model.sweep(&q, &SVector::zeros(), &mut ws);
    let tcp_state = &ws.frames[0];

    let mut msr = MsrDatagram { header: Header::msr(4711, 0), ..MsrDatagram::default() };
    msr.interface.state = FriState::Monitor;
    msr.interface.quality = Quality::Perfect;
    msr.interface.desired_msr_sample_time = 0.001;
    msr.interface.desired_cmd_sample_time = 0.001;
    msr.interface.statistics.answer_rate = 1.0;
    msr.robot.power = 0x7F;
    msr.robot.control = ControlStrategy::JointImpedance;
    msr.robot.temperature = [31.5; 7];
    msr.data.msr_jnt_pos = f32s(&q);
    msr.data.cmd_jnt_pos = f32s(&q);
    msr.data.msr_cart_pos = Frame::from_rotation_translation(
        tcp_state.pose.rotation.matrix(),
        &tcp_state.pose.translation.vector,
    );
    msr.data.cmd_cart_pos = msr.data.msr_cart_pos;
    msr.data.msr_jnt_trq = f32s(&ws.gravity);
    msr.data.jacobian = Jacobian::from_conventional(&tcp_state.jacobian);
    msr.data.mass_matrix = MassMatrix::from_matrix(&ws.mass_matrix);
    msr.data.gravity = f32s(&ws.gravity);

    let mut bytes = [0u8; MSR_SIZE];
    msr.encode(&mut bytes);
    let decoded = MsrDatagram::decode(&bytes)?;
    decoded.check_finite()?;
    if decoded != msr {
        return Err("measurement datagram did not survive encode and decode".into());
    }

    println!(
        "lwrd demo: {} ({}), at the Dietrich & Ott start pose",
        model.name(),
        config.urdf.display()
    );
    println!();
    println!("KRC -> remote: measurement datagram, {MSR_SIZE} bytes, decoded from the wire");
    let h = decoded.header;
    println!(
        "  header        sendSeq {} reflSeq {} packetSize {} id {:#06x}  (first bytes {:02x?})",
        h.send_seq_count,
        h.refl_seq_count,
        h.packet_size,
        h.datagram_id,
        &bytes[..8]
    );
    println!(
        "  interface     state {:?}, quality {:?}, period {} s, power {:#06x}, strategy {:?}",
        decoded.interface.state,
        decoded.interface.quality,
        decoded.interface.desired_msr_sample_time,
        decoded.robot.power,
        decoded.robot.control
    );
    println!("  msrJntPos     [rad]  {}", show(&decoded.data.msr_jnt_pos));
    println!("  gravity       [N·m]  {}", show(&decoded.data.gravity));
    let m = decoded.data.mass_matrix.to_matrix();
    let diag: Vec<f32> = (0..7).map(|i| m[(i, i)] as f32).collect();
    println!("  massMatrix    diag   {}  [kg·m²]", show(&diag));
    let frame = decoded.data.msr_cart_pos;
    let p = frame.translation();
    println!(
        "  msrCartPos    tcp at ({:.4}, {:.4}, {:.4}) m, tool z axis {:.3?}",
        p.x,
        p.y,
        p.z,
        {
            let r = frame.rotation();
            [r[(0, 2)], r[(1, 2)], r[(2, 2)]]
        }
    );
    let jk = decoded.data.jacobian.to_kuka_order();
    for (row, name) in ["X", "Y", "Z", "RZ", "RY", "RX"].iter().enumerate() {
        let values: Vec<f32> = (0..7).map(|j| jk[(row, j)] as f32).collect();
        println!("  jacobian {name:<3}  {}", show(&values));
    }

    // The model check the daemon keeps: the robot's M and g against ours.
    let dm = (m - ws.mass_matrix).abs().max();
    let dg = (SVector::<f64, 7>::from_fn(|i, _| f64::from(decoded.data.gravity[i])) - ws.gravity)
        .abs()
        .max();
    println!(
        "  model check   max |ΔM| = {dm:.2e} kg·m², max |Δg| = {dg:.2e} N·m (f32 rounding on the wire)"
    );

    let mut counter = SendCounter::new(1);
    let mut cmd = fri_protocol::CmdDatagram {
        header: counter.reply_header(&decoded.header),
        krl: fri_protocol::KrlData::default(),
        command: fri_protocol::CommandData::default(),
    };
    cmd.command.flags = CommandFlags::JOINT_IMPEDANCE;
    cmd.command.jnt_pos = decoded.data.mirror_jnt_pos();
    cmd.check_finite()?;
    let mut out = [0u8; CMD_SIZE];
    cmd.encode(&mut out);
    let back = fri_protocol::CmdDatagram::decode(&out)?;
    if back != cmd {
        return Err("command datagram did not survive encode and decode".into());
    }
    println!();
    println!("remote -> KRC: command datagram in monitor mode, {CMD_SIZE} bytes");
    println!(
        "  header        sendSeq {} reflSeq {} (= the measurement's sendSeq) id {:#06x}",
        back.header.send_seq_count, back.header.refl_seq_count, back.header.datagram_id
    );
    println!("  cmdFlags      {:?} ({:#06x})", back.command.flags, back.command.flags.bits());
    println!(
        "  jntPos        [rad]  {}  (mirrors cmdJntPos + offset)",
        show(&back.command.jnt_pos)
    );
    println!("  addJntTrq     [N·m]  {}", show(&back.command.add_jnt_trq));
    println!(
        "  stiffness     [N·m/rad] {}  (the torque law is ours)",
        show(&back.command.jnt_stiffness)
    );
    println!();
    println!("round trips: measurement ok, command ok");
    Ok(())
}
