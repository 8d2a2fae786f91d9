//! `taut bench --plot DIR`: SVG figures of one mode's run, drawn the way
//! `taut report --plot` draws (plotters, SVG backend, text as SVG `<text>`):
//!
//! - `MODE_latency_cdf.svg`: the end-to-end latency distribution of the process set
//!   beside the three baselines of the same run (floor, sockets, busy-poll): the CDF on
//!   a log latency axis, and beside it the tail (the fraction of samples at or above a
//!   latency, log-log), where p99 and p99.9 show;
//! - `MODE_hops_cdf.svg`: the same two panels, one curve per hop of the control path;
//! - `MODE_latency_over_time.svg`: end to end over the run's wall time, the maximum
//!   and the median of each bin (so a stall shows as a spike however many samples
//!   there are), with the tick period as a line.

use anyhow::Context;
use plotters::prelude::*;
use std::path::{Path, PathBuf};

use super::logview::Raw;
use crate::plot::{legend, line, PALETTE};

/// Most points per CDF curve; the top [`TAIL_POINTS`] samples are always drawn.
const CDF_POINTS: usize = 1500;
const TAIL_POINTS: usize = 300;
/// Most bins of the over-time plot, and fewest samples in one.
const TIME_BINS: usize = 600;
const BIN_MIN: usize = 10;
/// Smallest latency drawn on a log axis, µs (a value below counts as this).
const MIN_US: f64 = 0.1;

/// One named distribution, µs.
pub struct Series<'a> {
    /// Legend label.
    pub label: String,
    /// The samples, µs (any order).
    pub us: &'a [f64],
}

/// Writes the three figures of `mode` into `dir` (created if needed): the set's end to
/// end beside `baselines`, its hops, its end to end over time. Returns their paths.
pub fn write(
    dir: &Path,
    mode: &str,
    rate_hz: f64,
    raw: &Raw,
    baselines: &[Series<'_>],
) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let files = [
        dir.join(format!("{mode}_latency_cdf.svg")),
        dir.join(format!("{mode}_hops_cdf.svg")),
        dir.join(format!("{mode}_latency_over_time.svg")),
    ];
    let e2e: Vec<f64> = raw.e2e.iter().map(|(_, us)| *us).collect();
    let mut dists = vec![Series {
        label: "taut, camera -> drive".into(),
        us: &e2e,
    }];
    dists.extend(baselines.iter().map(|b| Series {
        label: b.label.clone(),
        us: b.us,
    }));
    let title = format!("{mode}: end-to-end latency against the baselines of the same run");
    cdf_figure(&files[0], &title, &dists)
        .with_context(|| format!("plotting {}", files[0].display()))?;
    let hops: Vec<Series<'_>> = raw
        .hops
        .iter()
        .map(|(name, us)| Series {
            label: name.clone(),
            us,
        })
        .collect();
    let title = format!("{mode}: latency per hop (output published - input published)");
    cdf_figure(&files[1], &title, &hops)
        .with_context(|| format!("plotting {}", files[1].display()))?;
    over_time(&files[2], mode, rate_hz, &raw.e2e)
        .with_context(|| format!("plotting {}", files[2].display()))?;
    Ok(files.to_vec())
}

/// The sorted samples of `us` (clamped to [`MIN_US`]), finite only.
fn sorted(us: &[f64]) -> Vec<f64> {
    let mut v: Vec<f64> = us
        .iter()
        .filter(|x| x.is_finite())
        .map(|x| x.max(MIN_US))
        .collect();
    v.sort_unstable_by(f64::total_cmp);
    v
}

/// Indices of a sorted series to draw: evenly spread, plus every one of the tail.
fn picks(n: usize) -> impl Iterator<Item = usize> {
    let step = n.div_ceil(CDF_POINTS).max(1);
    let tail = n.saturating_sub(TAIL_POINTS);
    (0..n).filter(move |i| i % step == 0 || *i >= tail || *i + 1 == n)
}

/// (latency, fraction at or below it) of a sorted series.
fn cdf(v: &[f64]) -> Vec<(f64, f64)> {
    let n = v.len() as f64;
    picks(v.len()).map(|i| (v[i], (i + 1) as f64 / n)).collect()
}

