//! Every camera decoder run over one input, the way a fuzzer drives them: the VRPN
//! codec as a TCP stream (cookie first) and as a datagram, and the NatNet codec in every
//! version it speaks. Used by the camera's own fuzz tests and by `taut-fuzz`.

use crate::camera::natnet::codec::{self as nat, Version};
use crate::camera::vrpn::codec::{self, PosQuat};

/// Runs every VRPN decoder over `b`; the number of messages it framed.
///
/// # Panics
/// When the framer claims to have read past the end of `b` (a decoder bug).
pub fn vrpn(b: &[u8]) -> usize {
    let mut seen = 0;
    let _ = codec::check_cookie(b);
    let _ = codec::decode_udp_request(b);
    for start in [0, codec::COOKIE_LEN.min(b.len())] {
        let mut consumed = 0;
        for m in codec::messages(&b[start..]) {
            let Ok(m) = m else { break };
            consumed += codec::HEADER_LEN + codec::padded(m.body.len());
            assert!(consumed <= b.len() - start, "never reads past the end");
            let _ = codec::decode_description(m.body);
            let _ = codec::decode_udp_description(m.header.sender, m.body);
            let _ = PosQuat::decode(m.body);
            let _ = codec::Velocity::decode(m.body);
            let _ = codec::check_time(m.header.time);
            seen += 1;
        }
    }
    seen
}

/// Runs every NatNet decoder over `b` (a datagram, or a bare payload) in every version.
pub fn natnet(b: &[u8]) {
    let payload = nat::split_packet(b).map(|(_, p)| p).unwrap_or(b);
    for v in [(3, 0), (3, 1), (4, 0), (4, 1), (4, 2)] {
        let _ = nat::decode_frame(payload, Version::new(v.0, v.1));
    }
    let _ = nat::decode_server_info(payload);
}
