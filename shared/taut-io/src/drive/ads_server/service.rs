//! The fake ADS server's services, as pure functions over its state: one AMS request
//! in, one answer out. No sockets and no clock here; `mod.rs` carries the frames.
//!
//! Services: device info, read state, write control, read, write, read-write; by
//! index group: symbol value by handle (0xF005), get handle by name (0xF003), release
//! handle (0xF006), symbol info by name (0xF007, 0xF009), variables by location
//! (0x4040 + offset), and the sum-up services read (0xF080, 0xF083, 0xF084), write
//! (0xF081) and read-write (0xF082).

use super::super::ams::{self, group, AdsState, AmsHeader};
use super::super::plc_type::PlcType;
use std::collections::HashMap;
use std::time::Duration;

pub use super::super::ams::AMS_HEADER_LEN;

// ADS error codes the fake server answers with.
/// Target port not found (the AMS port is not served).
pub const ERR_PORT_NOT_FOUND: u32 = 0x006;
/// Target machine not found (wrong AMS Net ID, a missing route).
pub const ERR_MACHINE_NOT_FOUND: u32 = 0x007;
/// Service not supported.
pub const ERR_SERVICE: u32 = 0x701;
/// Invalid index group.
pub const ERR_GROUP: u32 = 0x702;
/// Invalid index offset.
pub const ERR_OFFSET: u32 = 0x703;
/// Parameter size not correct.
pub const ERR_SIZE: u32 = 0x705;
/// Invalid parameter value(s).
pub const ERR_PARAM: u32 = 0x706;
/// Symbol not found.
pub const ERR_SYMBOL: u32 = 0x710;

/// Index group of the variables' memory area (their location in symbol info).
pub const VAR_GROUP: u32 = 0x4040;

use ams::cmd::{
    DEVICE_INFO as CMD_DEVINFO, READ as CMD_READ, READ_STATE as CMD_READ_STATE,
    READ_WRITE as CMD_READ_WRITE, WRITE as CMD_WRITE, WRITE_CONTROL as CMD_WRITE_CONTROL,
};

/// One PLC variable of the table.
#[derive(Debug, Clone)]
pub struct Var {
    pub name: String,
    pub ty: PlcType,
    pub offset: u32,
    pub data: Vec<u8>,
    /// Writes of this variable so far (any service).
    pub writes: u64,
}

/// A fault the next requests meet.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Fault {
    /// Close every open connection now, without answering what is pending (one shot;
    /// the next connection is served).
    DropConnection,
    /// Answer the next `count` requests `by` late.
    Delay { by: Duration, count: u32 },
    /// Answer the next `count` requests with ADS error `code`: the whole request, or,
    /// with `symbol`, only the sub-requests (and plain requests) that touch it.
    AdsError {
        code: u32,
        count: u32,
        symbol: Option<String>,
    },
    /// Close every connection right after it is accepted, as a TwinCAT router does for
    /// a host without a route (until cleared).
    RefuseRoute,
    /// Never answer a lookup by name (symbol info, handle) of a name the server does not
    /// hold, and nothing more on that connection: what pyads' test server (3.6.0) does,
    /// whose connection thread dies on the unknown name (until cleared).
    MuteOnUnknownName,
}

/// Counters of what clients did.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ServerStats {
    pub connections: u64,
    pub requests: u64,
    /// Writes of PLC variables (by handle or location, plain or inside a sum-write).
    pub var_writes: u64,
    /// ADS Write commands of any kind (variables, handle releases).
    pub write_commands: u64,
    pub sum_reads: u64,
    pub sum_writes: u64,
    pub handles_acquired: u64,
    pub handles_released: u64,
}

/// What the server must do with a request.
#[derive(Debug, PartialEq, Eq)]
pub enum Answer {
    /// Send this frame, after `delay`.
    Reply { frame: Vec<u8>, delay: Duration },
    /// Close the connection without answering.
    Drop,
    /// Answer nothing on this connection any more (it stays open).
    Mute,
}