/// (latency, fraction at or above it) of a sorted series: from 1 down to 1/n.
fn tail(v: &[f64]) -> Vec<(f64, f64)> {
    let n = v.len() as f64;
    picks(v.len())
        .map(|i| (v[i], (v.len() - i) as f64 / n))
        .collect()
}

/// A log range around `lo ..= hi`, padded to whole decades.
fn decades(lo: f64, hi: f64) -> std::ops::Range<f64> {
    let (lo, hi) = if lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo {
        (lo, hi)
    } else {
        (1.0, 10.0)
    };
    let a = 10f64.powf(lo.log10().floor());
    let b = 10f64.powf(hi.log10().ceil()).max(a * 10.0);
    a..b
}

/// A latency as an axis label: `0.1`, `5`, `20`, `1000`.
fn us_label(x: &f64) -> String {
    if *x >= 1.0 {
        format!("{x:.0}")
    } else {
        format!("{x:.1}")
    }
}

/// A fraction on a log axis: `1`, `0.1`, `0.001`.
fn fraction_label(y: &f64) -> String {
    let digits = (-y.log10()).ceil().clamp(0.0, 9.0) as usize;
    format!("{y:.digits$}")
}

/// The two-panel CDF figure of `dists`.
fn cdf_figure(file: &Path, title: &str, dists: &[Series<'_>]) -> anyhow::Result<()> {
    let root = SVGBackend::new(file, (1400, 560)).into_drawing_area();
    root.fill(&WHITE)?;
    let (head, body) = root.split_vertically(36);
    head.draw(&Text::new(title.to_string(), (16, 10), ("sans-serif", 20)))?;
    let sets: Vec<(String, RGBColor, Vec<f64>)> = dists
        .iter()
        .enumerate()
        .map(|(i, d)| (d.label.clone(), PALETTE[i % PALETTE.len()], sorted(d.us)))
        .filter(|(_, _, v)| !v.is_empty())
        .collect();
    if sets.is_empty() {
        body.draw(&Text::new(
            "no latency in this run".to_string(),
            (40, 40),
            ("sans-serif", 20),
        ))?;
        root.present()?;
        return Ok(());
    }
    let lo = sets.iter().map(|s| s.2[0]).fold(f64::INFINITY, f64::min);
    let hi = sets
        .iter()
        .filter_map(|s| s.2.last().copied())
        .fold(0.0, f64::max);
    let n_max = sets.iter().map(|s| s.2.len()).max().unwrap_or(1) as f64;
    let xr = decades(lo, hi);
    let panels = body.split_evenly((1, 2));
    // Left: the CDF, linear fraction.
    let mut c = ChartBuilder::on(&panels[0])
        .caption("CDF", ("sans-serif", 17))
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(56)
        .build_cartesian_2d(xr.clone().log_scale(), 0.0..1.0)?;
    c.configure_mesh()
        .x_desc("latency (µs, log scale)")
        .y_desc("fraction of samples ≤ latency")
        .x_label_formatter(&us_label)
        .label_style(("sans-serif", 13))
        .draw()?;
    for (label, color, v) in &sets {
        line(&mut c, cdf(v), format!("{label} (n {})", v.len()), *color)?;
    }
    legend(&mut c, SeriesLabelPosition::LowerRight)?;
    // Right: the tail, log fraction.
    let mut c = ChartBuilder::on(&panels[1])
        .caption(
            "tail: fraction at or above (p99 at 0.01, p99.9 at 0.001)",
            ("sans-serif", 17),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(xr.log_scale(), decades(1.0 / n_max, 1.0).log_scale())?;
    c.configure_mesh()
        .x_desc("latency (µs, log scale)")
        .y_desc("fraction of samples ≥ latency (log)")
        .x_label_formatter(&us_label)
        .y_label_formatter(&fraction_label)
        .label_style(("sans-serif", 13))
        .draw()?;
    for (label, color, v) in &sets {
        line(&mut c, tail(v), label.as_str(), *color)?;
    }
    legend(&mut c, SeriesLabelPosition::UpperRight)?;
    root.present()?;
    Ok(())
}

/// End to end over time: per bin of samples, the max and the median.
fn over_time(file: &Path, mode: &str, rate_hz: f64, e2e: &[(f64, f64)]) -> anyhow::Result<()> {
    let root = SVGBackend::new(file, (1400, 520)).into_drawing_area();
    root.fill(&WHITE)?;
    let pts: Vec<(f64, f64)> = e2e
        .iter()
        .filter(|(t, us)| t.is_finite() && us.is_finite())
        .map(|(t, us)| (*t, us.max(MIN_US)))
        .collect();
    if pts.len() < 2 {
        root.draw(&Text::new(
            "no latency in this run".to_string(),
            (40, 40),
            ("sans-serif", 20),
        ))?;
        root.present()?;
        return Ok(());
    }
    let per = pts.len().div_ceil(TIME_BINS).max(BIN_MIN);
    let (mut maxs, mut meds) = (Vec::new(), Vec::new());
    for bin in pts.chunks(per) {
        let mut v: Vec<f64> = bin.iter().map(|p| p.1).collect();
        v.sort_unstable_by(f64::total_cmp);
        let t = bin[bin.len() / 2].0;
        maxs.push((t, v[v.len() - 1]));
        meds.push((t, v[(v.len() - 1) / 2]));
    }
    let period_us = 1e6 / rate_hz;
    let (t0, t1) = (pts[0].0, pts[pts.len() - 1].0);
    let lo = meds.iter().map(|p| p.1).fold(f64::INFINITY, f64::min);
    let hi = maxs.iter().map(|p| p.1).fold(period_us, f64::max);
    let caption =
        format!("{mode}: end-to-end latency over the run (each point: {per} consecutive samples)");
    let mut c = ChartBuilder::on(&root)
        .caption(caption, ("sans-serif", 18))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(t0..t1.max(t0 + 1e-3), decades(lo, hi).log_scale())?;
    c.configure_mesh()
        .x_desc("time since the run's start (s)")
        .y_desc("camera -> drive latency (µs, log scale)")
        .y_label_formatter(&us_label)
        .label_style(("sans-serif", 13))
        .draw()?;
    let lines = [
        ("max of the bin".to_string(), PALETTE[3], maxs),
        ("median of the bin".to_string(), PALETTE[0], meds),
        (
            format!("tick period ({period_us:.0} µs)"),
            BLACK,
            vec![(t0, period_us), (t1, period_us)],
        ),
    ];
    for (label, color, p) in lines {
        line(&mut c, p, label, color)?;
    }
    legend(&mut c, SeriesLabelPosition::UpperRight)?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdf_and_tail_keep_every_tail_sample_and_run_monotone() {
        let v = sorted(&(0..10_000).rev().map(f64::from).collect::<Vec<_>>());
        let c = cdf(&v);
        let t = tail(&v);
        assert!(c.len() <= CDF_POINTS + TAIL_POINTS + 1, "{}", c.len());
        assert_eq!(c.last(), Some(&(9999.0, 1.0)));
        assert_eq!(t.first(), Some(&(MIN_US, 1.0)));
        assert_eq!(t.last(), Some(&(9999.0, 1e-4)));
        assert!(c.windows(2).all(|w| w[0].0 <= w[1].0 && w[0].1 < w[1].1));
        assert!(t.windows(2).all(|w| w[0].1 > w[1].1));
        // The top TAIL_POINTS samples are all drawn, so p99.9 and max show exactly.
        assert_eq!(c.iter().filter(|p| p.0 >= 9700.0).count(), TAIL_POINTS);
    }

    #[test]
    fn log_axes_span_whole_decades_and_label_plainly() {
        assert_eq!(decades(23.0, 4500.0), 10.0..10_000.0);
        assert_eq!(decades(100.0, 100.0), 100.0..1000.0);
        assert_eq!(decades(f64::NAN, 1.0), 1.0..10.0);
        assert_eq!(fraction_label(&0.001), "0.001");
        assert_eq!(fraction_label(&1.0), "1");
        assert_eq!(us_label(&1000.0), "1000");
        assert_eq!(us_label(&0.1), "0.1");
    }
}
