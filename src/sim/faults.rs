//! Fault injection between the simulated controller and the network: loss (with bursts),
//! added delay and jitter, duplication, reordering and corrupted bytes, per direction, and
//! network cuts in both; plus the schedule of controller restarts (carried out by the
//! peer, [`crate::sim::Krc::restart`]).
//!
//! A [`FaultInjector`] sits on both datagram streams: the peer hands it every outgoing
//! measurement ([`Direction::Msr`]) and every received command ([`Direction::Cmd`]) with
//! the time it happened, and takes out what is due ([`FaultInjector::pop_due`]). Times are
//! seconds on the peer's clock: simulated in lockstep, wall clock since the start in real
//! time. Everything is drawn from ChaCha8 generators seeded from one seed (one stream per
//! direction), and each datagram draws the same numbers whatever happens to it, so a run is
//! reproduced exactly by its seed.
//!
//! What happens to one datagram, in this order:
//!
//! 1. **cut**: inside a `[[faults.cut]]` window it is dropped (both directions);
//! 2. **loss**: inside a loss burst it is dropped; otherwise with probability `loss` it
//!    starts a burst of `burst_length` datagrams (itself included). The long-run loss rate
//!    is `p L / (1 + p (L − 1))` for `p = loss`, `L = burst_length`;
//! 3. **corruption**: with probability `corrupt`, `corrupt_bytes` bytes at uniform positions
//!    in `corrupt_range` (default the whole datagram) are XORed with a random non-zero byte;
//! 4. **delay**: released `delay_ms + U(0, delay_jitter_ms)` later (a queue ordered by
//!    release time, so jitter can reorder);
//! 5. **reordering**: with probability `reorder` it is held back and released right after
//!    the next datagram that gets through (swapped with it);
//! 6. **duplication**: with probability `duplicate` it is released twice.

use rand::rngs::ChaCha8Rng;
use rand::{RngExt, SeedableRng};
use serde::Deserialize;
use std::collections::VecDeque;

/// Largest datagram kept \[bytes\] (an Ethernet payload); longer ones are truncated.
pub const MAX_DATAGRAM: usize = 1500;

/// A fault setting out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum FaultError {
    /// A setting out of range, naming the key and the value.
    #[error("setting '{key}' = {value}: {reason}")]
    BadSetting {
        /// The key, e.g. `faults.msr.loss`.
        key: String,
        /// The value as given.
        value: String,
        /// What it must be.
        reason: String,
    },
}

fn bad(key: &str, value: impl std::fmt::Display, reason: &str) -> FaultError {
    FaultError::BadSetting {
        key: key.to_owned(),
        value: value.to_string(),
        reason: reason.to_owned(),
    }
}

/// The faults of one direction (`[faults.msr]` for the measurements, `[faults.cmd]` for the
/// commands).
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LinkFaults {
    /// Probability that a datagram starts a loss burst (0..=1).
    pub loss: f64,
    /// Datagrams lost per burst (≥ 1).
    pub burst_length: u32,
    /// Added delay \[ms\].
    pub delay_ms: f64,
    /// Added uniform jitter `U(0, delay_jitter_ms)` \[ms\].
    pub delay_jitter_ms: f64,
    /// Probability that a datagram is duplicated.
    pub duplicate: f64,
    /// Probability that a datagram is swapped with the next one.
    pub reorder: f64,
    /// Probability that a datagram is corrupted.
    pub corrupt: f64,
    /// Bytes changed in a corrupted datagram (≥ 1).
    pub corrupt_bytes: u32,
    /// Byte offsets `[start, end)` the corruption may hit (default: all).
    pub corrupt_range: Option<[usize; 2]>,
}

impl Default for LinkFaults {
    fn default() -> Self {
        Self {
            loss: 0.0,
            burst_length: 1,
            delay_ms: 0.0,
            delay_jitter_ms: 0.0,
            duplicate: 0.0,
            reorder: 0.0,
            corrupt: 0.0,
            corrupt_bytes: 1,
            corrupt_range: None,
        }
    }
}

