//! The measurement datagram (controller → remote, 916 bytes, id 0x2006).

use crate::error::{DecodeError, NonFinite, check_finite_slice};
use crate::geometry::{CartVector, Frame, Jacobian, MassMatrix};
use crate::header::{Header, KrlData};
use crate::offsets::msr as off;
use crate::types::{ControlStrategy, FriState, Quality};
use crate::wire::{get_f32, get_f32s, get_u16, get_u32, put_f32, put_f32s, put_u16, put_u32};
use crate::{MSR_DATAGRAM_ID, MSR_SIZE, NUM_JOINTS};

/// Communication statistics kept by the controller, averaged over the last 100 packets
/// (20 bytes at offset 160).
#[derive(Clone, Copy, PartialEq, Debug, Default)]
pub struct InterfaceStatistics {
    /// `answerRate`: average fraction of measurements answered in time (should be close
    /// to 1); f32, offset 160.
    pub answer_rate: f32,
    /// `latency`: average latency \[s\]; f32, offset 164.
    pub latency: f32,
    /// `jitter`: average jitter \[s\]; f32, offset 168.
    pub jitter: f32,
    /// `missRate`: average fraction of missing answers; f32, offset 172.
    pub miss_rate: f32,
    /// `missCounter`: total number of missing answers since the interface opened; u32,
    /// offset 176.
    pub miss_counter: u32,
}

/// State of the FRI interface (40 bytes at offset 140).
#[derive(Clone, Copy, PartialEq, Debug, Default)]
pub struct InterfaceState {
    /// `timestamp`: controller time \[s\]; f32, offset 140. An f32 in seconds loses
    /// resolution quickly (about 8 ms near 10⁵ s): use the sequence counters and local
    /// clocks for timing.
    pub timestamp: f32,
    /// `state`: Off / Monitor / Command; u16, offset 144.
    pub state: FriState,
    /// `quality`: communication quality; u16, offset 146.
    pub quality: Quality,
    /// `desiredMsrSampleTime`: configured period of the measurement packets \[s\]; f32,
    /// offset 148 (the `friOpen` period).
    pub desired_msr_sample_time: f32,
    /// `desiredCmdSampleTime`: configured period of the command packets \[s\]; f32,
    /// offset 152.
    pub desired_cmd_sample_time: f32,
    /// `safetyLimits`: configured safety limits (probably the factor given to `friStart`);
    /// f32, offset 156.
    pub safety_limits: f32,
    /// Communication statistics, offset 160..180.
    pub statistics: InterfaceStatistics,
}

/// State of the robot drives (36 bytes at offset 180).
#[derive(Clone, Copy, PartialEq, Debug, Default)]
pub struct RobotState {
    /// `power`: drive power bits (one bit per drive); u16, offset 180. Any bit set counts
    /// as powered, see [`is_powered`](Self::is_powered).
    pub power: u16,
    /// `control`: the active control strategy; u16, offset 182.
    pub control: ControlStrategy,
    /// `error`: drive error bits (an error switches power off); u16, offset 184.
    pub error: u16,
    /// `warning`: drive warning bits; u16, offset 186.
    pub warning: u16,
    /// `temperature`: drive temperatures (unit not documented by the vendor; presumably
    /// °C); f32 ×7, offset 188.
    pub temperature: [f32; NUM_JOINTS],
}

impl RobotState {
    /// Whether the drives are powered (`power != 0`).
    #[inline]
    pub const fn is_powered(&self) -> bool {
        self.power != 0
    }
}