/// The server's whole state.
#[derive(Debug)]
pub struct State {
    pub vars: Vec<Var>,
    pub handles: HashMap<u32, usize>,
    pub next_handle: u32,
    pub ads_state: u16,
    pub net_id: [u8; 6],
    pub ams_port: u16,
    pub faults: Vec<Fault>,
    pub stats: ServerStats,
    /// Total variable writes, the sequence number waiters watch.
    pub write_seq: u64,
}

use ams::{push_u32, u16_at, u32_at};

impl State {
    pub fn new(net_id: [u8; 6], ams_port: u16) -> Self {
        Self {
            vars: Vec::new(),
            handles: HashMap::new(),
            next_handle: 0x3700_0001,
            ads_state: AdsState::Run as u16,
            net_id,
            ams_port,
            faults: Vec::new(),
            stats: ServerStats::default(),
            write_seq: 0,
        }
    }

    /// Adds (or retypes) a variable; its value becomes all zeros.
    pub fn set_var(&mut self, name: &str, ty: PlcType) {
        let data = vec![0; ty.size()];
        if let Some(v) = self.var_mut(name) {
            v.ty = ty;
            v.data = data;
            return;
        }
        let offset = self
            .vars
            .last()
            .map_or(0, |v| v.offset + v.data.len().next_multiple_of(8) as u32);
        self.vars.push(Var {
            name: name.to_string(),
            ty,
            offset,
            data,
            writes: 0,
        });
    }

    fn index_of(&self, name: &str) -> Option<usize> {
        let name = name.trim_end_matches('\0');
        self.vars
            .iter()
            .position(|v| v.name.eq_ignore_ascii_case(name))
    }

    pub fn var(&self, name: &str) -> Option<&Var> {
        self.index_of(name).map(|i| &self.vars[i])
    }

    pub fn var_mut(&mut self, name: &str) -> Option<&mut Var> {
        self.index_of(name).map(|i| &mut self.vars[i])
    }

    /// Whether an injected per-symbol error applies to variable `i`; counts it down.
    fn symbol_error(&mut self, i: usize) -> Option<u32> {
        let name = self.vars[i].name.clone();
        let pos = self.faults.iter().position(|f| {
            matches!(f, Fault::AdsError { symbol: Some(s), .. } if s.eq_ignore_ascii_case(&name))
        })?;
        let Fault::AdsError { code, count, .. } = &mut self.faults[pos] else {
            return None;
        };
        let code = *code;
        *count = count.saturating_sub(1);
        if *count == 0 {
            self.faults.remove(pos);
        }
        Some(code)
    }

    /// The variable at (group, offset), for reads and writes.
    fn locate(&self, group: u32, offset: u32) -> Result<usize, u32> {
        match group {
            group::SYM_VALBYHND => self.handles.get(&offset).copied().ok_or(ERR_SYMBOL),
            VAR_GROUP => self
                .vars
                .iter()
                .position(|v| v.offset == offset)
                .ok_or(ERR_OFFSET),
            _ => Err(ERR_GROUP),
        }
    }

    fn read_at(&mut self, group: u32, offset: u32, len: usize) -> Result<Vec<u8>, u32> {
        let i = self.locate(group, offset)?;
        if let Some(code) = self.symbol_error(i) {
            return Err(code);
        }
        let v = &self.vars[i];
        if len != v.data.len() {
            return Err(ERR_SIZE);
        }
        Ok(v.data.clone())
    }

    fn write_at(&mut self, group: u32, offset: u32, data: &[u8]) -> Result<(), u32> {
        if group == group::SYM_RELEASEHND {
            let h = u32_at(data, 0)
                .filter(|_| data.len() == 4)
                .ok_or(ERR_SIZE)?;
            self.handles.remove(&h).ok_or(ERR_SYMBOL)?;
            self.stats.handles_released += 1;
            return Ok(());
        }
        let i = self.locate(group, offset)?;
        if let Some(code) = self.symbol_error(i) {
            return Err(code);
        }
        let v = &mut self.vars[i];
        if data.len() != v.data.len() {
            return Err(ERR_SIZE);
        }
        v.data.copy_from_slice(data);
        v.writes += 1;
        self.stats.var_writes += 1;
        self.write_seq += 1;
        Ok(())
    }