impl LinkFaults {
    fn validate(&self, prefix: &str) -> Result<(), FaultError> {
        for (name, p) in [
            ("loss", self.loss),
            ("duplicate", self.duplicate),
            ("reorder", self.reorder),
            ("corrupt", self.corrupt),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(bad(&format!("{prefix}.{name}"), p, "must be a probability in 0..=1"));
            }
        }
        if self.burst_length == 0 {
            return Err(bad(&format!("{prefix}.burst_length"), 0, "must be ≥ 1"));
        }
        if self.corrupt_bytes == 0 {
            return Err(bad(&format!("{prefix}.corrupt_bytes"), 0, "must be ≥ 1"));
        }
        for (name, v) in [("delay_ms", self.delay_ms), ("delay_jitter_ms", self.delay_jitter_ms)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(&format!("{prefix}.{name}"), v, "must be finite and ≥ 0 [ms]"));
            }
        }
        if let Some([start, end]) = self.corrupt_range
            && (start >= end || end > MAX_DATAGRAM)
        {
            return Err(bad(
                &format!("{prefix}.corrupt_range"),
                format!("[{start}, {end}]"),
                "needs start < end ≤ 1500",
            ));
        }
        Ok(())
    }

    /// Whether this direction injects anything.
    pub fn is_active(&self) -> bool {
        self.loss > 0.0
            || self.delay_ms > 0.0
            || self.delay_jitter_ms > 0.0
            || self.duplicate > 0.0
            || self.reorder > 0.0
            || self.corrupt > 0.0
    }
}

/// A network cut: nothing gets through, either way, for `duration_ms` from `at_ms`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cut {
    /// Start \[ms\] on the peer's clock.
    pub at_ms: f64,
    /// Length \[ms\].
    pub duration_ms: f64,
}

/// A controller restart at `at_ms`: silent for `off_ms`, then counters reset and `friOpen`.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Restart {
    /// When \[ms\] of simulated time.
    pub at_ms: f64,
    /// Silence before `friOpen` \[ms\].
    #[serde(default = "default_restart_off_ms")]
    pub off_ms: u32,
}

fn default_restart_off_ms() -> u32 {
    100
}

/// The `[faults]` section.
#[derive(Debug, Clone, PartialEq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct FaultConfig {
    /// Seed of the fault generators (default: `peer.seed`).
    pub seed: Option<u64>,
    /// Faults on the measurements (controller → remote).
    pub msr: LinkFaults,
    /// Faults on the commands (remote → controller).
    pub cmd: LinkFaults,
    /// Network cuts (`[[faults.cut]]`).
    pub cut: Vec<Cut>,
    /// Controller restarts (`[[faults.restart]]`).
    pub restart: Vec<Restart>,
}

impl FaultConfig {
    /// Checks every value.
    ///
    /// # Errors
    /// [`FaultError::BadSetting`] naming the key (`faults.…`) and the value.
    pub fn validate(&self) -> Result<(), FaultError> {
        self.msr.validate("faults.msr")?;
        self.cmd.validate("faults.cmd")?;
        for (i, c) in self.cut.iter().enumerate() {
            if !(c.at_ms.is_finite() && c.duration_ms.is_finite() && c.duration_ms >= 0.0) {
                return Err(bad(
                    &format!("faults.cut[{i}]"),
                    format!("at_ms = {}, duration_ms = {}", c.at_ms, c.duration_ms),
                    "needs a finite start and a finite duration ≥ 0",
                ));
            }
        }
        for (i, r) in self.restart.iter().enumerate() {
            if !(r.at_ms.is_finite() && r.at_ms >= 0.0) {
                return Err(bad(
                    &format!("faults.restart[{i}].at_ms"),
                    r.at_ms,
                    "must be finite and ≥ 0",
                ));
            }
        }
        Ok(())
    }
}

/// Which stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Direction {
    /// Measurements, controller → remote.
    Msr,
    /// Commands, remote → controller.
    Cmd,
}

/// One datagram, held by value, with a tag the caller gave it (the peer: the measurement's
/// own sequence number, which survives corruption of the bytes).
#[derive(Clone, Copy)]
pub struct Packet {
    len: usize,
    bytes: [u8; MAX_DATAGRAM],
    tag: u64,
}

impl std::fmt::Debug for Packet {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "Packet({} bytes)", self.len)
    }
}

impl Packet {
    /// A copy of `bytes` (truncated to [`MAX_DATAGRAM`]) with `tag`.
    pub fn new(bytes: &[u8], tag: u64) -> Self {
        let len = bytes.len().min(MAX_DATAGRAM);
        let mut buf = [0u8; MAX_DATAGRAM];
        buf[..len].copy_from_slice(&bytes[..len]);
        Self { len, bytes: buf, tag }
    }