/// Measured and commanded robot data (700 bytes at offset 216).
///
/// Cartesian quantities (frames, wrench, Jacobian) are expressed as configured by
/// `$stiffness.base`, `$stiffness.tool` and `$stiffness.taskframe` in the KRL program.
#[derive(Clone, Copy, PartialEq, Debug, Default)]
pub struct RobotData {
    /// `msrJntPos`: measured joint angles \[rad\]; f32 ×7, offset 216 (KRL `$AXIS_ACT_MSR`).
    pub msr_jnt_pos: [f32; NUM_JOINTS],
    /// `msrCartPos`: measured TCP frame (translation \[m\]); f32 ×12, offset 244
    /// (KRL `$POS_ACT_MSR`).
    pub msr_cart_pos: Frame,
    /// `cmdJntPos`: commanded joint angles before FRI, i.e. what the KRL interpolator
    /// commands \[rad\]; f32 ×7, offset 292 (KRL `$AXIS_ACT_CMD`).
    pub cmd_jnt_pos: [f32; NUM_JOINTS],
    /// `cmdJntPosFriOffset`: commanded joint offset due to FRI \[rad\]; f32 ×7, offset 320.
    /// The setpoint in the controller is `cmd_jnt_pos + cmd_jnt_pos_fri_offset`, see
    /// [`mirror_jnt_pos`](Self::mirror_jnt_pos).
    pub cmd_jnt_pos_fri_offset: [f32; NUM_JOINTS],
    /// `cmdCartPos`: commanded TCP frame before FRI (translation \[m\]); f32 ×12, offset 348
    /// (KRL `$POS_ACT_CMD`).
    pub cmd_cart_pos: Frame,
    /// `cmdCartPosFriOffset`: commanded frame offset due to FRI; f32 ×12, offset 396.
    pub cmd_cart_pos_fri_offset: Frame,
    /// `msrJntTrq`: measured joint torques \[Nm\]; f32 ×7, offset 444 (KRL `$TORQUE_AXIS_ACT`).
    pub msr_jnt_trq: [f32; NUM_JOINTS],
    /// `estExtJntTrq`: estimated external joint torques \[Nm\]; f32 ×7, offset 472
    /// (KRL `$TORQUE_AXIS_EST`).
    pub est_ext_jnt_trq: [f32; NUM_JOINTS],
    /// `estExtTcpFT`: estimated external TCP wrench, Fx Fy Fz \[N\] then Tz Ty Tx \[Nm\], in
    /// the task frame; f32 ×6, offset 500 (KRL `$TORQUE_TCP_EST`).
    pub est_ext_tcp_ft: CartVector,
    /// `jacobian`: 6×7 row-major, rows x y z rz ry rx, in the task frame; f32 ×42,
    /// offset 524.
    pub jacobian: Jacobian,
    /// `massMatrix`: 7×7 joint-space inertia, row-major [kg·m²]; f32 ×49, offset 692.
    pub mass_matrix: MassMatrix,
    /// `gravity`: the gravity torque the controller compensates itself, per joint \[Nm\];
    /// f32 ×7, offset 888. (The vendor header calls its unit m/s², but it is a per-joint
    /// torque.)
    pub gravity: [f32; NUM_JOINTS],
}

impl RobotData {
    /// The joint position to send while not commanding (monitor mode or drives off):
    /// `cmd_jnt_pos + cmd_jnt_pos_fri_offset` \[rad\].
    ///
    /// The controller expects the remote to mirror its own setpoint so that the switch to
    /// command mode is smooth; sending anything else ends in an interpolation error.
    pub fn mirror_jnt_pos(&self) -> [f32; NUM_JOINTS] {
        core::array::from_fn(|i| self.cmd_jnt_pos[i] + self.cmd_jnt_pos_fri_offset[i])
    }
}

/// The measurement datagram, sent by the controller every cycle (916 bytes, id 0x2006).
#[derive(Clone, Copy, PartialEq, Debug)]
pub struct MsrDatagram {
    /// Header, offset 0..8.
    pub header: Header,
    /// KRL user data (`$FRI_TO_*`), offset 8..140.
    pub krl: KrlData,
    /// Interface state and statistics, offset 140..180.
    pub interface: InterfaceState,
    /// Robot state, offset 180..216.
    pub robot: RobotState,
    /// Robot data, offset 216..916.
    pub data: RobotData,
}

impl Default for MsrDatagram {
    /// All zeros, with a valid measurement header (size 916, id 0x2006, counters 0).
    fn default() -> Self {
        Self {
            header: Header::msr(0, 0),
            krl: KrlData::default(),
            interface: InterfaceState::default(),
            robot: RobotState::default(),
            data: RobotData::default(),
        }
    }
}

