//! Enumerated fields and the command flag set.

use bitflags::bitflags;

/// State of the FRI interface (`intf.state`, u16 at offset 144).
///
/// Changed only by the KRL program: `friOpen` → [`Monitor`](Self::Monitor), `friStart`
/// → [`Command`](Self::Command), `friStop` → `Monitor`, `friClose` → [`Off`](Self::Off).
/// The controller also falls back from `Command` to `Monitor` by itself when the
/// communication quality or a limit demands it.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug, Default)]
#[repr(u16)]
pub enum FriState {
    /// 0: no active interface (a controller-internal state, rarely seen on the wire).
    #[default]
    Off = 0,
    /// 1: monitor mode. All data is sent, commands are not applied; the time to answer is
    /// not held to real-time limits. Control strategy and command flags can only change here.
    Monitor = 1,
    /// 2: command mode. Commands are applied and must arrive in time, every cycle.
    Command = 2,
}

impl FriState {
    /// Converts the wire value; `None` for anything but 0, 1, 2.
    #[inline]
    pub const fn from_u16(value: u16) -> Option<Self> {
        match value {
            0 => Some(Self::Off),
            1 => Some(Self::Monitor),
            2 => Some(Self::Command),
            _ => None,
        }
    }

    /// The wire value.
    #[inline]
    pub const fn as_u16(self) -> u16 {
        self as u16
    }
}

/// Communication quality as judged by the controller (`intf.quality`, u16 at offset 146).
///
/// Ordered from worst to best, so `quality >= Quality::Bad` reads as expected.
#[derive(Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Debug, Default)]
#[repr(u16)]
pub enum Quality {
    /// 0: commanding is not allowed.
    #[default]
    Unacceptable = 0,
    /// 1: commanding is allowed.
    Bad = 1,
    /// 2: commanding is allowed.
    Ok = 2,
    /// 3: commanding is allowed (KRL programs usually wait for this before `friStart`).
    Perfect = 3,
}

impl Quality {
    /// Converts the wire value; `None` for anything but 0..=3.
    #[inline]
    pub const fn from_u16(value: u16) -> Option<Self> {
        match value {
            0 => Some(Self::Unacceptable),
            1 => Some(Self::Bad),
            2 => Some(Self::Ok),
            3 => Some(Self::Perfect),
            _ => None,
        }
    }

    /// The wire value.
    #[inline]
    pub const fn as_u16(self) -> u16 {
        self as u16
    }

    /// Whether the controller accepts commands at this quality (`Bad` or better).
    #[inline]
    pub const fn allows_commanding(self) -> bool {
        !matches!(self, Self::Unacceptable)
    }
}

/// The control strategy currently active in the controller (`robot.control`, u16 at
/// offset 182).
///
/// The KRL program selects it with `$stiffness.strategy` (10, 20, 30) and
/// `$stiffness.commit = TRUE`, in monitor mode only; the wire then reports 1, 2, 3.
/// [`from_krl_strategy`](Self::from_krl_strategy) and [`krl_strategy`](Self::krl_strategy)
/// convert between the two numberings.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug, Default)]
#[repr(u16)]
pub enum ControlStrategy {
    /// 0: some other controller (no FRI strategy).
    #[default]
    Other = 0,
    /// 1: joint position control; only `jnt_pos` can be commanded. KRL strategy 10.
    Position = 1,
    /// 2: Cartesian impedance control; Cartesian (and null-space joint) positions,
    /// stiffness, damping and an additional TCP wrench can be commanded. KRL strategy 20.
    CartesianImpedance = 2,
    /// 3: joint impedance control; joint positions, stiffness, damping and additional joint
    /// torques can be commanded. KRL strategy 30. Pure torque control runs here.
    JointImpedance = 3,
}

impl ControlStrategy {
    /// Converts the wire value; `None` for anything but 0..=3.
    #[inline]
    pub const fn from_u16(value: u16) -> Option<Self> {
        match value {
            0 => Some(Self::Other),
            1 => Some(Self::Position),
            2 => Some(Self::CartesianImpedance),
            3 => Some(Self::JointImpedance),
            _ => None,
        }
    }

    /// The wire value.
    #[inline]
    pub const fn as_u16(self) -> u16 {
        self as u16
    }

    /// Converts a KRL `$stiffness.strategy` number (10, 20, 30); `None` for any other.
    #[inline]
    pub const fn from_krl_strategy(strategy: i32) -> Option<Self> {
        match strategy {
            10 => Some(Self::Position),
            20 => Some(Self::CartesianImpedance),
            30 => Some(Self::JointImpedance),
            _ => None,
        }
    }

    /// The KRL `$stiffness.strategy` number (10, 20, 30); `None` for [`Other`](Self::Other).
    #[inline]
    pub const fn krl_strategy(self) -> Option<i32> {
        match self {
            Self::Other => None,
            Self::Position => Some(10),
            Self::CartesianImpedance => Some(20),
            Self::JointImpedance => Some(30),
        }
    }
}