    /// The tag given to [`FaultInjector::push`].
    pub fn tag(&self) -> u64 {
        self.tag
    }

    /// The bytes.
    pub fn as_slice(&self) -> &[u8] {
        &self.bytes[..self.len]
    }
}

/// What the injector did to one direction.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct LinkStats {
    /// Datagrams handed in.
    pub pushed: u64,
    /// Dropped by a cut.
    pub cut: u64,
    /// Dropped by loss.
    pub lost: u64,
    /// Loss bursts started.
    pub bursts: u64,
    /// Corrupted.
    pub corrupted: u64,
    /// Delayed (a delay or jitter > 0 drawn).
    pub delayed: u64,
    /// Held back and swapped with the next.
    pub reordered: u64,
    /// Released twice.
    pub duplicated: u64,
    /// Taken out by [`FaultInjector::pop_due`].
    pub released: u64,
}

#[derive(Debug)]
struct Link {
    faults: LinkFaults,
    rng: ChaCha8Rng,
    burst_left: u32,
    held: Option<(f64, Packet)>,
    queue: VecDeque<(f64, Packet)>,
    stats: LinkStats,
}

impl Link {
    fn new(faults: LinkFaults, seed: u64) -> Self {
        Self {
            faults,
            rng: ChaCha8Rng::seed_from_u64(seed),
            burst_left: 0,
            held: None,
            queue: VecDeque::with_capacity(64),
            stats: LinkStats::default(),
        }
    }

    fn enqueue(&mut self, release: f64, packet: Packet) {
        let at = self.queue.iter().position(|(r, _)| *r > release).unwrap_or(self.queue.len());
        self.queue.insert(at, (release, packet));
    }

    fn push(&mut self, bytes: &[u8], tag: u64, now: f64, cut: bool) {
        self.stats.pushed += 1;
        // The same draws for every datagram, whatever happens to it.
        let u_loss: f64 = self.rng.random();
        let u_corrupt: f64 = self.rng.random();
        let u_jitter: f64 = self.rng.random();
        let u_reorder: f64 = self.rng.random();
        let u_duplicate: f64 = self.rng.random();
        let corrupt_seed: u64 = self.rng.random();
        if cut {
            self.stats.cut += 1;
            return;
        }
        if self.burst_left > 0 {
            self.burst_left -= 1;
            self.stats.lost += 1;
            return;
        }
        let f = &self.faults;
        if u_loss < f.loss {
            self.burst_left = f.burst_length - 1;
            self.stats.lost += 1;
            self.stats.bursts += 1;
            return;
        }
        let mut packet = Packet::new(bytes, tag);
        if u_corrupt < f.corrupt && packet.len > 0 {
            let [start, end] = f.corrupt_range.unwrap_or([0, packet.len]);
            let end = end.min(packet.len);
            if start < end {
                let mut rng = ChaCha8Rng::seed_from_u64(corrupt_seed);
                for _ in 0..f.corrupt_bytes {
                    let at = rng.random_range(start..end);
                    let flip: u8 = rng.random_range(1..=255);
                    packet.bytes[at] ^= flip;
                }
                self.stats.corrupted += 1;
            }
        }
        let delay = (f.delay_ms + u_jitter * f.delay_jitter_ms) * 1e-3;
        if delay > 0.0 {
            self.stats.delayed += 1;
        }
        let release = now + delay;
        let duplicate = u_duplicate < f.duplicate;
        if u_reorder < f.reorder && self.held.is_none() {
            self.stats.reordered += 1;
            self.held = Some((release, packet));
            return;
        }
        self.enqueue(release, packet);
        if duplicate {
            self.stats.duplicated += 1;
            self.enqueue(release, packet);
        }
        if let Some((held_release, held)) = self.held.take() {
            self.enqueue(held_release.max(release), held);
        }
    }
}

/// The fault injector on both streams: see [the module docs](self).
#[derive(Debug)]
pub struct FaultInjector {
    msr: Link,
    cmd: Link,
    cuts: Vec<Cut>,
}

impl FaultInjector {
    /// An injector for `config`, seeded with `seed` (the config's own seed wins if set).
    ///
    /// # Errors
    /// [`FaultError::BadSetting`] (see [`FaultConfig::validate`]).
    pub fn new(config: &FaultConfig, seed: u64) -> Result<Self, FaultError> {
        config.validate()?;
        let seed = config.seed.unwrap_or(seed);
        Ok(Self {
            msr: Link::new(config.msr.clone(), seed ^ 0x6d73_725f_6661_756c),
            cmd: Link::new(config.cmd.clone(), seed ^ 0x636d_645f_6661_756c),
            cuts: config.cut.clone(),
        })
    }

