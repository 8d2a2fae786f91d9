//! Helpers shared by the benchmarks in `benches/`: latency summaries and the paper's
//! reference inputs. Benchmarks print figures; they never fail on a time.

use nalgebra::Vector3;

/// Latency figures of one series, µs.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    /// Median, µs.
    pub p50: f64,
    /// 99th percentile (nearest rank), µs.
    pub p99: f64,
    /// Largest sample, µs.
    pub max: f64,
    /// Mean, µs.
    pub mean: f64,
    /// Number of samples.
    pub count: usize,
}

/// Nearest-rank percentile `q` (0..=1) of sorted samples; 0 for an empty slice.
pub fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let rank = (q * sorted.len() as f64).ceil() as usize;
    sorted[rank.clamp(1, sorted.len()) - 1]
}

/// Sorts `samples` and summarises them.
pub fn summarize(samples: &mut [f64]) -> Summary {
    samples.sort_by(f64::total_cmp);
    let count = samples.len();
    let mean = if count == 0 {
        0.0
    } else {
        samples.iter().sum::<f64>() / count as f64
    };
    Summary {
        p50: percentile(samples, 0.5),
        p99: percentile(samples, 0.99),
        max: samples.last().copied().unwrap_or(0.0),
        mean,
        count,
    }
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
    fn percentiles_use_nearest_rank() {
        let mut v: Vec<f64> = (1..=100).rev().map(f64::from).collect();
        let s = summarize(&mut v);
        assert_eq!((s.p50, s.p99, s.max, s.count), (50.0, 99.0, 100.0, 100));
        assert!((s.mean - 50.5).abs() < 1e-12);
        assert_eq!(percentile(&[], 0.5), 0.0);
        assert_eq!(percentile(&[3.0], 0.99), 3.0);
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