    fn read_write_at(&mut self, group: u32, rlen: usize, wdata: &[u8]) -> Result<Vec<u8>, u32> {
        let name = std::str::from_utf8(wdata).map_err(|_| ERR_PARAM)?;
        let i = match group {
            group::SYM_HNDBYNAME | group::SYM_INFOBYNAME | group::SYM_INFOBYNAMEEX => {
                self.index_of(name).ok_or(ERR_SYMBOL)?
            }
            _ => return Err(ERR_GROUP),
        };
        let v = &self.vars[i];
        let out = match group {
            group::SYM_HNDBYNAME => {
                let h = self.next_handle;
                self.next_handle = self.next_handle.wrapping_add(1);
                self.handles.insert(h, i);
                self.stats.handles_acquired += 1;
                h.to_le_bytes().to_vec()
            }
            group::SYM_INFOBYNAME => {
                let mut o = Vec::with_capacity(12);
                for x in [VAR_GROUP, v.offset, v.data.len() as u32] {
                    push_u32(&mut o, x);
                }
                o
            }
            _ => symbol_entry(v),
        };
        if rlen < out.len() {
            return Err(ERR_SIZE);
        }
        Ok(out)
    }

    /// Serves one request frame (AMS header + data, without the AMS/TCP header).
    pub fn serve(&mut self, ams: &[u8]) -> Answer {
        self.stats.requests += 1;
        let Some(h) =
            AmsHeader::parse(ams).filter(|h| h.data_len as usize == ams.len() - AMS_HEADER_LEN)
        else {
            return Answer::Drop;
        };
        let data = &ams[AMS_HEADER_LEN..];
        if self.faults.contains(&Fault::MuteOnUnknownName) && self.unknown_name(h.command, data) {
            return Answer::Mute;
        }
        let delay = self.take_delay();
        let (error, payload) = if h.target.net_id != self.net_id {
            (ERR_MACHINE_NOT_FOUND, Vec::new())
        } else if h.target.port != self.ams_port {
            (ERR_PORT_NOT_FOUND, Vec::new())
        } else if let Some(code) = self.take_request_error() {
            (0, code.to_le_bytes().to_vec())
        } else {
            (0, self.command(h.command, data))
        };
        let answer = AmsHeader {
            target: h.source,
            source: h.target,
            state_flags: ams::FLAG_ADS_COMMAND | ams::FLAG_RESPONSE,
            error,
            ..h
        };
        let mut frame = Vec::with_capacity(6 + AMS_HEADER_LEN + payload.len());
        answer.write_frame(&[&payload], &mut frame);
        Answer::Reply { frame, delay }
    }

    /// Whether `data` of command `command` looks up a name the server does not hold.
    fn unknown_name(&self, command: u16, data: &[u8]) -> bool {
        let by_name = matches!(
            u32_at(data, 0),
            Some(group::SYM_HNDBYNAME | group::SYM_INFOBYNAME | group::SYM_INFOBYNAMEEX)
        );
        let name = data.get(16..).map(String::from_utf8_lossy);
        command == CMD_READ_WRITE && by_name && name.is_some_and(|n| self.index_of(&n).is_none())
    }

    fn take_delay(&mut self) -> Duration {
        let Some(p) = self
            .faults
            .iter()
            .position(|f| matches!(f, Fault::Delay { .. }))
        else {
            return Duration::ZERO;
        };
        let Fault::Delay { by, count } = &mut self.faults[p] else {
            return Duration::ZERO;
        };
        let by = *by;
        *count = count.saturating_sub(1);
        if *count == 0 {
            self.faults.remove(p);
        }
        by
    }

    fn take_request_error(&mut self) -> Option<u32> {
        let p = self
            .faults
            .iter()
            .position(|f| matches!(f, Fault::AdsError { symbol: None, .. }))?;
        let Fault::AdsError { code, count, .. } = &mut self.faults[p] else {
            return None;
        };
        let code = *code;
        *count = count.saturating_sub(1);
        if *count == 0 {
            self.faults.remove(p);
        }
        Some(code)
    }

