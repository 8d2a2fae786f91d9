//! Fuzzing of every decoder (FAULTS 24): proptest over arbitrary bytes and
//! over mutations of a kept corpus of real captures (`camera/corpus/`: bytes
//! the project's VRPN server wrote on its sockets, NatNet frames from the
//! encoder). Bounded: a few thousand cases per decoder, well under a minute in
//! `cargo test --release`. `capture_corpus` (ignored) rewrites the corpus.
#![allow(clippy::expect_used, clippy::unwrap_used)] // a failed expectation is a failed test

use std::io::{Read, Write};
use std::net::{Ipv4Addr, SocketAddrV4, TcpListener, TcpStream, UdpSocket};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use proptest::prelude::*;

use crate::camera::natnet::codec::{self as nat, Version};
use crate::camera::vrpn::codec::{self, Header, PosQuat, SystemType, Timestamp};
use crate::camera::vrpn::{ClientConfig, ConnectMode, VrpnClient, VrpnServer};
use taut_core::timing::now_ns;

const CORPUS: [&str; 6] = [
    "vrpn-tcp-session.bin",
    "vrpn-udp-datagram.bin",
    "vrpn-udp-request.bin",
    "natnet-4.1-frame.bin",
    "natnet-3.0-frame.bin",
    "natnet-serverinfo.bin",
];

fn corpus_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src/camera/corpus")
}

fn corpus() -> Vec<Vec<u8>> {
    CORPUS
        .iter()
        .map(|n| std::fs::read(corpus_dir().join(n)).unwrap_or_else(|e| panic!("corpus {n}: {e}")))
        .collect()
}

use crate::camera::exercise::{natnet as natnet_all, vrpn as vrpn_all};

/// A corpus entry with up to 16 byte replacements, an insertion and a cut.
fn mutated() -> impl Strategy<Value = Vec<u8>> {
    (
        0..CORPUS.len(),
        prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 0..16),
        prop::option::of((
            any::<prop::sample::Index>(),
            prop::collection::vec(any::<u8>(), 1..32),
        )),
        prop::option::of(any::<prop::sample::Index>()),
    )
        .prop_map(|(i, flips, insert, cut)| {
            let mut b = corpus()[i].clone();
            for (at, v) in flips {
                if !b.is_empty() {
                    let k = at.index(b.len());
                    b[k] = v;
                }
            }
            if let Some((at, bytes)) = insert {
                let k = at.index(b.len() + 1);
                b.splice(k..k, bytes);
            }
            if let Some(at) = cut {
                b.truncate(at.index(b.len() + 1));
            }
            b
        })
}

fn config(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config(4000))]

    #[test]
    fn vrpn_decoders_never_panic_on_arbitrary_bytes(b in prop::collection::vec(any::<u8>(), 0..600)) {
        vrpn_all(&b);
    }

    #[test]
    fn vrpn_decoders_never_panic_on_mutated_captures(b in mutated()) {
        vrpn_all(&b);
    }

    #[test]
    fn natnet_decoders_never_panic_on_arbitrary_bytes(b in prop::collection::vec(any::<u8>(), 0..600)) {
        natnet_all(&b);
    }

    #[test]
    fn natnet_decoders_never_panic_on_mutated_captures(b in mutated()) {
        natnet_all(&b);
    }
}

/// A hand-made server that writes `bytes` to a TCP-only client after the
/// captured session's cookie; the client must neither panic nor stall.
fn feed_client(bytes: &[u8]) -> crate::camera::SourceCounters {
    let l = TcpListener::bind(SocketAddrV4::new(Ipv4Addr::LOCALHOST, 0)).expect("bind");
    l.set_nonblocking(true).expect("nonblocking");
    let port = l.local_addr().expect("addr").port();
    let cfg = ClientConfig::new(
        "Tracker0",
        SocketAddrV4::new(Ipv4Addr::LOCALHOST, port),
        ConnectMode::TcpOnly,
    );
    let mut cli = VrpnClient::new(cfg).expect("client");
    let mut out = Vec::new();
    let end = Instant::now() + Duration::from_secs(5);
    let mut peer = None;
    while peer.is_none() && Instant::now() < end {
        cli.poll(now_ns(), &mut out).expect("poll");
        peer = l.accept().ok().map(|(s, _)| s);
    }
    let mut peer: TcpStream = peer.expect("client connects");
    peer.set_nonblocking(false).expect("blocking");
    // A write error is fine: the client may drop the link on garbage.
    let _ = peer.write_all(bytes);
    let _ = peer.shutdown(std::net::Shutdown::Write);
    let end = Instant::now() + Duration::from_millis(300);
    while Instant::now() < end {
        crate::camera::io::wait_readable(&[cli.fd()], 5);
        cli.poll(now_ns(), &mut out).expect("poll");
    }
    cli.counters()
}

