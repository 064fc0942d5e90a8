//! Trend plots (egui_plot): live trends over a sliding window, model versus measurement, the
//! x-y plot of hookload and friction against stroke rate (§6.4), the RMS history.

use super::workbench::RmsStep;
use crate::identify::replay::N_OUT;
use crate::runtime::trends::TrendPoint;
use eframe::egui::{self, Color32};
use egui_plot::{Legend, Line, Plot, PlotPoints, VLine};

/// Colours of the channels (the renderer's force-arrow colours where there is one).
pub mod colour {
    use eframe::egui::Color32;
    /// WT002 hookload (the renderer's hook arrow).
    pub const HOOK: Color32 = Color32::from_rgb(0xe0, 0x40, 0xfb);
    /// Model traces.
    pub const MODEL: Color32 = Color32::from_rgb(0xff, 0xb0, 0x20);
    /// Setpoint.
    pub const SETPOINT: Color32 = Color32::from_rgb(0xb0, 0xb0, 0xb0);
    /// WT001 rack force (the renderer's rack arrow).
    pub const RACK: Color32 = Color32::from_rgb(0x19, 0xc3, 0xe6);
    /// PT001 air.
    pub const AIR: Color32 = Color32::from_rgb(0x6f, 0xa8, 0xdc);
    /// PT002 fluid.
    pub const FLUID: Color32 = Color32::from_rgb(0xe6, 0x91, 0x38);
    /// GT001 stroke (the renderer's crown block).
    pub const STROKE: Color32 = Color32::from_rgb(0xf2, 0xb7, 0x05);
    /// Heave.
    pub const HEAVE: Color32 = Color32::from_rgb(0x60, 0xd0, 0x90);
    /// Seal friction (the renderer's friction arrow).
    pub const FRICTION: Color32 = Color32::from_rgb(0xff, 0x3b, 0x30);
}

/// Keeps the minimum and maximum of each of `buckets` time buckets (peaks survive), so a
/// line never has more than 2 × `buckets` points whatever the window holds.
pub fn decimate_minmax(pts: &[[f64; 2]], buckets: usize) -> Vec<[f64; 2]> {
    if pts.len() <= 2 * buckets.max(1) {
        return pts.to_vec();
    }
    let per = pts.len().div_ceil(buckets.max(1));
    let mut out = Vec::with_capacity(2 * buckets + 2);
    for c in pts.chunks(per) {
        let (mut lo, mut hi) = (0, 0);
        for (i, p) in c.iter().enumerate() {
            if p[1] < c[lo][1] {
                lo = i;
            }
            if p[1] > c[hi][1] {
                hi = i;
            }
        }
        let (a, b) = if lo <= hi { (lo, hi) } else { (hi, lo) };
        out.push(c[a]);
        if b != a {
            out.push(c[b]);
        }
    }
    out
}

/// Every `n`-th point so that at most `max` remain (for x-y curves).
pub fn stride(pts: Vec<[f64; 2]>, max: usize) -> Vec<[f64; 2]> {
    if pts.len() <= max.max(1) {
        return pts;
    }
    let n = pts.len().div_ceil(max.max(1));
    pts.into_iter().step_by(n).collect()
}

fn legend() -> Legend {
    Legend::default()
        .position(egui_plot::Corner::LeftTop)
        .text_style(egui::TextStyle::Small)
        .background_alpha(0.6)
}

/// A series for a time plot: name, colour, points (t, y).
pub struct Series {
    /// Legend name.
    pub name: String,
    /// Colour.
    pub colour: Color32,
    /// (t, y) points.
    pub points: Vec<[f64; 2]>,
}

impl Series {
    /// A series from trend points.
    pub fn from_trends(name: &str, colour: Color32, pts: &[TrendPoint], f: impl Fn(&TrendPoint) -> f64) -> Series {
        Series {
            name: name.into(),
            colour,
            points: pts.iter().map(|p| [p.t_s, f(p)]).filter(|p| p[1].is_finite()).collect(),
        }
    }
}