    /// The payload of the answer to one ADS command (starting with its result code).
    fn command(&mut self, cmd: u16, d: &[u8]) -> Vec<u8> {
        let fail = |code: u32| code.to_le_bytes().to_vec();
        match cmd {
            CMD_DEVINFO => {
                let mut o = fail(0);
                o.extend_from_slice(&[3, 1]);
                o.extend_from_slice(&4024u16.to_le_bytes());
                let mut name = [0u8; 16];
                name[..13].copy_from_slice(b"taut fake PLC");
                o.extend_from_slice(&name);
                o
            }
            CMD_READ_STATE => {
                let mut o = fail(0);
                o.extend_from_slice(&self.ads_state.to_le_bytes());
                o.extend_from_slice(&0u16.to_le_bytes());
                o
            }
            CMD_WRITE_CONTROL => match u16_at(d, 0) {
                Some(s) => {
                    self.ads_state = s;
                    fail(0)
                }
                None => fail(ERR_SIZE),
            },
            CMD_READ => {
                let (Some(g), Some(o), Some(n)) = (u32_at(d, 0), u32_at(d, 4), u32_at(d, 8)) else {
                    return fail(ERR_SIZE);
                };
                match self.read_at(g, o, n as usize) {
                    Ok(v) => with_length(0, &v),
                    Err(e) => fail(e),
                }
            }
            CMD_WRITE => {
                self.stats.write_commands += 1;
                let (Some(g), Some(o), Some(n)) = (u32_at(d, 0), u32_at(d, 4), u32_at(d, 8)) else {
                    return fail(ERR_SIZE);
                };
                match d.get(12..).filter(|w| w.len() == n as usize) {
                    Some(w) => fail(self.write_at(g, o, w).err().unwrap_or(0)),
                    None => fail(ERR_SIZE),
                }
            }
            CMD_READ_WRITE => {
                let (Some(g), Some(o), Some(r), Some(w)) =
                    (u32_at(d, 0), u32_at(d, 4), u32_at(d, 8), u32_at(d, 12))
                else {
                    return fail(ERR_SIZE);
                };
                let Some(wdata) = d.get(16..).filter(|x| x.len() == w as usize) else {
                    return fail(ERR_SIZE);
                };
                let res = match g {
                    group::SUMUP_READ | group::SUMUP_READEX | group::SUMUP_READEX2 => {
                        self.sum_read(g, o, r as usize, wdata)
                    }
                    group::SUMUP_WRITE => self.sum_write(o, wdata),
                    group::SUMUP_READWRITE => self.sum_read_write(o, wdata),
                    _ => self.read_write_at(g, r as usize, wdata),
                };
                match res {
                    Ok(v) if v.len() <= r as usize => with_length(0, &v),
                    Ok(_) => fail(ERR_SIZE),
                    Err(e) => fail(e),
                }
            }
            _ => fail(ERR_SERVICE),
        }
    }

    /// A sum-read of `n` sub-reads whose answer may hold at most `most` bytes: a
    /// sub-read's length is padded into the answer only while it fits, so a request
    /// naming 4 GB lengths is refused, never allocated.
    fn sum_read(&mut self, group: u32, n: u32, most: usize, w: &[u8]) -> Result<Vec<u8>, u32> {
        self.stats.sum_reads += 1;
        let n = n as usize;
        if w.len() != n * 12 {
            return Err(ERR_SIZE);
        }
        let mut heads = Vec::with_capacity(n * 8);
        let mut body = Vec::new();
        for k in 0..n {
            let at = k * 12;
            let (g, o, len) = (
                u32_at(w, at).unwrap_or(0),
                u32_at(w, at + 4).unwrap_or(0),
                u32_at(w, at + 8).unwrap_or(0) as usize,
            );
            let (code, data) = match self.read_at(g, o, len) {
                Ok(d) => (0, d),
                Err(e) => (e, Vec::new()),
            };
            push_u32(&mut heads, code);
            if group != group::SUMUP_READ {
                push_u32(&mut heads, data.len() as u32);
            }
            let pad = if group == group::SUMUP_READEX2 {
                data.len()
            } else {
                len
            };
            let start = body.len();
            if heads.len() + start + pad.max(data.len()) > most {
                return Err(ERR_SIZE);
            }
            body.extend_from_slice(&data);
            body.resize(start + pad, 0);
        }
        heads.extend_from_slice(&body);
        Ok(heads)
    }

