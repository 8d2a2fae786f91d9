//! One fuzz runner over every decoder of outside input (`taut-fuzz`): the camera
//! protocols (VRPN, NatNet), ADS (the AMS/TCP framing, the symbol entries taut decodes,
//! the project's ADS server answering requests), the run log (MCAP, read the way `taut
//! report` reads it) and the TOML files a lab writes (robot, gains, world, symbol map).
//!
//! Each target has a corpus of real inputs (captured bytes, frames built the way the
//! peers build them, the shipped files); a case is a corpus entry with a few seeded
//! mutations (bit flips, interesting numbers, insertions, cuts, splices of another
//! entry), or, one case in ten, arbitrary bytes. A decoder must answer every case
//! without panicking; the runner catches a panic, keeps the input and carries on, and
//! reports per target: cases, cases per second, panics and the slowest case. Runs are
//! reproducible from `--seed`.
//!
//! CI runs a smoke count (`bench/tests/fuzz.rs`); at scale, out of CI:
//!
//! ```text
//! cargo run --release -p taut-bench --bin taut-fuzz -- --cases 1000000
//! ```

mod targets;

pub use targets::all as targets;

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::time::{Duration, Instant};

/// A small, fast, seeded generator (xorshift64*): the same seed gives the same cases.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator from `seed` (0 is mapped to a fixed non-zero state).
    pub fn new(seed: u64) -> Self {
        Self(seed.max(1).wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1)
    }
    /// The next 64 random bits.
    pub fn next(&mut self) -> u64 {
        let mut x = self.0;
        x ^= x >> 12;
        x ^= x << 25;
        x ^= x >> 27;
        self.0 = x;
        x.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// A number in `0..n` (0 when `n` is 0).
    pub fn below(&mut self, n: usize) -> usize {
        if n == 0 {
            0
        } else {
            (self.next() % n as u64) as usize
        }
    }
}

/// One decoder under test.
pub struct Target {
    /// Its name on the command line and in the report.
    pub name: &'static str,
    /// Real inputs the mutations start from (never empty).
    pub corpus: Vec<Vec<u8>>,
    /// Pieces a mutation may put in (numbers and syntax of the format).
    pub pieces: Vec<Vec<u8>>,
    /// Runs the decoder on one input; it must return, whatever the input.
    pub run: Box<dyn Fn(&[u8])>,
}

/// 32-bit values that find length and offset mistakes.
const INTERESTING: [u32; 10] = [
    0,
    1,
    0x7f,
    0x80,
    0xff,
    0xffff,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_fffe,
    0xffff_ffff,
];

/// A corpus entry with 1–8 seeded edits, or (one case in ten) arbitrary bytes.
pub fn mutate(t: &Target, rng: &mut Rng) -> Vec<u8> {
    if rng.below(10) == 0 {
        let n = rng.below(700);
        return (0..n).map(|_| rng.next() as u8).collect();
    }
    let mut b = t.corpus[rng.below(t.corpus.len())].clone();
    for _ in 0..1 + rng.below(8) {
        let at = rng.below(b.len() + 1);
        match rng.below(9) {
            0 if at < b.len() => b[at] ^= 1 << rng.below(8),
            1 if at < b.len() => b[at] = rng.next() as u8,
            2 => {
                let v = INTERESTING[rng.below(INTERESTING.len())].to_le_bytes();
                let end = (at + 4).min(b.len());
                b.splice(at..end, v);
            }
            3 => {
                let n = 1 + rng.below(32);
                let ins: Vec<u8> = (0..n).map(|_| rng.next() as u8).collect();
                b.splice(at..at, ins);
            }
            4 => {
                let end = (at + 1 + rng.below(64)).min(b.len());
                b.drain(at..end);
            }
            5 => b.truncate(at),
            6 => {
                let other = &t.corpus[rng.below(t.corpus.len())];
                let from = rng.below(other.len() + 1);
                let end = (from + rng.below(128)).min(other.len());
                b.splice(at..at, other[from..end].iter().copied());
            }
            7 if !t.pieces.is_empty() => {
                let p = t.pieces[rng.below(t.pieces.len())].clone();
                let end = (at + rng.below(12)).min(b.len());
                b.splice(at..end, p);
            }
            _ => {
                let end = (at + 1 + rng.below(16)).min(b.len());
                let dup: Vec<u8> = b[at..end].to_vec();
                b.splice(at..at, dup);
            }
        }
    }
    b
}

/// What one target's run found.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub target: &'static str,
    pub cases: u64,
    pub seconds: f64,
    /// Inputs that made the decoder panic (at most [`KEEP`] kept), with the message.
    pub panics: Vec<(Vec<u8>, String)>,
    pub panic_count: u64,
    /// The slowest case, and its input.
    pub slowest: Duration,
    pub slowest_input: Vec<u8>,
}

impl Outcome {
    /// Cases per second of wall time.
    pub fn per_s(&self) -> f64 {
        self.cases as f64 / self.seconds.max(1e-9)
    }
}

/// Most failing inputs kept per target.
pub const KEEP: usize = 8;

/// Runs `cases` cases of `t` from `seed`.
pub fn run(t: &Target, cases: u64, seed: u64) -> Outcome {
    let mut rng = Rng::new(seed ^ fnv(t.name));
    let mut out = Outcome {
        target: t.name,
        cases: 0,
        seconds: 0.0,
        panics: Vec::new(),
        panic_count: 0,
        slowest: Duration::ZERO,
        slowest_input: Vec::new(),
    };
    let start = Instant::now();
    for _ in 0..cases {
        let input = mutate(t, &mut rng);
        let t0 = Instant::now();
        let r = catch_unwind(AssertUnwindSafe(|| (t.run)(&input)));
        let took = t0.elapsed();
        if took > out.slowest {
            out.slowest = took;
            out.slowest_input.clone_from(&input);
        }
        out.cases += 1;
        if let Err(e) = r {
            out.panic_count += 1;
            if out.panics.len() < KEEP {
                let msg = e
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| e.downcast_ref::<&str>().map(|s| s.to_string()))
                    .unwrap_or_else(|| "a panic without a message".into());
                out.panics.push((input, msg));
            }
        }
    }
    out.seconds = start.elapsed().as_secs_f64();
    out
}

/// A stable hash of a name, so each target draws its own cases from one seed.
fn fnv(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ u64::from(b)).wrapping_mul(0x100_0000_01b3)
    })
}
