//! The UDP link against a peer that sends garbage: nothing panics, garbage is counted, real
//! frames after it still arrive, and a stranger's garbage never redirects a `udpin` link's
//! replies (only a sender of a valid frame becomes the peer).

use remora_mavlink::{Link, MavMessage, MavlinkParams, encode};
use std::net::UdpSocket;
use std::time::Duration;

fn heartbeat_frame(seq: u8) -> Vec<u8> {
    encode::frame_v2(seq, &MavMessage::HEARTBEAT(encode::heartbeat()))
}

#[test]
fn garbage_is_counted_real_frames_survive_and_strangers_do_not_become_the_peer() {
    let port = UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let link = Link::open(&MavlinkParams {
        endpoint: format!("udpin:127.0.0.1:{port}"),
        ..MavlinkParams::default()
    })
    .unwrap();
    let autopilot = UdpSocket::bind("127.0.0.1:0").unwrap();
    autopilot
        .set_read_timeout(Some(Duration::from_secs(2)))
        .unwrap();
    let stranger = UdpSocket::bind("127.0.0.1:0").unwrap();
    stranger
        .set_read_timeout(Some(Duration::from_millis(300)))
        .unwrap();
    let to = ("127.0.0.1", port);

    // Before anyone valid spoke: nothing can be sent, whatever garbage arrived.
    stranger.send_to(&[0xFD, 0xFF, 0, 0, 0, 0], to).unwrap();
    assert!(link.recv().unwrap().is_none());
    link.send(&MavMessage::HEARTBEAT(encode::heartbeat()))
        .unwrap();
    assert_eq!(link.counters().unsent_no_peer, 1);

    // The autopilot speaks: it becomes the peer.
    autopilot.send_to(&heartbeat_frame(1), to).unwrap();
    let mut got = None;
    for _ in 0..10 {
        if let Some(m) = link.recv().unwrap() {
            got = Some(m);
            break;
        }
    }
    assert_eq!(got.expect("heartbeat").0.sequence, 1);

    // A flood of garbage (one datagram even starting like a maximal frame), then a real frame.
    let mut x: u32 = 12345;
    for i in 0..200u32 {
        let n = 1 + (i as usize * 7) % 280;
        let mut d: Vec<u8> = (0..n)
            .map(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12_345);
                (x >> 16) as u8
            })
            .collect();
        if i % 4 == 0 {
            d[0] = 0xFD;
        }
        stranger.send_to(&d, to).unwrap();
    }
    autopilot.send_to(&heartbeat_frame(2), to).unwrap();
    let mut seqs = Vec::new();
    for _ in 0..1000 {
        if let Some((h, _)) = link.recv().unwrap() {
            seqs.push(h.sequence);
            break;
        }
    }
    assert_eq!(seqs, vec![2], "the real frame after the garbage arrives");
    let c = link.counters();
    assert_eq!(c.garbage_datagrams, 201, "{c:?}");
    assert!(c.garbage_bytes > 0);
    assert_eq!(c.received, 2);

    // Replies still go to the autopilot, not to the stranger.
    link.send(&MavMessage::HEARTBEAT(encode::heartbeat()))
        .unwrap();
    let mut buf = [0u8; 512];
    let (n, _) = autopilot.recv_from(&mut buf).unwrap();
    assert_eq!(buf[0], 0xFD);
    assert!(n > 10);
    assert!(
        stranger.recv_from(&mut buf).is_err(),
        "nothing to the stranger"
    );
}