impl MsrDatagram {
    /// A measurement of a robot standing at `q` \[rad\] (commanded there too), counter
    /// `seq`: monitor mode, quality perfect, a 1 ms period, all seven drives powered, joint
    /// impedance; everything else zero. A scripted KRC's datagram, for tests and benchmarks.
    pub fn standing(q: [f32; NUM_JOINTS], seq: u16) -> Self {
        let mut m = Self { header: Header::msr(seq, 0), ..Self::default() };
        m.interface.state = FriState::Monitor;
        m.interface.quality = Quality::Perfect;
        m.interface.desired_msr_sample_time = 0.001;
        m.robot.power = 0x7F;
        m.robot.control = ControlStrategy::JointImpedance;
        m.data.msr_jnt_pos = q;
        m.data.cmd_jnt_pos = q;
        m
    }

    /// Decodes a received UDP payload.
    ///
    /// # Errors
    ///
    /// Checked in this order, the first failure is returned:
    /// - [`DecodeError::WrongLength`] if `bytes.len() != 916`;
    /// - [`DecodeError::WrongDatagramId`] if the id at offset 6 is not 0x2006;
    /// - [`DecodeError::PacketSizeMismatch`] if `packetSize` at offset 4 is not 916;
    /// - [`DecodeError::InvalidEnum`] for `"interface.state"` (not 0..=2),
    ///   `"interface.quality"` (not 0..=3) or `"robot.control"` (not 0..=3).
    ///
    /// Floats are not checked here; call [`check_finite`](Self::check_finite).
    ///
    /// # Panics
    ///
    /// Never, whatever the input.
    ///
    /// # Real-time
    ///
    /// No allocation, no lock, no system call; a fixed amount of work.
    pub fn decode(bytes: &[u8]) -> Result<Self, DecodeError> {
        let buf: &[u8; MSR_SIZE] = bytes
            .try_into()
            .map_err(|_| DecodeError::WrongLength { expected: MSR_SIZE, actual: bytes.len() })?;
        Self::decode_array(buf)
    }

    /// Decodes a buffer already known to be 916 bytes long.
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
    pub fn decode_array(buf: &[u8; MSR_SIZE]) -> Result<Self, DecodeError> {
        let header = Header::decode_checked(buf, MSR_DATAGRAM_ID)?;
        let krl = KrlData::decode(buf);

        let state_raw = get_u16(buf, off::STATE);
        let state = FriState::from_u16(state_raw)
            .ok_or(DecodeError::InvalidEnum { field: "interface.state", value: state_raw })?;
        let quality_raw = get_u16(buf, off::QUALITY);
        let quality = Quality::from_u16(quality_raw)
            .ok_or(DecodeError::InvalidEnum { field: "interface.quality", value: quality_raw })?;
        let control_raw = get_u16(buf, off::CONTROL);
        let control = ControlStrategy::from_u16(control_raw)
            .ok_or(DecodeError::InvalidEnum { field: "robot.control", value: control_raw })?;

        let interface = InterfaceState {
            timestamp: get_f32(buf, off::TIMESTAMP),
            state,
            quality,
            desired_msr_sample_time: get_f32(buf, off::DESIRED_MSR_SAMPLE_TIME),
            desired_cmd_sample_time: get_f32(buf, off::DESIRED_CMD_SAMPLE_TIME),
            safety_limits: get_f32(buf, off::SAFETY_LIMITS),
            statistics: InterfaceStatistics {
                answer_rate: get_f32(buf, off::ANSWER_RATE),
                latency: get_f32(buf, off::LATENCY),
                jitter: get_f32(buf, off::JITTER),
                miss_rate: get_f32(buf, off::MISS_RATE),
                miss_counter: get_u32(buf, off::MISS_COUNTER),
            },
        };
        let robot = RobotState {
            power: get_u16(buf, off::POWER),
            control,
            error: get_u16(buf, off::ERROR),
            warning: get_u16(buf, off::WARNING),
            temperature: get_f32s(buf, off::TEMPERATURE),
        };
        let data = RobotData {
            msr_jnt_pos: get_f32s(buf, off::MSR_JNT_POS),
            msr_cart_pos: Frame(get_f32s(buf, off::MSR_CART_POS)),
            cmd_jnt_pos: get_f32s(buf, off::CMD_JNT_POS),
            cmd_jnt_pos_fri_offset: get_f32s(buf, off::CMD_JNT_POS_FRI_OFFSET),
            cmd_cart_pos: Frame(get_f32s(buf, off::CMD_CART_POS)),
            cmd_cart_pos_fri_offset: Frame(get_f32s(buf, off::CMD_CART_POS_FRI_OFFSET)),
            msr_jnt_trq: get_f32s(buf, off::MSR_JNT_TRQ),
            est_ext_jnt_trq: get_f32s(buf, off::EST_EXT_JNT_TRQ),
            est_ext_tcp_ft: CartVector(get_f32s(buf, off::EST_EXT_TCP_FT)),
            jacobian: Jacobian(get_f32s(buf, off::JACOBIAN)),
            mass_matrix: MassMatrix(get_f32s(buf, off::MASS_MATRIX)),
            gravity: get_f32s(buf, off::GRAVITY),
        };
        Ok(Self { header, krl, interface, robot, data })
    }