    /// An injector that passes everything through unchanged.
    pub fn transparent() -> Self {
        Self {
            msr: Link::new(LinkFaults::default(), 0),
            cmd: Link::new(LinkFaults::default(), 0),
            cuts: Vec::new(),
        }
    }

    fn link(&mut self, direction: Direction) -> &mut Link {
        match direction {
            Direction::Msr => &mut self.msr,
            Direction::Cmd => &mut self.cmd,
        }
    }

    /// Whether `now` \[s\] is inside a cut.
    pub fn in_cut(&self, now: f64) -> bool {
        let ms = now * 1e3;
        self.cuts.iter().any(|c| c.at_ms <= ms && ms < c.at_ms + c.duration_ms)
    }

    /// Hands in a datagram at time `now` \[s\], with a `tag` that comes back with it
    /// ([`Packet::tag`]).
    pub fn push(&mut self, direction: Direction, bytes: &[u8], tag: u64, now: f64) {
        let cut = self.in_cut(now);
        self.link(direction).push(bytes, tag, now, cut);
    }

    /// The next datagram due at or before `until` \[s\], with its release time.
    pub fn pop_due(&mut self, direction: Direction, until: f64) -> Option<(Packet, f64)> {
        let link = self.link(direction);
        if link.queue.front().is_some_and(|(r, _)| *r <= until) {
            let (release, packet) = link.queue.pop_front()?;
            link.stats.released += 1;
            Some((packet, release))
        } else {
            None
        }
    }

    /// The release time of the next queued datagram \[s\], if any.
    pub fn next_release(&self, direction: Direction) -> Option<f64> {
        let link = match direction {
            Direction::Msr => &self.msr,
            Direction::Cmd => &self.cmd,
        };
        link.queue.front().map(|(r, _)| *r)
    }

    /// What was done so far to one direction.
    pub fn stats(&self, direction: Direction) -> LinkStats {
        match direction {
            Direction::Msr => self.msr.stats,
            Direction::Cmd => self.cmd.stats,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(faults: LinkFaults, n: usize) -> (Vec<Vec<u8>>, LinkStats) {
        let config = FaultConfig { msr: faults, ..FaultConfig::default() };
        let mut inj = FaultInjector::new(&config, 7).unwrap();
        let mut out = Vec::new();
        for k in 0..n {
            let t = k as f64 * 1e-3;
            inj.push(Direction::Msr, &(k as u32).to_le_bytes(), k as u64, t);
            while let Some((p, _)) = inj.pop_due(Direction::Msr, t) {
                out.push(p.as_slice().to_vec());
            }
        }
        (out, inj.stats(Direction::Msr))
    }

    #[test]
    fn transparent_by_default() {
        let (out, stats) = run(LinkFaults::default(), 50);
        assert_eq!(out.len(), 50);
        assert_eq!(stats.released, 50);
    }

    #[test]
    fn bursts_have_their_length() {
        let (out, stats) =
            run(LinkFaults { loss: 0.05, burst_length: 4, ..LinkFaults::default() }, 2000);
        assert!(stats.bursts > 20, "{stats:?}");
        assert_eq!(stats.lost as usize + out.len(), 2000);
        let seqs: Vec<u32> =
            out.iter().map(|b| u32::from_le_bytes(b[..4].try_into().unwrap())).collect();
        // Every gap is a whole number of bursts (bursts may follow each other).
        for w in seqs.windows(2) {
            assert_eq!((w[1] - w[0] - 1) % 4, 0, "gap {} -> {}", w[0], w[1]);
        }
    }

    #[test]
    fn reorder_swaps_with_the_next() {
        let (out, stats) = run(LinkFaults { reorder: 0.1, ..LinkFaults::default() }, 500);
        let seqs: Vec<u32> =
            out.iter().map(|b| u32::from_le_bytes(b[..4].try_into().unwrap())).collect();
        let swaps = seqs.windows(2).filter(|w| w[1] < w[0]).count() as u64;
        assert!(stats.reordered > 10);
        assert!(swaps >= stats.reordered - 1, "{swaps} swaps, {stats:?}");
    }
}
