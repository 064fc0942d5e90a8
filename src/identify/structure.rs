//! Is what remains of a residual still structured beyond the sensors' noise, and what does it
//! follow? The test behind "something the vocabulary cannot name is missing".
//!
//! Input: held-out residuals of every measured channel, each normalised by its sensor's noise
//! scale (so 1 is the noise floor), and the measured states at the same instants (stroke,
//! stroke rate, cylinder pressure, time) — what a rig log holds, independent of the model.
//!
//! The test, argued:
//! - *Structure* means the residual is, in part, a function of the rig's state: where on the
//!   stroke, which direction and speed, which pressure, when in the run. Each such hypothesis is
//!   a **feature group**: a partition of the samples into cells (stroke bins, signed-speed bins,
//!   stroke × direction, pressure bins, time bins), whose cell means are the group's prediction.
//! - A prediction fitted and scored on the same samples always "explains" something (noise in
//!   each cell's mean). So it is **cross-fitted over blocks**: the held-out part is cut into
//!   contiguous blocks (5 s, longer than the residual's correlation time, as the candidates'
//!   Diebold–Mariano test uses), cell means are fitted on the odd blocks and scored on the even
//!   ones, and the other way round. A residual that is noise — white or coloured — predicts
//!   nothing across blocks, so the out-of-fold gain is ≤ 0 in expectation.
//! - Per block b, the gain d_b = mean(r²) − mean((r − r̂)²); the statistic is the one-sided
//!   t = mean(d)/(sd(d)/√B), significant above [`T_CRIT`] (3, as for the vocabulary's
//!   candidates; with ≈ 30 channel × group tests the family-wise false-alarm rate stays ≈ 4 %),
//!   and only when the gain is also large against the noise: the explained mean square is at
//!   least [`MIN_GAIN`] (a structured component of RMS ≥ 0.5 × the noise floor). Both are needed:
//!   significance alone flags tiny effects on long logs, size alone flags chance on short ones.
//! - Cell means are shrunk towards zero by n/(n + [`SHRINK_N`]): sparse cells predict little.

pub use crate::identify::significance::{BLOCK_S, T_CRIT};
use std::fmt::Write as _;

/// Minimum out-of-fold explained mean square, in units of the noise floor squared.
pub const MIN_GAIN: f64 = 0.25;
/// Shrinkage of cell means: a cell of n samples predicts n/(n + SHRINK_N) of its mean.
pub const SHRINK_N: f64 = 20.0;
/// Bins per state variable.
pub const BINS: usize = 8;
/// Time bins per experiment (a drift through the run).
pub const TIME_BINS: usize = 6;

/// The held-out part of one experiment.
#[derive(Debug, Clone)]
pub struct Segment {
    /// Time, s.
    pub t: Vec<f64>,
    /// Measured stroke, m.
    pub stroke: Vec<f64>,
    /// Stroke rate from the measured stroke, m/s (extending +).
    pub stroke_rate: Vec<f64>,
    /// Measured cylinder pressure (PT002), Pa.
    pub pressure: Vec<f64>,
    /// Residual of each channel (measured − model) over its noise scale; NaN where not measured.
    pub residual: Vec<Vec<f64>>,
}

/// A hypothesis of what the residual follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Group {
    /// Where on the stroke.
    Stroke,
    /// Stroke rate, signed: speed and direction.
    StrokeRate,
    /// Where on the stroke, per direction of motion.
    StrokeByDirection,
    /// Cylinder pressure.
    Pressure,
    /// Time through the run (drift).
    Time,
}

impl Group {
    /// Every group, in report order.
    pub const ALL: [Group; 5] = [
        Group::Stroke,
        Group::StrokeRate,
        Group::StrokeByDirection,
        Group::Pressure,
        Group::Time,
    ];

    /// Words for the report.
    pub fn words(self) -> &'static str {
        match self {
            Group::Stroke => "the stroke position",
            Group::StrokeRate => "the stroke rate (speed and direction)",
            Group::StrokeByDirection => "the stroke position, differently per direction of motion",
            Group::Pressure => "the cylinder pressure",
            Group::Time => "time through the run (a drift)",
        }
    }
}

/// The test of one channel against one group.
#[derive(Debug, Clone, serde::Serialize)]
pub struct GroupTest {
    /// The group.
    pub group: Group,
    /// Block t-statistic of the out-of-fold gain.
    pub t: f64,
    /// Out-of-fold explained mean square, noise floor² units.
    pub gain: f64,
    /// Whether significant and large enough.
    pub significant: bool,
    /// The cells (label, mean residual in noise units, samples), fitted on all blocks.
    pub cells: Vec<(String, f64, usize)>,
}