bitflags! {
    /// Which command arrays are valid (`cmd.cmdFlags`, u32 at offset 140 of the command
    /// datagram).
    ///
    /// The controller accepts a change of the flags in monitor mode only; changing them in
    /// command mode is an error on the controller. Bits without a name (such as the
    /// unsupported velocity bits 0x0002 and 0x0200) are kept as they are by decode and
    /// encode ([`from_bits_retain`](Self::from_bits_retain)).
    #[derive(Clone, Copy, PartialEq, Eq, Hash, Debug, Default)]
    pub struct CommandFlags: u32 {
        /// 0x0001: `jnt_pos` is valid.
        const JNT_POS = 0x0001;
        /// 0x0004: `add_jnt_trq` is valid.
        const JNT_TRQ = 0x0004;
        /// 0x0010: `jnt_stiffness` is valid.
        const JNT_STIFF = 0x0010;
        /// 0x0020: `jnt_damping` is valid.
        const JNT_DAMP = 0x0020;
        /// 0x0100: `cart_pos` is valid.
        const CART_POS = 0x0100;
        /// 0x0400: `add_tcp_ft` is valid.
        const TCP_FT = 0x0400;
        /// 0x1000: `cart_stiffness` is valid.
        const CART_STIFF = 0x1000;
        /// 0x2000: `cart_damping` is valid.
        const CART_DAMP = 0x2000;
    }
}

impl CommandFlags {
    /// 0x0001: joint position control.
    pub const JOINT_POSITION: Self = Self::JNT_POS;
    /// 0x0035: joint impedance (and torque) control: position, torque, stiffness, damping.
    pub const JOINT_IMPEDANCE: Self = Self::from_bits_retain(
        Self::JNT_POS.bits()
            | Self::JNT_TRQ.bits()
            | Self::JNT_STIFF.bits()
            | Self::JNT_DAMP.bits(),
    );
    /// 0x3500: Cartesian impedance control: frame, wrench, stiffness, damping.
    pub const CARTESIAN_IMPEDANCE: Self = Self::from_bits_retain(
        Self::CART_POS.bits()
            | Self::TCP_FT.bits()
            | Self::CART_STIFF.bits()
            | Self::CART_DAMP.bits(),
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enums_round_trip_and_reject_out_of_range() {
        for v in 0..=2 {
            assert_eq!(FriState::from_u16(v).map(FriState::as_u16), Some(v));
        }
        for v in 0..=3 {
            assert_eq!(Quality::from_u16(v).map(Quality::as_u16), Some(v));
            assert_eq!(ControlStrategy::from_u16(v).map(ControlStrategy::as_u16), Some(v));
        }
        assert_eq!(FriState::from_u16(3), None);
        assert_eq!(FriState::from_u16(0xFFFF), None); // FRI_STATE_INVALID = -1
        assert_eq!(Quality::from_u16(4), None);
        assert_eq!(ControlStrategy::from_u16(4), None);
    }

    #[test]
    fn quality_is_ordered_and_gates_commanding() {
        assert!(Quality::Unacceptable < Quality::Bad);
        assert!(Quality::Bad < Quality::Ok);
        assert!(Quality::Ok < Quality::Perfect);
        assert!(Quality::Ok >= Quality::Bad);
        assert!(!Quality::Unacceptable.allows_commanding());
        assert!(Quality::Bad.allows_commanding());
        assert!(Quality::Ok.allows_commanding());
        assert!(Quality::Perfect.allows_commanding());
    }

    #[test]
    fn krl_strategy_numbers() {
        assert_eq!(ControlStrategy::from_krl_strategy(10), Some(ControlStrategy::Position));
        assert_eq!(
            ControlStrategy::from_krl_strategy(20),
            Some(ControlStrategy::CartesianImpedance)
        );
        assert_eq!(ControlStrategy::from_krl_strategy(30), Some(ControlStrategy::JointImpedance));
        assert_eq!(ControlStrategy::from_krl_strategy(1), None);
        assert_eq!(ControlStrategy::from_krl_strategy(90), None);
        assert_eq!(ControlStrategy::Other.krl_strategy(), None);
        for s in [
            ControlStrategy::Position,
            ControlStrategy::CartesianImpedance,
            ControlStrategy::JointImpedance,
        ] {
            assert_eq!(s.krl_strategy().and_then(ControlStrategy::from_krl_strategy), Some(s));
            assert_eq!(s.krl_strategy(), Some(10 * i32::from(s.as_u16())));
        }
    }

    #[test]
    fn flag_values() {
        assert_eq!(CommandFlags::JNT_POS.bits(), 0x0001);
        assert_eq!(CommandFlags::JNT_TRQ.bits(), 0x0004);
        assert_eq!(CommandFlags::JNT_STIFF.bits(), 0x0010);
        assert_eq!(CommandFlags::JNT_DAMP.bits(), 0x0020);
        assert_eq!(CommandFlags::CART_POS.bits(), 0x0100);
        assert_eq!(CommandFlags::TCP_FT.bits(), 0x0400);
        assert_eq!(CommandFlags::CART_STIFF.bits(), 0x1000);
        assert_eq!(CommandFlags::CART_DAMP.bits(), 0x2000);
        assert_eq!(CommandFlags::JOINT_POSITION.bits(), 0x0001);
        assert_eq!(CommandFlags::JOINT_IMPEDANCE.bits(), 0x0035);
        assert_eq!(CommandFlags::CARTESIAN_IMPEDANCE.bits(), 0x3500);
        assert_eq!((CommandFlags::CARTESIAN_IMPEDANCE | CommandFlags::JNT_POS).bits(), 0x3501);
        let unknown = CommandFlags::from_bits_retain(0x8000_0202 | 0x0035);
        assert_eq!(unknown.bits(), 0x8000_0237);
        assert!(unknown.contains(CommandFlags::JOINT_IMPEDANCE));
    }
}
