//! A KRC driven by hand over loopback UDP: the emulator of `lwrd::sim::krc` without its
//! network side, in lockstep with the test, which decides when it sends, what else reaches
//! the daemon, and what it does with the answers.

use super::repo_path;
use super::udp::LONG;
use lwrd::daemon::{Daemon, Request, State, Status};
use lwrd::fri_protocol::{CmdDatagram, MSR_SIZE};
use lwrd::sim::Krc;
use lwrd::sim::peer::SimConfig;
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

/// The test's KRC: the emulator, its socket, and what it has seen of the daemon.
pub struct HandKrc {
    pub krc: Krc,
    pub socket: UdpSocket,
    /// Another socket on another port: the daemon must not take its datagrams.
    pub stranger: UdpSocket,
    pub daemon: SocketAddr,
    pub last: Option<[u8; MSR_SIZE]>,
    pub history: Vec<[u8; MSR_SIZE]>,
    /// The answers of the measurements sent, in order.
    pub answers_seen: Vec<CmdDatagram>,
    pub answers: u64,
    pub cycles: u64,
    /// Lose every n-th answer on its way to the emulator.
    pub lose_every: Option<u64>,
}

/// A socket for a hand KRC (bind it first to give its address to the daemon).
pub fn krc_socket() -> UdpSocket {
    UdpSocket::bind("127.0.0.1:0").unwrap()
}

/// `config/sim.toml`'s emulator with `KEY=VALUE` settings (`lwrd sim-peer --set`).
pub fn emulator(sets: &[&str]) -> Krc {
    let text = std::fs::read_to_string(repo_path("config/sim.toml")).unwrap();
    let sets: Vec<String> = sets.iter().map(|s| (*s).to_owned()).collect();
    let config = SimConfig::from_toml_str_with(&text, &repo_path("config"), &sets).unwrap();
    config.build_krc().unwrap()
}

impl HandKrc {
    /// `config/sim.toml`'s emulator sending from `socket` to `daemon_addr`.
    pub fn new(daemon_addr: SocketAddr, socket: UdpSocket) -> Self {
        Self::with(daemon_addr, socket, emulator(&[]))
    }

    /// `krc` sending from `socket` to `daemon_addr`.
    pub fn with(daemon_addr: SocketAddr, socket: UdpSocket, krc: Krc) -> Self {
        socket.set_read_timeout(Some(Duration::from_millis(500))).unwrap();
        Self {
            krc,
            socket,
            stranger: UdpSocket::bind("127.0.0.1:0").unwrap(),
            daemon: daemon_addr,
            last: None,
            history: Vec::new(),
            answers_seen: Vec::new(),
            answers: 0,
            cycles: 0,
            lose_every: None,
        }
    }

    /// Receives one answer (or times out); asserts it decodes and is finite.
    pub fn answer(&mut self) -> Option<CmdDatagram> {
        let mut buf = [0u8; 2048];
        let n = self.socket.recv(&mut buf).ok()?;
        let cmd = CmdDatagram::decode(&buf[..n]).expect("every answer decodes");
        cmd.command.check_finite().expect("every answer is finite");
        self.answers += 1;
        Some(cmd)
    }

    /// One KRC cycle: `hostile` datagrams first (none of which is answered, except those
    /// `answered` says), then the measurement, then its answer to the emulator.
    pub fn cycle(&mut self, hostile: &[Vec<u8>], answered: usize) {
        let msr = self.krc.measurement();
        for h in hostile {
            self.socket.send_to(h, self.daemon).unwrap();
        }
        for _ in 0..answered {
            self.answer().expect("an answer to a hostile-but-valid datagram");
        }
        if let Some(msr) = msr {
            let bytes = msr.to_bytes();
            self.socket.send_to(&bytes, self.daemon).unwrap();
            self.last = Some(bytes);
            self.history.push(bytes);
            let seq = msr.header.send_seq_count;
            let cmd = loop {
                let cmd = self.answer().expect("the measurement is answered");
                if cmd.header.refl_seq_count == seq {
                    break cmd;
                }
            };
            self.cycles += 1;
            self.answers_seen.push(cmd);
            if self.lose_every.is_none_or(|n| !self.cycles.is_multiple_of(n)) {
                self.krc.receive(&cmd.to_bytes(), 0.0);
            }
        }
        self.krc.finish_cycle().unwrap();
    }

    /// Cycles until `done` holds for the daemon's status.
    pub fn until(&mut self, d: &mut Daemon, what: &str, mut done: impl FnMut(&Status) -> bool) {
        for _ in 0..20_000 {
            self.cycle(&[], 0);
            if done(&settled(d, self)) {
                return;
            }
        }
        panic!("{what} did not happen; status {:?}", d.status().state);
    }

    /// `n` cycles; the status after them.
    pub fn run(&mut self, d: &mut Daemon, n: usize) -> Status {
        for _ in 0..n {
            self.cycle(&[], 0);
        }
        settled(d, self)
    }
}

/// The robot's sequence number of a measurement datagram.
pub fn seq_of(bytes: &[u8]) -> u16 {
    u16::from_le_bytes([bytes[0], bytes[1]])
}

/// The status once the daemon has published the cycle of the last measurement sent.
pub fn settled(d: &mut Daemon, k: &HandKrc) -> Status {
    let seq = k.last.map(|b| seq_of(&b));
    let deadline = std::time::Instant::now() + LONG;
    loop {
        let now = d.status();
        if seq.is_none() || (now.fri_live && Some(now.seq) == seq) {
            return now;
        }
        assert!(std::time::Instant::now() < deadline, "no status for seq {seq:?}");
        std::thread::yield_now();
    }
}

/// Cycles until `Monitoring`, requests the start, cycles until `Running`.
pub fn engage(d: &mut Daemon, k: &mut HandKrc) {
    k.until(d, "monitoring", |s| s.state == State::Monitoring);
    d.request(Request::Start).unwrap();
    k.until(d, "running", |s| s.state == State::Running);
}
