//! The targets of `taut-fuzz` and their corpora.

use super::Target;
use std::path::PathBuf;
use taut::camera::exercise;
use taut::control::{Gains, GAINS_EXP, GAINS_SIM};
use taut::drive::ads::entry::decode_entry;
use taut::drive::ads_server::service::{Answer, State};
use taut::drive::ams::{
    self, cmd as command, frame_len, group, AmsAddr, AmsHeader, AMS_HEADER_LEN, TCP_HEADER_LEN,
};
use taut::drive::symbols::{Role, SymbolMap};
use taut::mcaplog::McapLog;
use taut::msg::{Pose, TensionSetpoint};
use taut::plant::{World, WORLD_LAB, WORLD_PAPER};
use taut::robot::{Robot, LAB_6C3D, LAB_6C3D_PAIRS, LAB_8C6D};
use taut::runlog::RunLog;
use taut::topics;

const VRPN_CORPUS: [&[u8]; 3] = [
    include_bytes!("../../../shared/taut-io/src/camera/corpus/vrpn-tcp-session.bin"),
    include_bytes!("../../../shared/taut-io/src/camera/corpus/vrpn-udp-datagram.bin"),
    include_bytes!("../../../shared/taut-io/src/camera/corpus/vrpn-udp-request.bin"),
];

const NATNET_CORPUS: [&[u8]; 3] = [
    include_bytes!("../../../shared/taut-io/src/camera/corpus/natnet-4.1-frame.bin"),
    include_bytes!("../../../shared/taut-io/src/camera/corpus/natnet-3.0-frame.bin"),
    include_bytes!("../../../shared/taut-io/src/camera/corpus/natnet-serverinfo.bin"),
];

const SYMBOL_MAP: &str = include_str!("../../../launch/twincat/symbols.toml");

/// Numbers and syntax that break TOML readers and their bounds.
const TOML_PIECES: [&str; 18] = [
    "1e300",
    "-1e300",
    "nan",
    "inf",
    "-0",
    "1e-12",
    "\"x\"",
    "[",
    "]",
    ",",
    "=",
    "\n",
    "[1, 2, 3, 4]",
    "[]",
    "{}",
    "#",
    "9223372036854775808",
    "true",
];

/// Every target, in the order the runner reports them.
pub fn all() -> Vec<Target> {
    let toml_pieces: Vec<Vec<u8>> = TOML_PIECES.iter().map(|p| p.as_bytes().to_vec()).collect();
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    vec![
        Target {
            name: "vrpn",
            corpus: VRPN_CORPUS.iter().map(|b| b.to_vec()).collect(),
            pieces: Vec::new(),
            run: Box::new(|b| {
                exercise::vrpn(b);
            }),
        },
        Target {
            name: "natnet",
            corpus: NATNET_CORPUS.iter().map(|b| b.to_vec()).collect(),
            pieces: Vec::new(),
            run: Box::new(exercise::natnet),
        },
        ads_client(),
        ads_server(),
        runlog(),
        Target {
            name: "robot-toml",
            corpus: [LAB_6C3D_PAIRS, LAB_6C3D, LAB_8C6D]
                .map(|s| s.as_bytes().to_vec())
                .to_vec(),
            pieces: toml_pieces.clone(),
            run: Box::new(move |b| {
                let _ = Robot::from_toml("fuzz.toml", &text(b));
            }),
        },
        Target {
            name: "gains-toml",
            corpus: [GAINS_SIM, GAINS_EXP]
                .map(|s| s.as_bytes().to_vec())
                .to_vec(),
            pieces: toml_pieces.clone(),
            run: Box::new(move |b| {
                let _ = Gains::from_toml("fuzz.toml", &text(b));
            }),
        },
        Target {
            name: "world-toml",
            corpus: [WORLD_LAB, WORLD_PAPER]
                .map(|s| s.as_bytes().to_vec())
                .to_vec(),
            pieces: toml_pieces.clone(),
            run: Box::new(move |b| {
                let _ = World::from_toml("fuzz.toml", &text(b));
            }),
        },
        Target {
            name: "symbols-toml",
            corpus: vec![SYMBOL_MAP.as_bytes().to_vec()],
            pieces: toml_pieces,
            run: Box::new(move |b| {
                let _ = SymbolMap::from_toml("fuzz.toml", &text(b));
            }),
        },
    ]
}

const NET_ID: [u8; 6] = [5, 80, 201, 232, 1, 1];
const PORT: u16 = 851;

/// The project's ADS server holding the shipped map for a 6-drive robot.
fn server() -> State {
    let mut s = State::new(NET_ID, PORT);
    if let Ok(map) = SymbolMap::from_toml("symbols.toml", SYMBOL_MAP) {
        for r in Role::ALL {
            if map.uses(r) {
                s.set_var(map.name(r), map.expected(r, 6));
            }
        }
    }
    s
}

/// One request frame, as a client writes it (AMS/TCP header, AMS header, data).
fn request(cmd: u16, data: &[u8], invoke: u32) -> Vec<u8> {
    let h = AmsHeader {
        target: AmsAddr {
            net_id: NET_ID,
            port: PORT,
        },
        source: AmsAddr {
            net_id: [10, 0, 0, 1, 1, 1],
            port: 32905,
        },
        command: cmd,
        state_flags: ams::FLAG_ADS_COMMAND,
        data_len: 0,
        error: 0,
        invoke_id: invoke,
    };
    let mut out = Vec::new();
    h.write_frame(&[data], &mut out);
    out
}