    /// Encodes the datagram into `buf`, overwriting all 916 bytes.
    ///
    /// Every field is written as it is, the header included (use [`Header::msr`] or
    /// [`SendCounter::msr_header`](crate::SendCounter::msr_header) for a valid one); the
    /// KRL `fill` bytes are written as 0.
    ///
    /// # Panics
    ///
    /// Never.
    ///
    /// # Real-time
    ///
    /// No allocation, no lock, no system call.
    pub fn encode(&self, buf: &mut [u8; MSR_SIZE]) {
        self.header.encode(buf);
        self.krl.encode(buf);

        let i = &self.interface;
        put_f32(buf, off::TIMESTAMP, i.timestamp);
        put_u16(buf, off::STATE, i.state.as_u16());
        put_u16(buf, off::QUALITY, i.quality.as_u16());
        put_f32(buf, off::DESIRED_MSR_SAMPLE_TIME, i.desired_msr_sample_time);
        put_f32(buf, off::DESIRED_CMD_SAMPLE_TIME, i.desired_cmd_sample_time);
        put_f32(buf, off::SAFETY_LIMITS, i.safety_limits);
        put_f32(buf, off::ANSWER_RATE, i.statistics.answer_rate);
        put_f32(buf, off::LATENCY, i.statistics.latency);
        put_f32(buf, off::JITTER, i.statistics.jitter);
        put_f32(buf, off::MISS_RATE, i.statistics.miss_rate);
        put_u32(buf, off::MISS_COUNTER, i.statistics.miss_counter);

        let r = &self.robot;
        put_u16(buf, off::POWER, r.power);
        put_u16(buf, off::CONTROL, r.control.as_u16());
        put_u16(buf, off::ERROR, r.error);
        put_u16(buf, off::WARNING, r.warning);
        put_f32s(buf, off::TEMPERATURE, &r.temperature);

        let d = &self.data;
        put_f32s(buf, off::MSR_JNT_POS, &d.msr_jnt_pos);
        put_f32s(buf, off::MSR_CART_POS, &d.msr_cart_pos.0);
        put_f32s(buf, off::CMD_JNT_POS, &d.cmd_jnt_pos);
        put_f32s(buf, off::CMD_JNT_POS_FRI_OFFSET, &d.cmd_jnt_pos_fri_offset);
        put_f32s(buf, off::CMD_CART_POS, &d.cmd_cart_pos.0);
        put_f32s(buf, off::CMD_CART_POS_FRI_OFFSET, &d.cmd_cart_pos_fri_offset.0);
        put_f32s(buf, off::MSR_JNT_TRQ, &d.msr_jnt_trq);
        put_f32s(buf, off::EST_EXT_JNT_TRQ, &d.est_ext_jnt_trq);
        put_f32s(buf, off::EST_EXT_TCP_FT, &d.est_ext_tcp_ft.0);
        put_f32s(buf, off::JACOBIAN, &d.jacobian.0);
        put_f32s(buf, off::MASS_MATRIX, &d.mass_matrix.0);
        put_f32s(buf, off::GRAVITY, &d.gravity);
    }