/// The test of one channel.
#[derive(Debug, Clone, serde::Serialize)]
pub struct ChannelStructure {
    /// Channel name.
    pub channel: String,
    /// RMS of the residual, noise units.
    pub rms: f64,
    /// Each group's test, best first.
    pub groups: Vec<GroupTest>,
}

/// The verdict over every channel.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Structure {
    /// Whether some channel's residual is structured beyond noise.
    pub significant: bool,
    /// Per channel.
    pub channels: Vec<ChannelStructure>,
    /// The structure in words ("" when none).
    pub signature: String,
    /// Blocks used.
    pub blocks: usize,
}

/// Residual mean over stroke × stroke-rate cells (for the report's map), noise units.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Map {
    /// Stroke bin edges, m.
    pub stroke_edges: Vec<f64>,
    /// Stroke-rate bin edges, m/s.
    pub rate_edges: Vec<f64>,
    /// mean[i_stroke][i_rate] (NaN for empty cells).
    pub mean: Vec<Vec<f64>>,
}

/// Quantile edges of `x` (finite values) for `n` bins.
fn edges(x: impl Iterator<Item = f64>, n: usize) -> Vec<f64> {
    let mut v: Vec<f64> = x.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return vec![0.0, 1.0];
    }
    v.sort_by(f64::total_cmp);
    let mut e: Vec<f64> = (0..=n).map(|i| v[((v.len() - 1) * i) / n]).collect();
    e.dedup_by(|a, b| (*a - *b).abs() <= f64::EPSILON * b.abs().max(1.0));
    if e.len() < 2 {
        e.push(e[0] + 1.0);
    }
    e
}

fn bin(e: &[f64], x: f64) -> usize {
    let k = e.len() - 1;
    if !x.is_finite() {
        return 0;
    }
    e[1..k].partition_point(|&b| b <= x).min(k - 1)
}

/// The cell of every sample under a group, with the cells' labels.
fn cells(group: Group, segs: &[Segment]) -> (Vec<Vec<usize>>, Vec<String>) {
    let all = |f: fn(&Segment) -> &Vec<f64>| segs.iter().flat_map(move |s| f(s).iter().copied());
    let fmt_edges = |e: &[f64], unit: &str, scale: f64| -> Vec<String> {
        e.windows(2)
            .map(|w| format!("{:.3}–{:.3} {unit}", w[0] * scale, w[1] * scale))
            .collect()
    };
    match group {
        Group::Stroke => {
            let e = edges(all(|s| &s.stroke), BINS);
            let c = segs
                .iter()
                .map(|s| s.stroke.iter().map(|&x| bin(&e, x)).collect())
                .collect();
            (
                c,
                fmt_edges(&e, "m", 1.0)
                    .into_iter()
                    .map(|l| format!("stroke {l}"))
                    .collect(),
            )
        }
        Group::StrokeRate => {
            let e = edges(all(|s| &s.stroke_rate), BINS);
            let c = segs
                .iter()
                .map(|s| s.stroke_rate.iter().map(|&x| bin(&e, x)).collect())
                .collect();
            (
                c,
                fmt_edges(&e, "m/s", 1.0)
                    .into_iter()
                    .map(|l| format!("rate {l}"))
                    .collect(),
            )
        }
        Group::StrokeByDirection => {
            // As fine as the stroke alone: a damaged stretch of rod is a few centimetres.
            let e = edges(all(|s| &s.stroke), BINS);
            let k = e.len() - 1;
            let c = segs
                .iter()
                .map(|s| {
                    s.stroke
                        .iter()
                        .zip(&s.stroke_rate)
                        .map(|(&x, &v)| bin(&e, x) + if v >= 0.0 { 0 } else { k })
                        .collect()
                })
                .collect();
            let mut labels: Vec<String> = fmt_edges(&e, "m", 1.0)
                .into_iter()
                .map(|l| format!("extending, stroke {l}"))
                .collect();
            labels.extend(
                fmt_edges(&e, "m", 1.0)
                    .into_iter()
                    .map(|l| format!("retracting, stroke {l}")),
            );
            (c, labels)
        }
        Group::Pressure => {
            let e = edges(all(|s| &s.pressure), BINS);
            let c = segs
                .iter()
                .map(|s| s.pressure.iter().map(|&x| bin(&e, x)).collect())
                .collect();
            (
                c,
                fmt_edges(&e, "bar", 1e-5)
                    .into_iter()
                    .map(|l| format!("PT002 {l}"))
                    .collect(),
            )
        }
        Group::Time => {
            // Time bins per experiment: a drift is "through the run", wherever the run starts.
            let mut c = Vec::new();
            let mut labels = Vec::new();
            for (j, s) in segs.iter().enumerate() {
                let (t0, t1) = (s.t.first().copied().unwrap_or(0.0), s.t.last().copied().unwrap_or(1.0));
                let w = ((t1 - t0) / TIME_BINS as f64).max(1e-9);
                c.push(
                    s.t.iter()
                        .map(|&t| j * TIME_BINS + (((t - t0) / w) as usize).min(TIME_BINS - 1))
                        .collect(),
                );
                for b in 0..TIME_BINS {
                    labels.push(format!(
                        "log {} t {:.0}–{:.0} s",
                        j + 1,
                        t0 + b as f64 * w,
                        t0 + (b + 1) as f64 * w
                    ));
                }
            }
            (c, labels)
        }
    }
}