proptest! {
    #![proptest_config(config(12))]

    #[test]
    fn a_live_client_survives_mutated_sessions(b in mutated()) {
        let c = feed_client(&b);
        // No report out of nothing: each needs 88 bytes after the cookie.
        let most = (b.len().saturating_sub(codec::COOKIE_LEN) / 88) as u64;
        prop_assert!(c.received + c.other_bodies <= most);
    }
}

#[test]
fn corpus_captures_decode_completely() {
    let c = corpus();
    let tcp = &c[0];
    assert!(codec::check_cookie(tcp).is_ok());
    let msgs: Vec<_> = codec::messages(&tcp[codec::COOKIE_LEN..])
        .collect::<Result<_, _>>()
        .expect("whole session decodes");
    let senders: Vec<_> = msgs
        .iter()
        .filter(|m| m.header.type_id == SystemType::SenderDescription.id())
        .filter_map(|m| codec::decode_description(m.body).ok())
        .collect();
    assert_eq!(senders, vec!["VRPN Control", "Other", "Tracker0"]);
    assert_eq!(
        msgs.iter()
            .filter(|m| PosQuat::decode(m.body).is_ok())
            .count(),
        6
    );
    let udp: Vec<_> = codec::messages(&c[1])
        .collect::<Result<_, _>>()
        .expect("datagram decodes");
    assert_eq!(udp.len(), 3, "three reports in one datagram");
    assert!(udp.iter().all(|m| PosQuat::decode(m.body).is_ok()));
    assert!(codec::decode_udp_request(&c[2]).is_ok());
    for (i, v) in [(3, Version::new(4, 1)), (4, Version::new(3, 0))] {
        let (_, p) = nat::split_packet(&c[i]).expect("split");
        assert_eq!(nat::decode_frame(p, v).map(|f| f.rigid_bodies.len()), Ok(2));
    }
    let (_, p) = nat::split_packet(&c[5]).expect("split");
    assert!(nat::decode_server_info(p).is_ok());
    assert!(vrpn_all(tcp) > 10);
}

#[test]
fn the_captured_session_replayed_to_a_client_yields_its_reports() {
    let c = corpus();
    let counters = feed_client(&c[0]);
    assert_eq!(
        (counters.received, counters.other_bodies, counters.malformed),
        (3, 3, 0)
    );
}

fn pose(i: u32) -> PosQuat {
    PosQuat {
        sensor: 0,
        position: [0.1 * f64::from(i), 0.2, 0.3],
        quat_xyzw: [0.0, 0.0, 0.0, 1.0],
    }
}

fn pump(srv: &mut VrpnServer, sock: &mut TcpStream, into: &mut Vec<u8>, ms: u64) {
    sock.set_nonblocking(true).expect("nonblocking");
    let end = Instant::now() + Duration::from_millis(ms);
    let mut b = [0u8; 4096];
    while Instant::now() < end {
        srv.poll(now_ns()).expect("poll");
        srv.flush();
        match sock.read(&mut b) {
            Ok(n) if n > 0 => into.extend_from_slice(&b[..n]),
            _ => std::thread::sleep(Duration::from_millis(1)),
        }
    }
}

fn describe_client(b: &mut Vec<u8>, udp_port: Option<u16>) {
    let h = |sender, type_id, len| Header {
        body_len: len,
        time: Timestamp::default(),
        sender,
        type_id,
        seq: 0,
    };
    if let Some(p) = udp_port {
        let body = codec::encode_udp_description(Ipv4Addr::LOCALHOST);
        codec::encode_message(
            b,
            &h(i32::from(p), SystemType::UdpDescription.id(), body.len()),
            &body,
        );
    }
    let d = codec::encode_description("Tracker0");
    codec::encode_message(b, &h(0, SystemType::SenderDescription.id(), d.len()), &d);
}

/// Rewrites the corpus from real sockets: `cargo test --release -p taut capture_corpus -- --ignored`.
#[test]
#[ignore]
fn capture_corpus() {
    let dir = corpus_dir();
    std::fs::create_dir_all(&dir).expect("corpus dir");
    capture_vrpn_tcp(&dir);
    capture_vrpn_connect_back(&dir);
    capture_natnet(&dir);
}