    /// Encodes the datagram into a new array (see [`encode`](Self::encode)).
    ///
    /// # Real-time
    ///
    /// No allocation (the array is returned by value).
    pub fn to_bytes(&self) -> [u8; MSR_SIZE] {
        let mut buf = [0u8; MSR_SIZE];
        self.encode(&mut buf);
        buf
    }

    /// Checks every float of the datagram, in wire order, for NaN and ±∞.
    ///
    /// # Errors
    ///
    /// [`NonFinite`] naming the first bad value: its field path (`"krl.real_data"`,
    /// `"interface.timestamp"`, `"robot.temperature"`, `"data.msr_jnt_pos"`, …, the Rust
    /// field names), its index in the field (0 for a scalar) and the value.
    ///
    /// # Real-time
    ///
    /// No allocation, no lock, no system call.
    pub fn check_finite(&self) -> Result<(), NonFinite> {
        self.krl.check_finite()?;
        self.interface.check_finite()?;
        self.robot.check_finite()?;
        self.data.check_finite()
    }
}

impl InterfaceState {
    /// Checks the floats of the interface block (fields `"interface.*"`).
    ///
    /// # Errors
    ///
    /// [`NonFinite`] naming the first NaN or infinite value.
    pub fn check_finite(&self) -> Result<(), NonFinite> {
        let s = &self.statistics;
        check_finite_slice("interface.timestamp", &[self.timestamp])?;
        check_finite_slice("interface.desired_msr_sample_time", &[self.desired_msr_sample_time])?;
        check_finite_slice("interface.desired_cmd_sample_time", &[self.desired_cmd_sample_time])?;
        check_finite_slice("interface.safety_limits", &[self.safety_limits])?;
        check_finite_slice("interface.statistics.answer_rate", &[s.answer_rate])?;
        check_finite_slice("interface.statistics.latency", &[s.latency])?;
        check_finite_slice("interface.statistics.jitter", &[s.jitter])?;
        check_finite_slice("interface.statistics.miss_rate", &[s.miss_rate])
    }
}

impl RobotState {
    /// Checks the drive temperatures (field `"robot.temperature"`).
    ///
    /// # Errors
    ///
    /// [`NonFinite`] naming the first NaN or infinite value.
    pub fn check_finite(&self) -> Result<(), NonFinite> {
        check_finite_slice("robot.temperature", &self.temperature)
    }
}

impl RobotData {
    /// Checks every float of the robot data (fields `"data.*"`), in wire order.
    ///
    /// # Errors
    ///
    /// [`NonFinite`] naming the first NaN or infinite value.
    pub fn check_finite(&self) -> Result<(), NonFinite> {
        check_finite_slice("data.msr_jnt_pos", &self.msr_jnt_pos)?;
        check_finite_slice("data.msr_cart_pos", &self.msr_cart_pos.0)?;
        check_finite_slice("data.cmd_jnt_pos", &self.cmd_jnt_pos)?;
        check_finite_slice("data.cmd_jnt_pos_fri_offset", &self.cmd_jnt_pos_fri_offset)?;
        check_finite_slice("data.cmd_cart_pos", &self.cmd_cart_pos.0)?;
        check_finite_slice("data.cmd_cart_pos_fri_offset", &self.cmd_cart_pos_fri_offset.0)?;
        check_finite_slice("data.msr_jnt_trq", &self.msr_jnt_trq)?;
        check_finite_slice("data.est_ext_jnt_trq", &self.est_ext_jnt_trq)?;
        check_finite_slice("data.est_ext_tcp_ft", &self.est_ext_tcp_ft.0)?;
        check_finite_slice("data.jacobian", &self.jacobian.0)?;
        check_finite_slice("data.mass_matrix", &self.mass_matrix.0)?;
        check_finite_slice("data.gravity", &self.gravity)
    }
}
