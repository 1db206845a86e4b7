//! Decode, encode, `check_finite`, the sequence helpers and error formatting allocate
//! nothing.
//!
//! `assert_no_alloc`'s global allocator (the test binary's, in `main.rs`) counts the
//! (de)allocations made on the test's own thread inside `assert_no_alloc(…)`, so the test
//! harness's threads, and the other tests of the binary, cannot disturb the count.

use std::fmt::Write as _;
use std::hint::black_box;

use fri_protocol::{
    CMD_SIZE, CmdDatagram, CommandFlags, DecodeError, MSR_SIZE, MsrDatagram, SendCounter,
    SeqTracker, seq_diff,
};

use assert_no_alloc::{assert_no_alloc, reset_violation_count, violation_count};

/// Runs `f` with the allocator armed on this thread and returns the number of
/// (de)allocations it made.
fn count_allocations(f: impl FnOnce()) -> usize {
    reset_violation_count();
    assert_no_alloc(f);
    violation_count() as usize
}

/// A fixed-size text sink, to format errors the way a non-allocating logger would.
struct StackText {
    buf: [u8; 256],
    len: usize,
}

impl std::fmt::Write for StackText {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        let end = self.len + s.len();
        if end > self.buf.len() {
            return Err(std::fmt::Error);
        }
        self.buf[self.len..end].copy_from_slice(s.as_bytes());
        self.len = end;
        Ok(())
    }
}

#[test]
fn codec_and_sequence_helpers_do_not_allocate() {
    // The counter must see an allocation when there is one.
    let seen = count_allocations(|| {
        black_box(Box::new(1u64));
    });
    assert_eq!(seen, 2, "the counting allocator must see a Box made and dropped");

    // Everything prepared outside the counted section.
    let mut msr = MsrDatagram::default();
    msr.data.msr_jnt_pos = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7];
    msr.data.cmd_jnt_pos = msr.data.msr_jnt_pos;
    let mut krc = SendCounter::new(65_000);
    let mut remote = SendCounter::new(0);
    let mut remote_view = SeqTracker::new();
    let mut krc_view = SeqTracker::new();
    let mut msr_buf = [0u8; MSR_SIZE];
    let mut cmd_buf = [0u8; CMD_SIZE];
    let mut bad = [0u8; MSR_SIZE];
    bad[4..8].copy_from_slice(&[0x94, 0x03, 0x05, 0x10]);
    let mut text = StackText { buf: [0; 256], len: 0 };
    let mut last_cmd_seq = 0u16;

    let allocations = count_allocations(|| {
        for cycle in 0..10_000u32 {
            // Simulated controller: measurement out.
            msr.header = krc.msr_header(last_cmd_seq);
            msr.interface.timestamp = cycle as f32 * 1e-3;
            msr.encode(&mut msr_buf);

            // Daemon: measurement in, command out.
            let received = MsrDatagram::decode(black_box(&msr_buf)).unwrap();
            received.check_finite().unwrap();
            let event = remote_view.observe(received.header.send_seq_count);
            assert!(event.is_new());
            let mut cmd = CmdDatagram {
                header: remote.reply_header(&received.header),
                ..CmdDatagram::default()
            };
            cmd.command.flags = CommandFlags::JOINT_IMPEDANCE;
            cmd.command.jnt_pos = received.data.mirror_jnt_pos();
            cmd.command.add_jnt_trq[6] = (cycle % 7) as f32;
            cmd.check_finite().unwrap();
            cmd.encode(&mut cmd_buf);

            // Simulated controller: command in.
            let answer = CmdDatagram::decode(black_box(&cmd_buf)).unwrap();
            answer.check_finite().unwrap();
            assert_eq!(answer.header.refl_seq_count, msr.header.send_seq_count);
            krc_view.observe(answer.header.send_seq_count);
            last_cmd_seq = answer.header.send_seq_count;
            black_box(seq_diff(last_cmd_seq, received.header.send_seq_count));

            // Error paths, including formatting into a fixed buffer.
            let err = MsrDatagram::decode(black_box(&bad)).unwrap_err();
            assert_eq!(err, DecodeError::WrongDatagramId { expected: 0x2006, actual: 0x1005 });
            let short = CmdDatagram::decode(black_box(&cmd_buf[..100])).unwrap_err();
            let mut nan = cmd;
            nan.command.jnt_pos[2] = f32::NAN;
            let non_finite = nan.check_finite().unwrap_err();
            text.len = 0;
            write!(text, "{err}; {short}; {non_finite}").unwrap();
        }
    });

    assert_eq!(allocations, 0, "the real-time path allocated");
    assert_eq!(remote_view.stats().in_order, 9_999);
    assert_eq!(krc_view.stats().in_order, 9_999);
    let message = std::str::from_utf8(&text.buf[..text.len]).unwrap();
    assert_eq!(
        message,
        "wrong datagram id: expected 0x2006, got 0x1005; \
         wrong datagram length: expected 376 bytes, got 100; \
         non-finite value NaN in command.jnt_pos[2]"
    );
}