/// A TCP-only VRPN session: everything the server wrote after our connect.
fn capture_vrpn_tcp(dir: &std::path::Path) {
    let lo = Ipv4Addr::LOCALHOST;
    let mut srv =
        VrpnServer::bind(SocketAddrV4::new(lo, 0), &["Other", "Tracker0"]).expect("server");
    let mut sock = TcpStream::connect(SocketAddrV4::new(lo, srv.port())).expect("connect");
    let mut hello = codec::encode_cookie().to_vec();
    describe_client(&mut hello, None);
    sock.write_all(&hello).expect("hello");
    let mut got = Vec::new();
    pump(&mut srv, &mut sock, &mut got, 200);
    for i in 0..3 {
        let t = Timestamp::from_ns(1_000_000_000 + u64::from(i) * 1_000_000);
        srv.report("Other", &pose(10 + i), t);
        srv.report("Tracker0", &pose(i), t);
    }
    pump(&mut srv, &mut sock, &mut got, 200);
    std::fs::write(dir.join(CORPUS[0]), &got).expect("write");
}

/// VRPN connect-back: our request, then one datagram of three reports.
fn capture_vrpn_connect_back(dir: &std::path::Path) {
    let lo = Ipv4Addr::LOCALHOST;
    let mut srv =
        VrpnServer::bind(SocketAddrV4::new(lo, 0), &["A", "B", "Tracker0"]).expect("server");
    let l = TcpListener::bind(SocketAddrV4::new(lo, 0)).expect("listen");
    let udp = UdpSocket::bind(SocketAddrV4::new(lo, 0)).expect("udp");
    udp.set_read_timeout(Some(Duration::from_secs(2)))
        .expect("timeout");
    let req = codec::encode_udp_request(lo, l.local_addr().expect("addr").port());
    std::fs::write(dir.join(CORPUS[2]), &req).expect("write");
    udp.send_to(&req, SocketAddrV4::new(lo, srv.port()))
        .expect("request");
    l.set_nonblocking(true).expect("nonblocking");
    let mut sock = loop {
        srv.poll(now_ns()).expect("poll");
        if let Ok((s, _)) = l.accept() {
            break s;
        }
    };
    let mut hello = codec::encode_cookie().to_vec();
    describe_client(&mut hello, Some(udp.local_addr().expect("addr").port()));
    sock.set_nonblocking(false).expect("blocking");
    sock.write_all(&hello).expect("hello");
    let mut ignore = Vec::new();
    pump(&mut srv, &mut sock, &mut ignore, 200);
    for (i, b) in ["A", "B", "Tracker0"].iter().enumerate() {
        srv.report(b, &pose(i as u32), Timestamp::from_ns(2_000_000_000));
    }
    srv.flush();
    let mut d = [0u8; 2048];
    let n = udp.recv(&mut d).expect("datagram");
    std::fs::write(dir.join(CORPUS[1]), &d[..n]).expect("write");
}

/// NatNet frames (4.1 and 3.0) and a server info, from the encoder.
fn capture_natnet(dir: &std::path::Path) {
    let rb = |id: i32| nat::RigidBody {
        id,
        position: [0.1, 0.2, 0.3],
        quat_xyzw: [0.0, 0.0, 0.0, 1.0],
        mean_error: 1e-4,
        tracking_valid: true,
    };
    let f = nat::FrameOfData {
        frame_number: 77,
        rigid_bodies: vec![rb(1), rb(2)],
        timecode: (0, 0),
        timestamp_s: 3.5,
        stamps: [1, 2, 3],
        precision: (0, 0),
        params: 0,
    };
    let x = nat::Extras {
        marker_sets: vec![("Platform".into(), 3)],
        skeletons: vec![2],
        labeled_markers: 2,
        force_plates: vec![(1, 2)],
    };
    std::fs::write(
        dir.join(CORPUS[3]),
        nat::encode_frame(&f, Version::new(4, 1), &x),
    )
    .expect("write");
    std::fs::write(
        dir.join(CORPUS[4]),
        nat::encode_frame(&f, Version::new(3, 0), &x),
    )
    .expect("write");
    let info = nat::ServerInfo {
        app_name: "Motive".into(),
        app_version: [3, 1, 0, 0],
        natnet_version: [4, 1, 0, 0],
        clock_hz: 10_000_000,
        data_port: 1511,
        multicast: true,
        multicast_group: nat::DEFAULT_MULTICAST,
    };
    std::fs::write(dir.join(CORPUS[5]), nat::encode_server_info(&info)).expect("write");
}