/// Shrunk cell means of `r` over the samples where `use_it` holds.
fn cell_means(
    r: &[&[f64]],
    cell: &[Vec<usize>],
    n_cells: usize,
    use_it: &dyn Fn(usize, usize) -> bool,
) -> Vec<(f64, usize)> {
    let mut sum = vec![0.0; n_cells];
    let mut n = vec![0usize; n_cells];
    for (j, (rj, cj)) in r.iter().zip(cell).enumerate() {
        for (i, (&x, &c)) in rj.iter().zip(cj).enumerate() {
            if x.is_finite() && use_it(j, i) {
                sum[c] += x;
                n[c] += 1;
            }
        }
    }
    (0..n_cells)
        .map(|c| {
            let m = if n[c] > 0 { sum[c] / n[c] as f64 } else { 0.0 };
            (m * n[c] as f64 / (n[c] as f64 + SHRINK_N), n[c])
        })
        .collect()
}

/// Block index of every sample (contiguous [`BLOCK_S`] blocks, numbered over all segments).
fn blocks(segs: &[Segment]) -> (Vec<Vec<usize>>, usize) {
    let mut next = 0;
    let mut out = Vec::new();
    for s in segs {
        let t0 = s.t.first().copied().unwrap_or(0.0);
        let b: Vec<usize> = s.t.iter().map(|&t| next + ((t - t0) / BLOCK_S) as usize).collect();
        next = b.last().map_or(next, |&l| l + 1);
        out.push(b);
    }
    (out, next)
}

fn t_stat(d: &[f64]) -> f64 {
    let n = d.len() as f64;
    if d.len() < 3 {
        return 0.0;
    }
    let m = d.iter().sum::<f64>() / n;
    let var = d.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    if var <= 0.0 {
        return if m > 0.0 { f64::INFINITY } else { 0.0 };
    }
    m / (var / n).sqrt()
}

/// Tests one channel's residual against one group.
fn test_group(group: Group, segs: &[Segment], ch: usize, blk: &[Vec<usize>], n_blocks: usize) -> GroupTest {
    let (cell, labels) = cells(group, segs);
    let n_cells = labels
        .len()
        .max(cell.iter().flatten().copied().max().map_or(1, |m| m + 1));
    let r: Vec<&[f64]> = segs.iter().map(|s| s.residual[ch].as_slice()).collect();
    // Two folds over alternating blocks.
    let mut sse0 = vec![0.0; n_blocks];
    let mut sse1 = vec![0.0; n_blocks];
    let mut cnt = vec![0usize; n_blocks];
    for fold in 0..2 {
        let train = |j: usize, i: usize| blk[j][i] % 2 != fold;
        let means = cell_means(&r, &cell, n_cells, &train);
        for (j, rj) in r.iter().enumerate() {
            for (i, &x) in rj.iter().enumerate() {
                let b = blk[j][i];
                if b % 2 == fold && x.is_finite() {
                    let p = means[cell[j][i]].0;
                    sse0[b] += x * x;
                    sse1[b] += (x - p) * (x - p);
                    cnt[b] += 1;
                }
            }
        }
    }
    let d: Vec<f64> = (0..n_blocks)
        .filter(|&b| cnt[b] > 0)
        .map(|b| (sse0[b] - sse1[b]) / cnt[b] as f64)
        .collect();
    let t = t_stat(&d);
    let gain = if d.is_empty() {
        0.0
    } else {
        d.iter().sum::<f64>() / d.len() as f64
    };
    let all = cell_means(&r, &cell, n_cells, &|_, _| true);
    GroupTest {
        group,
        t,
        gain,
        significant: t > T_CRIT && gain >= MIN_GAIN,
        cells: labels.into_iter().zip(all).map(|(l, (m, n))| (l, m, n)).collect(),
    }
}

