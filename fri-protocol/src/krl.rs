//! The handshakes of the KRL programs a remote can meet on the KRC: which KRL user-data
//! slot means what, and the numbers written there.
//!
//! FRI has no start command: command mode begins when the KRL program calls `friStart`.
//! Every KRL program therefore agrees with its remote on a handshake in the user data
//! ([`KrlData`]), exchanged every cycle in both modes. Two programs are known here, and
//! both sides of lwrd (the daemon, and the simulated KRC playing the program) take their
//! numbers from this table:
//!
//! - [`KrlProgram::Lwrd`], lwrd's own `config/krl/lwrd.src`;
//! - [`KrlProgram::Stanford`], `KRL/FRIControl.src` of the Stanford FRI-Library
//!   (T. Kröger, v1.2, Apache-2.0), which most LWR labs run with the library's
//!   `FastResearchInterface` class.
//!
//! Both use the same slots (0-based indices; KRL index = index + 1) and request values;
//! they differ in what the KRC → remote slots say and in the sequences:
//!
//! | slot | `lwrd` | `stanford` |
//! |---|---|---|
//! | `cmd.krl.intData[14]` (`$FRI_FRM_INT[15]`) | strategy wanted: 30 joint impedance, 10 joint position | the same (20 Cartesian impedance too), applied at the next start |
//! | `cmd.krl.intData[15]` (`$FRI_FRM_INT[16]`) | 10 `friStart`, 20 `friStop`, 30 `friClose` | 10 `friStart`, 20 `friStop`, the close token (below) `friClose` |
//! | `msr.krl.intData[15]` (`$FRI_TO_INT[16]`) | 10 MON, 20 in CMD (set once CMD is reached, 10 again on a fall-back), 30 closing | 0 until 0.3 s after `friOpen`, then 10; 20 once `friStart` was *called* (CMD or not), 10 only after `friStop` |
//! | `msr.krl.intData[14]` (`$FRI_TO_INT[15]`) | the code of the last check the program saw (1 quality, 8 strategy refused), 0 none | the close token: 30, or 40 if the request was 30 when the program began (the last run closed with 30), 30 again if it was 40 |
//! | `friOpen` period | 1 ms | 2 ms |
//!
//! What that means for a remote of the Stanford program: a fall-back to MON leaves the
//! status at 20, and the program calls `friStart` again only after a `friStop` request has
//! brought it back to 10 (the FRI-Library's `StartRobot` does exactly that: `StopRobot`
//! first if the status is 20); it leaves its loop when the request equals the close token.

use crate::KrlData;

/// Strategy number of joint position control (`$STIFFNESS.STRATEGY`).
pub const STRATEGY_POSITION: i32 = 10;
/// Strategy number of joint impedance control, the one torque control runs in.
pub const STRATEGY_JOINT_IMPEDANCE: i32 = 30;
/// Request: call `friStart`.
pub const REQUEST_START: i32 = 10;
/// Request: call `friStop`.
pub const REQUEST_STOP: i32 = 20;
/// Request of lwrd's program: `friClose` and end.
pub const REQUEST_CLOSE: i32 = 30;
/// Status: monitor mode (after `friOpen`, `friStop`).
pub const STATUS_MON: i32 = 10;
/// Status: lwrd's program in command mode; the Stanford program after `friStart` was
/// called.
pub const STATUS_STARTED: i32 = 20;
/// Status: lwrd's program closing (sent for 0.1 s before `friClose`).
pub const STATUS_CLOSED: i32 = 30;
/// The Stanford program's close tokens: it leaves its loop when the request equals the
/// one it reports.
pub const CLOSE_TOKENS: [i32; 2] = [30, 40];

/// `cmd.krl.intData` index of the strategy wanted (both programs).
pub const STRATEGY_INDEX: usize = 14;
/// `cmd.krl.intData` index of the request (both programs).
pub const REQUEST_INDEX: usize = 15;
/// `msr.krl.intData` index of the program's status (both programs).
pub const STATUS_INDEX: usize = 15;
/// `msr.krl.intData` index of lwrd's error code and of Stanford's close token.
pub const INFO_INDEX: usize = 14;

