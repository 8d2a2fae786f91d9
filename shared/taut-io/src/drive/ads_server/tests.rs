//! The fake server's services through the `ads` crate's client, including the ones
//! the backend does not use (sum read-write, plain sum-read, access by location).

use super::*;
use crate::drive::plc_type::Elem;
use ::ads::client::{ReadRequest, WriteReadRequest};
use ::ads::{index, AmsAddr, AmsNetId, Client, Source, Timeouts};

fn server() -> AdsServer {
    AdsServer::loopback(&[
        ("G.a", PlcType::array_1_based(2, Elem::Lreal)),
        ("G.b", PlcType::Scalar(Elem::Udint)),
    ])
    .unwrap_or_else(|e| panic!("{e}"))
}

fn client(s: &AdsServer) -> Client {
    Client::new(
        s.local_addr(),
        Timeouts::new(Duration::from_secs(2)),
        Source::Auto,
    )
    .unwrap_or_else(|e| panic!("{e}"))
}

const PLC: AmsAddr = AmsAddr::new(AmsNetId(DEFAULT_NET_ID), PLC_PORT);

#[test]
fn a_sum_read_write_takes_two_handles_in_one_request_and_they_read_back() {
    let s = server();
    s.set_f64s("G.a", &[1.5, -2.5]);
    s.set_u32("G.b", 77);
    let c = client(&s);
    let d = c.device(PLC);
    let (mut h1, mut h2) = ([0u8; 4], [0u8; 4]);
    let mut reqs = [
        WriteReadRequest::new(index::GET_SYMHANDLE_BYNAME, 0, b"G.a", &mut h1),
        WriteReadRequest::new(index::GET_SYMHANDLE_BYNAME, 0, b"g.B", &mut h2),
    ];
    d.write_read_multi(&mut reqs)
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(reqs.iter().all(|r| r.data().is_ok()));
    let (h1, h2) = (u32::from_le_bytes(h1), u32::from_le_bytes(h2));
    // SUMUP_READ (0xF080): n results, then the data.
    let mut w = Vec::new();
    for (h, len) in [(h1, 16u32), (h2, 4)] {
        for x in [index::RW_SYMVAL_BYHANDLE, h, len] {
            w.extend_from_slice(&x.to_le_bytes());
        }
    }
    let mut out = [0u8; 8 + 20];
    let n = d
        .write_read(index::SUMUP_READ, 2, &w, &mut out)
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(n, 28);
    assert_eq!(&out[..8], &[0; 8], "both results 0");
    assert_eq!(
        f64::from_le_bytes(out[16..24].try_into().unwrap_or_default()),
        -2.5
    );
    assert_eq!(
        u32::from_le_bytes(out[24..28].try_into().unwrap_or_default()),
        77
    );
    assert_eq!(s.stats().handles_acquired, 2);
}

#[test]
fn variables_answer_by_location_and_bad_handles_or_sizes_get_ads_error_codes() {
    let s = server();
    let c = client(&s);
    let d = c.device(PLC);
    let (group, offset) = ::ads::symbol::get_location(d, "G.b").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(::ads::symbol::get_size(d, "G.b").ok(), Some(4));
    d.write(group, offset, &9u32.to_le_bytes())
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.u32("G.b"), Some(9));
    assert_eq!(s.writes_of("G.b"), 1);
    let code = |r: ::ads::Result<usize>| match r {
        Err(::ads::Error::Ads(_, _, c)) => c,
        other => panic!("{other:?}"),
    };
    let mut buf = [0u8; 4];
    assert_eq!(
        code(d.read(index::RW_SYMVAL_BYHANDLE, 0xdead, &mut buf)),
        0x710
    );
    assert_eq!(code(d.read(group, offset, &mut [0u8; 3])), 0x705);
    assert_eq!(
        code(d.write_read(index::GET_SYMHANDLE_BYNAME, 0, b"G.none", &mut buf)),
        0x710
    );
    // A sub-request's error leaves the others of the sum-read intact.
    let mut ok = [0u8; 4];
    let mut bad = [0u8; 4];
    let mut reqs = [
        ReadRequest::new(group, offset, &mut ok),
        ReadRequest::new(index::RW_SYMVAL_BYHANDLE, 0xdead, &mut bad),
    ];
    d.read_multi(&mut reqs).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(reqs[0].data().ok(), Some(&9u32.to_le_bytes()[..]));
    assert!(reqs[1].data().is_err());
}

#[test]
fn a_loop_can_wait_for_a_clients_write_without_polling() {
    let s = server();
    let seen = s.write_seq();
    let addr = s.local_addr();
    let writer = std::thread::spawn(move || {
        let c = Client::new(addr, Timeouts::new(Duration::from_secs(2)), Source::Auto).ok()?;
        let d = c.device(PLC);
        let (g, o) = ::ads::symbol::get_location(d, "G.b").ok()?;
        std::thread::sleep(Duration::from_millis(20));
        d.write(g, o, &5u32.to_le_bytes()).ok()
    });
    let now = s.wait_write(seen, Duration::from_secs(5));
    assert!(now > seen);
    assert_eq!(s.u32("G.b"), Some(5));
    assert!(writer.join().ok().flatten().is_some());
    // With nothing written, it returns at its timeout.
    assert_eq!(s.wait_write(now, Duration::from_millis(10)), now);
}

/// Contract: a sum-read whose sub-reads name lengths larger than the answer may hold is
/// refused with a size error at once. A regression (found by `taut-fuzz`): the server
/// padded every failed sub-read to its named length, so one 60-byte request made it zero
/// 4 GB and hold its state's lock for seconds, stalling the sim behind it.
#[test]
fn a_sum_read_naming_a_huge_length_is_refused_without_allocating_it() {
    let s = server();
    let c = client(&s);
    let d = c.device(PLC);
    let mut w = Vec::new();
    for x in [index::RW_SYMVAL_BYHANDLE, 0x1234, 0xF000_0000u32] {
        w.extend_from_slice(&x.to_le_bytes());
    }
    let mut out = [0u8; 64];
    let t0 = std::time::Instant::now();
    let r = d.write_read(index::SUMUP_READ, 1, &w, &mut out);
    assert!(r.is_err(), "answered {r:?}");
    assert!(
        t0.elapsed() < Duration::from_secs(1),
        "took {:?}",
        t0.elapsed()
    );
}

/// Contract: the server outlives its clients when asked to: `linger` returns once the
/// last client has closed, and says so, or says it did not at its bound. A regression:
/// a sim shut down with the set closed the connection under driveio's last writes, so
/// `enable := FALSE` never landed and a clean run ended with a drive-link fault.
#[test]
fn linger_waits_for_the_last_client_to_close_and_no_longer() {
    let s = server();
    assert!(s.linger(Duration::from_millis(1)), "no client: at once");
    let c = std::net::TcpStream::connect(s.local_addr()).unwrap_or_else(|e| panic!("{e}"));
    let t0 = std::time::Instant::now();
    // Until the server has taken the connection in (linger(0) then says "not closed").
    while s.linger(Duration::ZERO) && t0.elapsed() < Duration::from_secs(2) {
        std::thread::yield_now();
    }
    assert!(
        !s.linger(Duration::from_millis(30)),
        "a client is connected"
    );
    let closer = std::thread::spawn(move || {
        std::thread::sleep(Duration::from_millis(20));
        drop(c);
    });
    let t0 = std::time::Instant::now();
    assert!(s.linger(Duration::from_secs(5)), "the client closed");
    assert!(
        t0.elapsed() < Duration::from_secs(2),
        "took {:?}",
        t0.elapsed()
    );
    let _ = closer.join();
}