/// Tests every channel (`names[k]` for `residual[k]`) against every group.
pub fn test(segs: &[Segment], names: &[&str]) -> Structure {
    let (blk, n_blocks) = blocks(segs);
    let mut channels = Vec::new();
    for (ch, name) in names.iter().enumerate() {
        let vals: Vec<f64> = segs
            .iter()
            .filter_map(|s| s.residual.get(ch))
            .flatten()
            .copied()
            .filter(|x| x.is_finite())
            .collect();
        if vals.len() < 10 {
            continue;
        }
        let rms = (vals.iter().map(|x| x * x).sum::<f64>() / vals.len() as f64).sqrt();
        let mut groups: Vec<GroupTest> = Group::ALL
            .iter()
            .map(|&g| test_group(g, segs, ch, &blk, n_blocks))
            .collect();
        groups.sort_by(|a, b| b.gain.total_cmp(&a.gain));
        channels.push(ChannelStructure {
            channel: name.to_string(),
            rms,
            groups,
        });
    }
    let significant = channels.iter().any(|c| c.groups.iter().any(|g| g.significant));
    let signature = describe(&channels);
    Structure {
        significant,
        channels,
        signature,
        blocks: n_blocks,
    }
}

/// The structure in words: per channel with a significant group, what it follows and where.
fn describe(channels: &[ChannelStructure]) -> String {
    let mut s = String::new();
    for c in channels {
        let sig: Vec<&GroupTest> = c.groups.iter().filter(|g| g.significant).collect();
        let Some(best) = sig.first() else { continue };
        let _ = write!(
            s,
            "{}: residual RMS {:.1}× the noise floor follows {} (t = {:.1}, explains {:.0} % of its mean square)",
            c.channel,
            c.rms,
            best.group.words(),
            best.t,
            100.0 * best.gain / (c.rms * c.rms).max(1e-12)
        );
        let mut cells: Vec<&(String, f64, usize)> = best.cells.iter().filter(|c| c.2 > 0).collect();
        cells.sort_by(|a, b| b.1.abs().total_cmp(&a.1.abs()));
        let top: Vec<String> = cells
            .iter()
            .take(2)
            .map(|(l, m, _)| format!("{m:+.1} at {l}"))
            .collect();
        if !top.is_empty() {
            let _ = write!(s, ", largest {}", top.join(", "));
        }
        if sig.len() > 1 {
            let also: Vec<&str> = sig[1..].iter().map(|g| g.group.words()).collect();
            let _ = write!(s, "; also {}", also.join(", "));
        }
        s.push_str(". ");
    }
    s.trim_end().to_string()
}

