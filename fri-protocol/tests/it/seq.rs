//! Sequence counters: wrap 65535 -> 0, reply headers, and the tracker's classification.

use fri_protocol::{
    CmdDatagram, Header, MsrDatagram, SendCounter, SeqEvent, SeqStats, SeqTracker, seq_diff,
};

#[test]
fn seq_diff_wraps() {
    assert_eq!(seq_diff(0, 65535), 1);
    assert_eq!(seq_diff(65535, 0), -1);
    assert_eq!(seq_diff(5, 5), 0);
    assert_eq!(seq_diff(100, 50), 50);
    assert_eq!(seq_diff(50, 100), -50);
    assert_eq!(seq_diff(2, 65534), 4);
    assert_eq!(seq_diff(32767, 0), 32767);
    assert_eq!(seq_diff(32768, 0), -32768);
    assert_eq!(seq_diff(0, 32768), -32768);
}

#[test]
fn send_counter_wraps_at_65535() {
    let mut c = SendCounter::new(65534);
    assert_eq!(c.peek(), 65534);
    assert_eq!(c.next_seq(), 65534);
    assert_eq!(c.next_seq(), 65535);
    assert_eq!(c.next_seq(), 0);
    assert_eq!(c.next_seq(), 1);
    assert_eq!(c.peek(), 2);
    assert_eq!(SendCounter::default().peek(), 0);
}

#[test]
fn reply_header_reflects_the_measurement() {
    let mut c = SendCounter::new(65535);
    let msr = Header::msr(777, 12);
    assert_eq!(
        c.reply_header(&msr),
        Header {
            send_seq_count: 65535,
            refl_seq_count: 777,
            packet_size: 376,
            datagram_id: 0x1005,
        }
    );
    let next = c.reply_header(&Header::msr(778, 65535));
    assert_eq!((next.send_seq_count, next.refl_seq_count), (0, 778));

    let mut sim = SendCounter::new(9);
    assert_eq!(
        sim.msr_header(4),
        Header { send_seq_count: 9, refl_seq_count: 4, packet_size: 916, datagram_id: 0x2006 }
    );
}

#[test]
fn tracker_in_order_across_the_wrap() {
    let mut t = SeqTracker::new();
    assert_eq!(t.newest(), None);
    assert_eq!(t.observe(65534), SeqEvent::First);
    assert_eq!(t.observe(65535), SeqEvent::InOrder);
    assert_eq!(t.observe(0), SeqEvent::InOrder);
    assert_eq!(t.observe(1), SeqEvent::InOrder);
    assert_eq!(t.newest(), Some(1));
    assert_eq!(t.stats(), SeqStats { received: 4, in_order: 3, ..SeqStats::default() });
}

#[test]
fn tracker_gaps_duplicates_and_old_packets() {
    let mut t = SeqTracker::new();
    assert_eq!(t.observe(65533), SeqEvent::First);
    // 65534, 65535, 0 lost: a gap across the wrap.
    assert_eq!(t.observe(1), SeqEvent::Gap { missed: 3 });
    assert_eq!(t.observe(1), SeqEvent::Duplicate);
    // A late one from before the gap.
    assert_eq!(t.observe(65535), SeqEvent::Old { behind: 2 });
    assert_eq!(t.newest(), Some(1));
    assert_eq!(t.observe(2), SeqEvent::InOrder);
    assert_eq!(t.observe(5), SeqEvent::Gap { missed: 2 });
    assert_eq!(t.observe(4), SeqEvent::Old { behind: 1 });
    assert_eq!(t.observe(6), SeqEvent::InOrder);
    assert_eq!(
        t.stats(),
        SeqStats { received: 8, in_order: 2, gaps: 2, missed: 5, duplicates: 1, old: 2 }
    );
}

#[test]
fn tracker_extremes_and_reset() {
    let mut t = SeqTracker::new();
    t.observe(0);
    assert_eq!(t.observe(32767), SeqEvent::Gap { missed: 32766 });
    assert_eq!(t.newest(), Some(32767));
    // Exactly half the ring away counts as behind.
    assert_eq!(t.observe(65535), SeqEvent::Old { behind: 32768 });
    assert_eq!(t.newest(), Some(32767));

    // A peer restart: everything looks old until the tracker is reset.
    assert_eq!(t.observe(10), SeqEvent::Old { behind: 32757 });
    t.reset();
    assert_eq!(t.newest(), None);
    assert_eq!(t.observe(10), SeqEvent::First);
    assert_eq!(t.observe(11), SeqEvent::InOrder);
    assert_eq!(t.stats().received, 6);
}

#[test]
fn event_is_new() {
    assert!(SeqEvent::First.is_new());
    assert!(SeqEvent::InOrder.is_new());
    assert!(SeqEvent::Gap { missed: 4 }.is_new());
    assert!(!SeqEvent::Duplicate.is_new());
    assert!(!SeqEvent::Old { behind: 1 }.is_new());
}

/// Both sides over many cycles through the codec, across two wraps, with one lost
/// measurement: each command reflects the measurement it answers.
#[test]
fn exchange_through_the_codec() {
    let mut krc = SendCounter::new(65000);
    let mut remote = SendCounter::new(3);
    let mut krc_view = SeqTracker::new();
    let mut remote_view = SeqTracker::new();
    let mut last_cmd_seq = 0;
    let mut gaps = 0;
    for cycle in 0..70_000u32 {
        let msr = MsrDatagram { header: krc.msr_header(last_cmd_seq), ..MsrDatagram::default() };
        if cycle == 35_000 {
            continue; // lost on the wire
        }
        let received = MsrDatagram::decode(&msr.to_bytes()).unwrap();
        match remote_view.observe(received.header.send_seq_count) {
            SeqEvent::First | SeqEvent::InOrder => {}
            SeqEvent::Gap { missed } => {
                assert_eq!(missed, 1);
                gaps += 1;
            }
            other => panic!("unexpected {other:?} at cycle {cycle}"),
        }
        let cmd =
            CmdDatagram { header: remote.reply_header(&received.header), ..CmdDatagram::default() };
        let answer = CmdDatagram::decode(&cmd.to_bytes()).unwrap();
        assert_eq!(answer.header.refl_seq_count, msr.header.send_seq_count);
        assert!(krc_view.observe(answer.header.send_seq_count).is_new());
        last_cmd_seq = answer.header.send_seq_count;
    }
    assert_eq!(gaps, 1);
    assert_eq!(remote_view.stats().missed, 1);
    assert_eq!(krc_view.stats().in_order, 70_000 - 2);
    assert_eq!(krc.peek(), 65000u16.wrapping_add(70_000u32 as u16));
}