/// Grid steps of 1, 2 and 5 times a power of ten (egui_plot's default has powers of ten only,
/// so a short plot spanning less than a decade labels only its 0 tick): the smallest of them at
/// or above the smallest step the plot can show, and two coarser steps, each a multiple of the
/// one before (1-2-10, 2-10-20, 5-10-50), so the marks of a coarser step fall on the finer.
pub fn step_125(min_step: f64) -> [f64; 3] {
    let min_step = if min_step.is_finite() && min_step > 0.0 {
        min_step
    } else {
        1.0
    };
    let p = 10f64.powf(min_step.log10().floor());
    let m = [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .find(|m| m * p >= min_step * (1.0 - 1e-12))
        .unwrap_or(10.0);
    let a = m * p;
    match m as u32 {
        2 => [a, 5.0 * a, 10.0 * a],
        5 => [a, 2.0 * a, 10.0 * a],
        _ => [a, 2.0 * a, 10.0 * a],
    }
}

fn grid_125(input: egui_plot::GridInput) -> Vec<egui_plot::GridMark> {
    (egui_plot::uniform_grid_spacer(|i: egui_plot::GridInput| step_125(i.base_step_size)))(input)
}

/// Colour of the operator's change marks.
const MARK: Color32 = Color32::from_rgb(0xff, 0xd0, 0x40);

/// A change the operator made, marked on the trends at the simulated time it took effect.
#[derive(Debug, Clone, PartialEq)]
pub struct Mark {
    /// When it took effect, s (the trends' time).
    pub t_s: f64,
    /// What changed ("P 0.45 -> 0.60").
    pub label: String,
}

/// A time plot over `[t0, t1]` with linked x axes (`group`), `buckets` points per line.
#[allow(clippy::too_many_arguments)]
pub fn time_plot(
    ui: &mut egui::Ui,
    id: &str,
    unit: &str,
    height: f32,
    window: (f64, f64),
    follow: bool,
    series: Vec<Series>,
    playhead: Option<f64>,
) {
    time_plot_marked(ui, id, unit, height, window, follow, series, playhead, &[], false);
}

/// [`time_plot`] with the operator's changes as vertical marks, each labelled at the top of
/// the plot when `labelled` (the first plot of a stack, so the labels are read once).
#[allow(clippy::too_many_arguments)]
pub fn time_plot_marked(
    ui: &mut egui::Ui,
    id: &str,
    unit: &str,
    height: f32,
    window: (f64, f64),
    follow: bool,
    series: Vec<Series>,
    playhead: Option<f64>,
    marks: &[Mark],
    labelled: bool,
) {
    // One min/max pair per 6 px: peaks survive, and software rasterisers (llvmpipe) pay per
    // triangle, so fewer segments keep the frame cheap.
    let buckets = (ui.available_width().max(60.0) as usize / 6).clamp(10, 400);
    let mut plot = Plot::new(id)
        .height(height.max(40.0))
        .legend(legend())
        .y_axis_label(unit)
        .y_axis_min_width(46.0)
        .y_grid_spacer(grid_125)
        .show_background(false)
        .link_axis(egui::Id::unique("crowntwin-time"), [true, false])
        .link_cursor(egui::Id::unique("crowntwin-time"), [true, false])
        .show_x(true);
    if follow {
        plot = plot
            .allow_drag(false)
            .allow_zoom(false)
            .allow_scroll(false)
            .allow_boxed_zoom(false);
    }
    plot.show(ui, |pui| {
        if follow {
            pui.set_plot_bounds_x(window.0..=window.1);
            pui.set_auto_bounds([false, true]);
        }
        for s in series {
            let pts = decimate_minmax(&s.points, buckets);
            pui.line(Line::new(s.name, PlotPoints::new(pts)).color(s.colour).width(1.4));
        }
        if let Some(t) = playhead {
            // Unnamed: not in the legend.
            pui.vline(VLine::new("", t).color(Color32::WHITE).width(1.0));
        }
        let top = pui.plot_bounds().max()[1];
        for m in marks.iter().filter(|m| m.t_s >= window.0 && m.t_s <= window.1) {
            pui.vline(
                VLine::new("", m.t_s)
                    .color(MARK)
                    .width(1.0)
                    .style(egui_plot::LineStyle::dashed_loose()),
            );
            if labelled {
                pui.text(
                    egui_plot::Text::new("", egui_plot::PlotPoint::new(m.t_s, top), format!(" {}", m.label))
                        .color(MARK)
                        .anchor(egui::Align2::LEFT_TOP),
                );
            }
        }
    });
}

/// The x-y plot: y against stroke rate (mm/s) for each series, over the window.
pub fn xy_plot(ui: &mut egui::Ui, id: &str, height: f32, series: Vec<Series>) {
    Plot::new(id)
        .height(height.max(40.0))
        .legend(legend())
        .x_axis_label("stroke rate (mm/s)")
        .y_axis_label("N")
        .y_axis_min_width(46.0)
        .y_grid_spacer(grid_125)
        .show_background(false)
        .show(ui, |pui| {
            for s in series {
                let pts = stride(s.points, 800);
                pui.line(Line::new(s.name, PlotPoints::new(pts)).color(s.colour).width(1.0));
            }
        });
}

/// Colours of the held-out RMS history's channels, in `identify::replay::OUT_CHANNELS` order
/// (the grid's column headers wear them: the plot needs no legend).
pub const HISTORY_COLOURS: [Color32; N_OUT] = [colour::HOOK, colour::AIR, colour::FLUID, colour::STROKE, colour::HEAVE];

/// The held-out RMS of each step, per channel, as a percentage of the channel's largest in the
/// history (so channels of different units share one axis and the step where a term is ticked
/// and fitted shows as a fall; the history's grid beside it has the absolute values, its
/// headers the colours).
pub fn history_plot(ui: &mut egui::Ui, height: f32, history: &[RmsStep]) {
    use crate::identify::replay::out_name;
    let colours = HISTORY_COLOURS;
    let lines: Vec<(String, Color32, Vec<[f64; 2]>)> = (0..N_OUT)
        .filter_map(|k| {
            let top = history
                .iter()
                .map(|s| s.rms[k])
                .filter(|v| v.is_finite())
                .fold(0.0, f64::max);
            if top <= 0.0 {
                return None;
            }
            let pts: Vec<[f64; 2]> = history
                .iter()
                .enumerate()
                .filter(|(_, s)| s.rms[k].is_finite())
                .map(|(i, s)| [i as f64 + 1.0, 100.0 * s.rms[k] / top])
                .collect();
            Some((out_name(k).to_string(), colours[k], pts))
        })
        .collect();
    Plot::new("rms-history")
        .height(height.max(40.0))
        .x_axis_label("step")
        .y_axis_label("% max")
        .y_axis_min_width(46.0)
        .y_grid_spacer(grid_125)
        .show_background(false)
        .include_y(0.0)
        .include_y(100.0)
        .allow_drag(false)
        .allow_zoom(false)
        .allow_scroll(false)
        .show(ui, |pui| {
            for (name, c, pts) in lines {
                pui.points(
                    egui_plot::Points::new(name.clone(), PlotPoints::new(pts.clone()))
                        .color(c)
                        .radius(2.5),
                );
                pui.line(Line::new(name, PlotPoints::new(pts)).color(c).width(1.2));
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_steps_are_one_two_five_each_a_multiple_of_the_finer() {
        let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() <= 1e-12 * y.abs());
        assert!(close(step_125(0.013), [0.02, 0.1, 0.2]), "{:?}", step_125(0.013));
        assert!(close(step_125(0.03), [0.05, 0.1, 0.5]), "{:?}", step_125(0.03));
        assert!(close(step_125(0.1), [0.1, 0.2, 1.0]), "{:?}", step_125(0.1));
        assert!(
            close(step_125(700.0), [1000.0, 2000.0, 10000.0]),
            "{:?}",
            step_125(700.0)
        );
        assert!(close(step_125(f64::NAN), [1.0, 2.0, 10.0]));
    }

    #[test]
    fn minmax_keeps_the_peaks() {
        let pts: Vec<[f64; 2]> = (0..10_000)
            .map(|i| [i as f64, if i == 4321 { 100.0 } else { (i % 7) as f64 }])
            .collect();
        let d = decimate_minmax(&pts, 100);
        assert!(d.len() <= 200);
        assert!(d.iter().any(|p| p[1] == 100.0));
        assert!(d.windows(2).all(|w| w[0][0] < w[1][0]));
    }

    #[test]
    fn stride_caps_the_count() {
        let pts: Vec<[f64; 2]> = (0..10_001).map(|i| [i as f64, 0.0]).collect();
        assert!(stride(pts, 1000).len() <= 1000);
    }
}
