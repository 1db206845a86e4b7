//! Sequence counters: each side numbers its packets with a u16 that wraps 65535 → 0, and
//! reflects the peer's last number back.
//!
//! - [`seq_diff`] compares two counters across the wrap.
//! - [`SendCounter`] keeps one side's own counter and builds outgoing headers.
//! - [`SeqTracker`] classifies each received counter (in order, gap, duplicate, old).
//!
//! Everything here is `Copy`, allocation-free and constant-time.

use crate::header::Header;

/// Signed distance `a - b` between two wrapping counters, in `-32768..=32767`.
///
/// Positive when `a` is ahead of `b`: `seq_diff(0, 65535) == 1`, `seq_diff(65535, 0) == -1`.
/// Only meaningful while the true distance is below 32768 packets (32 s at 1 kHz).
#[inline]
pub const fn seq_diff(a: u16, b: u16) -> i16 {
    a.wrapping_sub(b) as i16
}

/// One side's own packet counter. Each call that builds a header uses the current value
/// and then advances it by one, wrapping 65535 → 0.
///
/// The start value is free (the protocol does not care); [`Default`] starts at 0.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Default)]
pub struct SendCounter {
    next: u16,
}

impl SendCounter {
    /// A counter whose first packet will carry `first`.
    #[inline]
    pub const fn new(first: u16) -> Self {
        Self { next: first }
    }

    /// The value the next packet will carry.
    #[inline]
    pub const fn peek(&self) -> u16 {
        self.next
    }

    /// Takes the current value and advances the counter (wrapping).
    #[inline]
    pub const fn next_seq(&mut self) -> u16 {
        let seq = self.next;
        self.next = seq.wrapping_add(1);
        seq
    }

    /// The header of the command answering the measurement whose header is `msr`:
    /// `send_seq_count` = own counter (then advanced), `refl_seq_count` =
    /// `msr.send_seq_count`, size 376, id 0x1005.
    ///
    /// # Real-time
    ///
    /// No allocation, no system call.
    #[inline]
    pub const fn reply_header(&mut self, msr: &Header) -> Header {
        Header::cmd(self.next_seq(), msr.send_seq_count)
    }

    /// The header of the next measurement (for the simulated controller):
    /// `send_seq_count` = own counter (then advanced), `refl_seq_count` = the
    /// `send_seq_count` of the last command received, size 916, id 0x2006.
    #[inline]
    pub const fn msr_header(&mut self, last_cmd_seq: u16) -> Header {
        Header::msr(self.next_seq(), last_cmd_seq)
    }
}

/// How a received counter relates to the newest one seen before it.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug)]
pub enum SeqEvent {
    /// The first counter seen (after [`SeqTracker::new`] or [`SeqTracker::reset`]).
    First,
    /// Exactly one ahead of the newest: nothing lost.
    InOrder,
    /// Further ahead: `missed` packets were skipped (1..=32766).
    Gap {
        /// Number of counters skipped between the newest and this one.
        missed: u16,
    },
    /// Equal to the newest: the same packet again.
    Duplicate,
    /// Behind the newest (late, reordered, or from a peer that restarted its counter):
    /// `behind` counters back (1..=32768). The newest is not changed.
    Old {
        /// How far behind the newest this counter is.
        behind: u16,
    },
}

impl SeqEvent {
    /// Whether the packet is newer than everything seen before (`First`, `InOrder` or
    /// `Gap`), i.e. the one to act on; duplicates and old packets should be dropped.
    #[inline]
    pub const fn is_new(self) -> bool {
        matches!(self, Self::First | Self::InOrder | Self::Gap { .. })
    }
}

/// Counts kept by a [`SeqTracker`]. They wrap only after 2⁶⁴ packets.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Debug, Default)]
pub struct SeqStats {
    /// All counters observed.
    pub received: u64,
    /// [`SeqEvent::InOrder`] events.
    pub in_order: u64,
    /// [`SeqEvent::Gap`] events.
    pub gaps: u64,
    /// Sum of `missed` over all gaps. A packet that arrives late after its gap was counted
    /// stays counted here and is also counted in `old`.
    pub missed: u64,
    /// [`SeqEvent::Duplicate`] events.
    pub duplicates: u64,
    /// [`SeqEvent::Old`] events.
    pub old: u64,
}

/// Classifies incoming sequence counters against the newest one seen.
///
/// A long run of [`SeqEvent::Old`] usually means the peer restarted its counter; call
/// [`reset`](Self::reset) to accept the new numbering.
///
/// # Real-time
///
/// No allocation, no system call; [`observe`](Self::observe) is a few integer operations.
#[derive(Clone, Copy, PartialEq, Eq, Debug, Default)]
pub struct SeqTracker {
    newest: Option<u16>,
    stats: SeqStats,
}

impl SeqTracker {
    /// A tracker that has seen nothing.
    #[inline]
    pub const fn new() -> Self {
        Self {
            newest: None,
            stats: SeqStats { received: 0, in_order: 0, gaps: 0, missed: 0, duplicates: 0, old: 0 },
        }
    }

    /// Classifies `seq`, updates the counts and, if it is new, remembers it as the newest.
    pub fn observe(&mut self, seq: u16) -> SeqEvent {
        self.stats.received += 1;
        let Some(newest) = self.newest else {
            self.newest = Some(seq);
            return SeqEvent::First;
        };
        let d = seq_diff(seq, newest);
        let event = if d == 1 {
            self.stats.in_order += 1;
            SeqEvent::InOrder
        } else if d > 1 {
            // 2..=32767, so `missed` is 1..=32766.
            let missed = (d - 1) as u16;
            self.stats.gaps += 1;
            self.stats.missed += u64::from(missed);
            SeqEvent::Gap { missed }
        } else if d == 0 {
            self.stats.duplicates += 1;
            SeqEvent::Duplicate
        } else {
            self.stats.old += 1;
            SeqEvent::Old { behind: d.unsigned_abs() }
        };
        if d > 0 {
            self.newest = Some(seq);
        }
        event
    }

    /// The newest counter seen, if any.
    #[inline]
    pub const fn newest(&self) -> Option<u16> {
        self.newest
    }

    /// The counts so far.
    #[inline]
    pub const fn stats(&self) -> SeqStats {
        self.stats
    }

    /// Forgets the newest counter (the next one observed is [`SeqEvent::First`]); the
    /// counts are kept.
    #[inline]
    pub const fn reset(&mut self) {
        self.newest = None;
    }
}