    fn sum_write(&mut self, n: u32, w: &[u8]) -> Result<Vec<u8>, u32> {
        self.stats.sum_writes += 1;
        let n = n as usize;
        let heads = w.get(..n * 12).ok_or(ERR_SIZE)?;
        let total: usize = (0..n)
            .map(|k| u32_at(heads, k * 12 + 8).unwrap_or(0) as usize)
            .sum();
        if w.len() != n * 12 + total {
            return Err(ERR_SIZE);
        }
        let mut at = n * 12;
        let mut out = Vec::with_capacity(n * 4);
        for k in 0..n {
            let (g, o, len) = (
                u32_at(heads, k * 12).unwrap_or(0),
                u32_at(heads, k * 12 + 4).unwrap_or(0),
                u32_at(heads, k * 12 + 8).unwrap_or(0) as usize,
            );
            let code = self.write_at(g, o, &w[at..at + len]).err().unwrap_or(0);
            at += len;
            push_u32(&mut out, code);
        }
        Ok(out)
    }

    fn sum_read_write(&mut self, n: u32, w: &[u8]) -> Result<Vec<u8>, u32> {
        let n = n as usize;
        let heads = w.get(..n * 16).ok_or(ERR_SIZE)?;
        let field = |k: usize, f: usize| u32_at(heads, k * 16 + f * 4).unwrap_or(0);
        let total: usize = (0..n).map(|k| field(k, 3) as usize).sum();
        if w.len() != n * 16 + total {
            return Err(ERR_SIZE);
        }
        let mut at = n * 16;
        let mut out = Vec::new();
        let mut body = Vec::new();
        for k in 0..n {
            let (g, o, rlen, wlen) = (
                field(k, 0),
                field(k, 1),
                field(k, 2) as usize,
                field(k, 3) as usize,
            );
            let wdata = &w[at..at + wlen];
            at += wlen;
            let res = match (rlen, wlen) {
                (0, _) => self.write_at(g, o, wdata).map(|()| Vec::new()),
                (_, 0) if g != group::SYM_HNDBYNAME => self.read_at(g, o, rlen),
                _ => self.read_write_at(g, rlen, wdata),
            };
            let (code, data) = match res {
                Ok(d) => (0, d),
                Err(e) => (e, Vec::new()),
            };
            push_u32(&mut out, code);
            push_u32(&mut out, data.len() as u32);
            body.extend_from_slice(&data);
        }
        out.extend_from_slice(&body);
        Ok(out)
    }
}

/// `result, length, data` of a read or read-write answer.
fn with_length(result: u32, data: &[u8]) -> Vec<u8> {
    let mut o = Vec::with_capacity(8 + data.len());
    push_u32(&mut o, result);
    push_u32(&mut o, data.len() as u32);
    o.extend_from_slice(data);
    o
}

/// A symbol entry as `GET_SYMINFO_BYNAME_EX` returns it (the layout of the symbol
/// upload): entry length, group, offset, size, data type, flags, name, type, comment.
fn symbol_entry(v: &Var) -> Vec<u8> {
    let ty = v.ty.name();
    let comment = "taut fake PLC variable";
    let mut o = Vec::new();
    push_u32(&mut o, 0); // entry length, filled below
    for x in [
        VAR_GROUP,
        v.offset,
        v.data.len() as u32,
        v.ty.elem().ads_type_id(),
    ] {
        push_u32(&mut o, x);
    }
    o.extend_from_slice(&0u16.to_le_bytes()); // flags
    o.extend_from_slice(&0u16.to_le_bytes()); // legacy array dimension
    for s in [v.name.as_str(), ty.as_str(), comment] {
        o.extend_from_slice(&(s.len() as u16).to_le_bytes());
    }
    for s in [v.name.as_str(), ty.as_str(), comment] {
        o.extend_from_slice(s.as_bytes());
        o.push(0);
    }
    let len = o.len() as u32;
    o[..4].copy_from_slice(&len.to_le_bytes());
    o
}