fn words(w: &[u32]) -> Vec<u8> {
    w.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// Requests of every kind taut's client sends: state, device info, a symbol's entry
/// and handle by name, reads and writes by location, a sum-read.
fn requests() -> Vec<Vec<u8>> {
    let name = b"GVL_Taut.setpoint_n\0";
    let by_name = |g: u32, read: u32| {
        let mut d = words(&[g, 0, read, name.len() as u32]);
        d.extend_from_slice(name);
        d
    };
    let sum = {
        let mut d = words(&[group::SUMUP_READ, 2, 2 * 4 + 48 + 4, 24]);
        d.extend(words(&[0x4040, 0, 48, 0x4040, 48, 4]));
        d
    };
    vec![
        request(command::READ_STATE, &[], 1),
        request(command::DEVICE_INFO, &[], 2),
        request(
            command::READ_WRITE,
            &by_name(group::SYM_INFOBYNAMEEX, 1024),
            3,
        ),
        request(command::READ_WRITE, &by_name(group::SYM_HNDBYNAME, 4), 4),
        request(command::READ_WRITE, &by_name(group::SYM_INFOBYNAME, 12), 5),
        request(command::READ, &words(&[0x4040, 0, 48]), 6),
        request(
            command::WRITE,
            &[words(&[0x4040, 0, 8]), vec![0; 8]].concat(),
            7,
        ),
        request(command::READ_WRITE, &sum, 8),
    ]
}

/// The project's ADS server answering arbitrary requests (the sim serves it on a port).
fn ads_server() -> Target {
    Target {
        name: "ads-server",
        corpus: requests(),
        pieces: words(&[group::SUMUP_READ, group::SYM_HNDBYNAME, 0xFFFF_FFFF])
            .chunks(4)
            .map(<[u8]>::to_vec)
            .collect(),
        run: Box::new(|b| {
            let mut s = server();
            if b.len() >= TCP_HEADER_LEN {
                let _ = s.serve(&b[TCP_HEADER_LEN..]);
            }
        }),
    }
}

/// What taut's ADS client decodes of an answer: the AMS/TCP framing, the AMS header and
/// a symbol's entry. The corpus is the project's server's answers to [`requests`].
fn ads_client() -> Target {
    let mut s = server();
    let corpus: Vec<Vec<u8>> = requests()
        .iter()
        .filter_map(|r| match s.serve(&r[TCP_HEADER_LEN..]) {
            Answer::Reply { frame, .. } => Some(frame),
            _ => None,
        })
        .collect();
    Target {
        name: "ads-client",
        corpus,
        pieces: Vec::new(),
        run: Box::new(|b| {
            let Some(head) = b.first_chunk::<TCP_HEADER_LEN>() else {
                let _ = ams::describe_bytes(b);
                return;
            };
            if frame_len(head, 1 << 20).is_err() {
                return;
            }
            let ams = &b[TCP_HEADER_LEN..];
            if AmsHeader::parse(ams).is_some() {
                // A read-write answer: result, length, then (for 0xF009) the entry.
                let data = ams.get(AMS_HEADER_LEN + 8..).unwrap_or_default();
                let _ = decode_entry(data);
            }
        }),
    }
}

/// The run-log reader on a small finished log, the way `taut report` opens a file.
fn runlog() -> Target {
    let dir = std::env::temp_dir().join(format!("taut-fuzz-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let base = small_log(&dir.join("base.mcap"));
    let case = dir.join("case.mcap");
    Target {
        name: "runlog",
        corpus: vec![base],
        pieces: vec![b"MCAP0\r\n".to_vec(), vec![0xff; 8], vec![0; 8]],
        run: Box::new(move |b| {
            if std::fs::write(&case, b).is_ok() {
                if let Ok(log) = RunLog::read(&case) {
                    let _ = log.sample_count();
                }
            }
        }),
    }
}

/// A log of 120 ticks of poses and setpoints in two chunks; empty if it cannot be
/// written (the target then fuzzes arbitrary bytes only).
fn small_log(path: &PathBuf) -> Vec<u8> {
    let write = || -> Result<(), taut::mcaplog::LogError> {
        let mut log = McapLog::create(path, &[("robot", "lab-6c3d-pairs".into())])?;
        let pose = log.channel::<Pose>(topics::POSE.name)?;
        let setpoint = log.channel::<TensionSetpoint>(topics::TENSION.name)?;
        for k in 0..120u64 {
            let mut p = Pose::default();
            p.header.tick = k;
            p.header.seq = k;
            p.position_m = [0.0, 0.0, 0.45 + k as f64 * 1e-5];
            let mut s = TensionSetpoint::default();
            s.header = p.header;
            log.write(pose, &p, k)?;
            log.write(setpoint, &s, k)?;
            if k == 60 {
                log.flush()?;
            }
        }
        log.finish().map(|_| ())
    };
    match write() {
        Ok(()) => std::fs::read(path).unwrap_or_default(),
        Err(_) => Vec::new(),
    }
}