/// Mean residual of channel `ch` over stroke × stroke-rate cells.
pub fn map(segs: &[Segment], ch: usize) -> Map {
    let stroke_edges = edges(segs.iter().flat_map(|s| s.stroke.iter().copied()), BINS);
    let rate_edges = edges(segs.iter().flat_map(|s| s.stroke_rate.iter().copied()), BINS);
    let (ns, nr) = (stroke_edges.len() - 1, rate_edges.len() - 1);
    let mut sum = vec![vec![0.0; nr]; ns];
    let mut n = vec![vec![0usize; nr]; ns];
    for s in segs {
        let Some(r) = s.residual.get(ch) else { continue };
        for i in 0..r.len().min(s.stroke.len()).min(s.stroke_rate.len()) {
            if r[i].is_finite() {
                let (a, b) = (bin(&stroke_edges, s.stroke[i]), bin(&rate_edges, s.stroke_rate[i]));
                sum[a][b] += r[i];
                n[a][b] += 1;
            }
        }
    }
    let mean = sum
        .iter()
        .zip(&n)
        .map(|(row, nrow)| {
            row.iter()
                .zip(nrow)
                .map(|(&x, &k)| if k > 0 { x / k as f64 } else { f64::NAN })
                .collect()
        })
        .collect();
    Map {
        stroke_edges,
        rate_edges,
        mean,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::rng::Rng;

    /// A wave-driven held-out segment: stroke 0.5 + 0.25 sin(2π·0.08 t), pressure following the
    /// stroke (gas spring), and a residual given by `f(t, s, v)` plus unit noise (AR(1) with
    /// coefficient `ar`: the replay's residual is coloured, the test must not take colour for
    /// structure).
    fn segment(seed: u64, dur: f64, ar: f64, f: impl Fn(f64, f64, f64) -> f64) -> Segment {
        let mut rng = Rng::new(seed);
        let dt = 0.015;
        let n = (dur / dt) as usize;
        let (mut t, mut s, mut v, mut p, mut r) = (vec![], vec![], vec![], vec![], vec![]);
        let mut e = 0.0;
        for i in 0..n {
            let ti = 100.0 + i as f64 * dt;
            let w = std::f64::consts::TAU * 0.08;
            let si = 0.5 + 0.25 * (w * ti).sin();
            let vi = 0.25 * w * (w * ti).cos();
            e = ar * e + (1.0 - ar * ar).sqrt() * rng.gauss();
            t.push(ti);
            s.push(si);
            v.push(vi);
            p.push(6e5 + 4e5 * (si - 0.5));
            r.push(f(ti, si, vi) + e);
        }
        Segment {
            t,
            stroke: s,
            stroke_rate: v,
            pressure: p,
            residual: vec![r],
        }
    }

    #[test]
    fn noise_white_or_coloured_is_not_structure() {
        for (seed, ar) in [(1, 0.0), (2, 0.9), (3, 0.98)] {
            let segs = [
                segment(seed, 90.0, ar, |_, _, _| 0.0),
                segment(seed + 10, 36.0, ar, |_, _, _| 0.0),
            ];
            let st = test(&segs, &["wt002_hook_N"]);
            assert!(!st.significant, "ar {ar}: {}", st.signature);
            assert!(st.signature.is_empty());
        }
    }

    #[test]
    fn false_alarm_rate_on_coloured_noise_is_small() {
        // 60 pairs of logs whose residual is coloured noise (AR(1) 0.95, the correlation of a
        // 15 ms replay residual over ≈ 0.3 s): the test is designed for a few per cent.
        let alarms = (0..60u64)
            .filter(|&k| {
                let segs = [
                    segment(100 + k, 90.0, 0.95, |_, _, _| 0.0),
                    segment(500 + k, 36.0, 0.95, |_, _, _| 0.0),
                ];
                test(&segs, &["wt002_hook_N"]).significant
            })
            .count();
        assert!(alarms <= 3, "{alarms} false alarms of 60");
    }

    #[test]
    fn a_scored_stretch_of_rod_is_found_on_the_stroke() {
        // 3 noise units of extra drag opposing the motion between 0.55 and 0.65 m of stroke.
        let f = |_t: f64, s: f64, v: f64| {
            if (0.55..0.65).contains(&s) {
                -3.0 * v.signum()
            } else {
                0.0
            }
        };
        let segs = [segment(4, 90.0, 0.8, f), segment(5, 36.0, 0.8, f)];
        let st = test(&segs, &["wt002_hook_N"]);
        assert!(st.significant, "{st:?}");
        let best = &st.channels[0].groups[0];
        assert_eq!(best.group, Group::StrokeByDirection, "{}", st.signature);
        assert!(st.signature.contains("per direction"), "{}", st.signature);
        assert!(st.signature.contains("wt002_hook_N"));
    }

    #[test]
    fn a_drift_is_found_in_time_and_a_small_one_is_not_claimed() {
        let segs = [
            segment(6, 90.0, 0.5, |t, _, _| 0.04 * (t - 100.0)),
            segment(7, 90.0, 0.5, |t, _, _| 0.04 * (t - 100.0)),
        ];
        let st = test(&segs, &["pt002_fluid_bar"]);
        assert!(st.significant);
        assert_eq!(st.channels[0].groups[0].group, Group::Time, "{}", st.signature);
        // A structured component of 0.1 noise units: real, but below what the test claims.
        let tiny = [
            segment(8, 90.0, 0.0, |_, s, _| 0.1 * (s - 0.5).signum()),
            segment(9, 90.0, 0.0, |_, s, _| 0.1 * (s - 0.5).signum()),
        ];
        assert!(!test(&tiny, &["x"]).significant);
    }

    #[test]
    fn map_shows_where_the_residual_sits() {
        let f = |_t: f64, s: f64, v: f64| if s > 0.6 && v > 0.0 { 4.0 } else { 0.0 };
        let segs = [segment(10, 120.0, 0.0, f)];
        let m = map(&segs, 0);
        // At 0.65 m extending (v ≈ +0.1 m/s there) ≈ 4; at 0.35 m and when retracting ≈ 0.
        let at = |s: f64, v: f64| m.mean[bin(&m.stroke_edges, s)][bin(&m.rate_edges, v)];
        assert!(at(0.65, 0.1) > 2.5, "{:?}", m.mean);
        assert!(at(0.65, -0.1).abs() < 1.0 && at(0.35, 0.1).abs() < 1.0, "{:?}", m.mean);
    }
}
