//! Helpers shared by the benchmarks in `benches/`: series figures and the paper's
//! reference inputs. Benchmarks print figures; they never fail on a time.

use nalgebra::Vector3;
use std::path::PathBuf;

/// What a process-set benchmark needs: the `taut` binary, a scratch directory and how
/// long each run lasts.
#[derive(Debug, Clone)]
pub struct ProcessBench {
    /// The release `taut` binary (built if missing).
    pub bin: PathBuf,
    /// A fresh scratch directory for this benchmark's logs.
    pub dir: PathBuf,
    /// Seconds per run: `TAUT_BENCH_SECONDS`, default 10.
    pub seconds: f64,
}

impl ProcessBench {
    /// Sets up benchmark `name`; `None` (said on stderr) when `taut` cannot be built.
    pub fn setup(name: &str) -> Option<Self> {
        let seconds = std::env::var("TAUT_BENCH_SECONDS")
            .ok()
            .and_then(|s| s.parse::<f64>().ok())
            .unwrap_or(10.0);
        let bin = match taut_tests::ensure_built() {
            Ok(b) => b,
            Err(e) => {
                eprintln!("{name} bench: {e}");
                return None;
            }
        };
        let dir = std::env::temp_dir().join(format!("taut-{name}-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        Some(Self { bin, dir, seconds })
    }
}

/// One table row: the series' name in `width` columns, then min-to-max figures, µs.
pub fn print_row(name: &str, width: usize, f: &Figures) {
    let p = &f.p;
    println!(
        "  {name:<width$} {:>8.1} {:>8.1} {:>8.1} {:>8.1} {:>9.1} {:>8}",
        p.p50, p.p90, p.p99, p.p999, p.max, p.n
    );
}

/// Figures of one series, µs: its percentiles from taut's one percentile implementation
/// ([`taut::stats`], an HDR histogram: within 0.1 % of the exact values), and its mean.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Figures {
    /// The percentiles (all 0 for an empty series).
    pub p: taut::stats::Percentiles,
    /// Mean, µs (0 for an empty series).
    pub mean: f64,
}

/// The figures of `samples_us`.
pub fn figures(samples_us: &[f64]) -> Figures {
    let p = taut::stats::percentiles_us(samples_us).unwrap_or(taut::stats::Percentiles {
        n: 0,
        min: 0.0,
        p50: 0.0,
        p90: 0.0,
        p99: 0.0,
        p999: 0.0,
        max: 0.0,
    });
    let mean = match samples_us.len() {
        0 => 0.0,
        n => samples_us.iter().sum::<f64>() / n as f64,
    };
    Figures { p, mean }
}

/// The paper's simulated spiral (eq. 32, in mm and s, relative to home): position offset in m
/// and acceleration in m/s² at time `t` (s). x = 10t cos πt, y = 10t sin πt, z = 20t.
pub fn spiral_sim(t: f64) -> (Vector3<f64>, Vector3<f64>) {
    let pi = std::f64::consts::PI;
    let (s, c) = (pi * t).sin_cos();
    let pos = Vector3::new(10.0 * t * c, 10.0 * t * s, 20.0 * t) * 1e-3;
    // d²/dt² [t cos πt] = −2π sin πt − π² t cos πt; d²/dt² [t sin πt] = 2π cos πt − π² t sin πt.
    let acc = Vector3::new(
        10.0 * (-2.0 * pi * s - pi * pi * t * c),
        10.0 * (2.0 * pi * c - pi * pi * t * s),
        0.0,
    ) * 1e-3;
    (pos, acc)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn figures_come_from_taut_stats_and_the_mean_is_exact() {
        let v: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        let f = figures(&v);
        assert_eq!(Some(f.p), taut::stats::percentiles_us(&v));
        assert!((f.p.p50 - 50.0).abs() <= 0.05 && (f.p.max - 100.0).abs() <= 0.1);
        assert!((f.mean - 50.5).abs() < 1e-12);
        assert_eq!((figures(&[]).p.n, figures(&[]).mean), (0, 0.0));
    }

    #[test]
    fn spiral_acceleration_is_the_second_derivative_of_position() {
        let h = 1e-4;
        for t in [0.3, 2.7, 9.1] {
            let (p0, a) = spiral_sim(t);
            let (pp, _) = spiral_sim(t + h);
            let (pm, _) = spiral_sim(t - h);
            let fd = (pp - 2.0 * p0 + pm) / (h * h);
            assert!((fd - a).norm() < 1e-5, "t = {t}: {fd} vs {a}");
        }
    }
}

pub mod fuzz;