/// A KRL program whose handshake is known.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize, serde::Serialize))]
#[cfg_attr(feature = "serde", serde(rename_all = "lowercase"))]
pub enum KrlProgram {
    /// lwrd's own `config/krl/lwrd.src`.
    #[default]
    Lwrd,
    /// The Stanford FRI-Library's `KRL/FRIControl.src`.
    Stanford,
}

impl KrlProgram {
    /// Every known program, for messages and tests.
    pub const ALL: [Self; 2] = [Self::Lwrd, Self::Stanford];

    /// The name the configuration uses: `"lwrd"`, `"stanford"`.
    pub const fn name(self) -> &'static str {
        match self {
            Self::Lwrd => "lwrd",
            Self::Stanford => "stanford",
        }
    }

    /// The program of a configuration name; `None` for an unknown one.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|p| p.name() == name)
    }

    /// The period the program opens FRI with (`friOpen`) \[ms\].
    pub const fn period_ms(self) -> u32 {
        match self {
            Self::Lwrd => 1,
            Self::Stanford => 2,
        }
    }

    /// The program's status in a measurement's user data.
    pub const fn status(self, krl: &KrlData) -> i32 {
        krl.int_data[STATUS_INDEX]
    }

    /// The program's error code in a measurement's user data: lwrd's program reports one
    /// (0: none); the Stanford program has none (`None`: its slot is the close token).
    pub const fn error_code(self, krl: &KrlData) -> Option<i32> {
        match self {
            Self::Lwrd => Some(krl.int_data[INFO_INDEX]),
            Self::Stanford => None,
        }
    }

    /// The request that makes the program close FRI and end: 30 for lwrd's; for the
    /// Stanford program, the close token it reports in the measurement (30 or 40; 30 if
    /// it reports neither yet).
    pub fn close_request(self, krl: &KrlData) -> i32 {
        match self {
            Self::Lwrd => REQUEST_CLOSE,
            Self::Stanford => {
                let token = krl.int_data[INFO_INDEX];
                if CLOSE_TOKENS.contains(&token) { token } else { CLOSE_TOKENS[0] }
            }
        }
    }

    /// Whether a start must first be withdrawn: the Stanford program, reporting 20 (its
    /// last `friStart` is not undone by a fall-back), calls `friStart` again only after a
    /// `friStop` request brought its status back to 10.
    pub const fn start_needs_stop(self, krl: &KrlData) -> bool {
        matches!(self, Self::Stanford) && krl.int_data[STATUS_INDEX] == STATUS_STARTED
    }
}

impl std::fmt::Display for KrlProgram {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for p in KrlProgram::ALL {
            assert_eq!(KrlProgram::from_name(p.name()), Some(p));
        }
        assert_eq!(KrlProgram::from_name("kuka"), None);
    }

    #[test]
    fn stanford_closes_with_the_token_it_reports() {
        let mut krl = KrlData::default();
        assert_eq!(KrlProgram::Stanford.close_request(&krl), 30);
        krl.int_data[INFO_INDEX] = 40;
        assert_eq!(KrlProgram::Stanford.close_request(&krl), 40);
        assert_eq!(KrlProgram::Stanford.error_code(&krl), None);
        // lwrd's program: the slot is an error code, the close request fixed.
        assert_eq!(KrlProgram::Lwrd.close_request(&krl), 30);
        assert_eq!(KrlProgram::Lwrd.error_code(&krl), Some(40));
    }

    #[test]
    fn only_stanford_needs_a_stop_before_a_new_start() {
        let mut krl = KrlData::default();
        krl.int_data[STATUS_INDEX] = STATUS_STARTED;
        assert!(KrlProgram::Stanford.start_needs_stop(&krl));
        assert!(!KrlProgram::Lwrd.start_needs_stop(&krl));
        krl.int_data[STATUS_INDEX] = STATUS_MON;
        assert!(!KrlProgram::Stanford.start_needs_stop(&krl));
    }
}
