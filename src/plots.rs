//! PNG figures with plotters: hookload against time, heave and stroke rate (the loops of
//! Fig. 3.6/3.7), and the hookload spectrum (Fig. 7.6).

use crate::data::channels::ix;
use crate::data::csvlog::Log;
use crate::dsp;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::Once;

static FONT: Once = Once::new();

/// Registers the embedded font (DejaVu Sans) for plotters' text.
pub fn register_font() {
    FONT.call_once(|| {
        let _ = plotters::style::register_font(
            "sans-serif",
            FontStyle::Normal,
            include_bytes!("../assets/fonts/DejaVuSans.ttf"),
        );
    });
}

/// A figure that cannot be drawn or written; each names its file.
#[derive(Debug, thiserror::Error)]
pub enum PlotError {
    /// The plotting backend refused to draw (its error type is generic over the backend: its
    /// text is kept).
    #[error("{}: {message}", file.display())]
    Draw {
        /// The figure's file.
        file: PathBuf,
        /// What the backend said.
        message: String,
    },
    /// The PNG cannot be encoded or written.
    #[error("{}: {cause}", file.display())]
    Png {
        /// The figure's file.
        file: PathBuf,
        /// The encoder's error (printed, not returned as the source).
        cause: png::EncodingError,
    },
    /// The file cannot be created or put in place (the error names it).
    #[error(transparent)]
    Output(#[from] crate::data::output::OutputError),
    /// The log lacks a channel the figure shows.
    #[error(transparent)]
    Log(#[from] crate::data::csvlog::LogError),
}

/// A drawing error of the backend, for the figure at `p`.
pub fn draw_err<E: std::fmt::Display>(p: &Path) -> impl FnOnce(E) -> PlotError + '_ {
    move |e| PlotError::Draw {
        file: p.to_path_buf(),
        message: e.to_string(),
    }
}

fn err<E: std::fmt::Display>(p: &Path) -> impl FnOnce(E) -> PlotError + '_ {
    draw_err(p)
}

fn png_err(p: &Path) -> impl FnOnce(png::EncodingError) -> PlotError + '_ {
    move |cause| PlotError::Png {
        file: p.to_path_buf(),
        cause,
    }
}

/// One series of a figure: name, x values, y values, colour, drawn as points (else a line).
pub type Series<'a> = (&'a str, &'a [f64], &'a [f64], RGBColor, bool);

/// An x–y figure of one or more series.
pub fn xy(path: &Path, title: &str, xlabel: &str, ylabel: &str, series: &[Series]) -> Result<(), PlotError> {
    register_font();
    let root = BitMapBackend::new(path, (900, 520)).into_drawing_area();
    root.fill(&WHITE).map_err(err(path))?;
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (_, xs, ys, _, _) in series {
        for (&x, &y) in xs.iter().zip(ys.iter()) {
            if x.is_finite() && y.is_finite() {
                x0 = x0.min(x);
                x1 = x1.max(x);
                y0 = y0.min(y);
                y1 = y1.max(y);
            }
        }
    }
    if x0.partial_cmp(&x1) != Some(std::cmp::Ordering::Less) {
        x1 = x0 + 1.0;
    }
    if y0.partial_cmp(&y1) != Some(std::cmp::Ordering::Less) {
        y1 = y0 + 1.0;
    }
    let pad = 0.05 * (y1 - y0);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 22))
        .margin(12)
        .x_label_area_size(40)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
        .map_err(err(path))?;
    chart
        .configure_mesh()
        .x_desc(xlabel)
        .y_desc(ylabel)
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(err(path))?;
    for (name, xs, ys, color, as_points) in series {
        let c = *color;
        let pts: Vec<(f64, f64)> = xs
            .iter()
            .zip(ys.iter())
            .map(|(&a, &b)| (a, b))
            .filter(|(a, b)| a.is_finite() && b.is_finite())
            .collect();
        if *as_points {
            chart
                .draw_series(pts.iter().map(|&p| Circle::new(p, 1, c.filled())))
                .map_err(err(path))?
                .label(*name)
                .legend(move |(x, y)| Circle::new((x + 8, y), 3, c.filled()));
        } else {
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(1)))
                .map_err(err(path))?
                .label(*name)
                .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
        }
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 14))
        .draw()
        .map_err(err(path))?;
    root.present().map_err(err(path))?;
    Ok(())
}

/// The figures of a run (or any rig log) into `dir`; returns the files written.
pub fn run_figures(log: &Log, dir: &Path, title: &str, t_from: f64) -> Result<Vec<String>, PlotError> {
    let hook = log.require(ix::HOOK)?;
    let heave = log.require(ix::HEAVE)?;
    let stroke = log.require(ix::STROKE)?;
    let sel: Vec<usize> = (0..log.len()).filter(|&i| log.t[i] >= t_from).collect();
    let pick = |c: &[f64]| sel.iter().map(|&i| c[i]).collect::<Vec<f64>>();
    let t = pick(&log.t);
    let (h, z) = (pick(hook), pick(heave));
    // Stroke rate from the encoder: central differences on the irregular grid.
    let s = pick(stroke);
    let mut v = vec![0.0; s.len()];
    for i in 1..s.len().saturating_sub(1) {
        v[i] = (s[i + 1] - s[i - 1]) / (t[i + 1] - t[i - 1]);
    }
    let mut files = Vec::new();
    let blue = RGBColor(31, 119, 180);
    let p = dir.join("hookload_time.png");
    let n = t.len().min(((60.0 / 0.015) as usize).max(1));
    xy(
        &p,
        &format!("{title}: hookload"),
        "time [s]",
        "hookload WT002 [N]",
        &[("WT002", &t[..n], &h[..n], blue, false)],
    )?;
    files.push(p.display().to_string());
    let p = dir.join("hookload_vs_heave.png");
    xy(
        &p,
        &format!("{title}: hookload vs heave (Fig. 3.6/3.7)"),
        "heave [m]",
        "hookload [N]",
        &[("WT002", &z, &h, blue, true)],
    )?;
    files.push(p.display().to_string());
    let p = dir.join("hookload_vs_velocity.png");
    xy(
        &p,
        &format!("{title}: hookload vs stroke rate"),
        "stroke rate [m/s]",
        "hookload [N]",
        &[("WT002", &v, &h, blue, true)],
    )?;
    files.push(p.display().to_string());
    let dt = 0.005;
    let y = dsp::resample(&t, &h, dt);
    let (f, a) = dsp::amplitude_spectrum(&y, dt);
    let keep: Vec<usize> = (0..f.len()).filter(|&i| f[i] > 0.0 && f[i] <= 25.0).collect();
    let fk: Vec<f64> = keep.iter().map(|&i| f[i]).collect();
    let adb: Vec<f64> = keep.iter().map(|&i| 20.0 * a[i].max(1e-6).log10()).collect();
    let p = dir.join("hookload_spectrum.png");
    xy(
        &p,
        &format!("{title}: hookload spectrum, Hann (Fig. 7.6)"),
        "frequency [Hz]",
        "|Y(f)| [dB N]",
        &[("WT002", &fk, &adb, blue, false)],
    )?;
    files.push(p.display().to_string());
    Ok(files)
}

/// One panel of a [`stacked`] figure: its y label and series.
pub struct Panel<'a> {
    /// Y-axis label.
    pub ylabel: String,
    /// Series drawn in the panel.
    pub series: Vec<Series<'a>>,
}

fn finite_range<'a>(pairs: impl Iterator<Item = (&'a f64, &'a f64)>) -> (f64, f64, f64, f64) {
    let (mut x0, mut x1, mut y0, mut y1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (&x, &y) in pairs {
        if x.is_finite() && y.is_finite() {
            x0 = x0.min(x);
            x1 = x1.max(x);
            y0 = y0.min(y);
            y1 = y1.max(y);
        }
    }
    if x0.partial_cmp(&x1) != Some(std::cmp::Ordering::Less) {
        x0 = if x0.is_finite() { x0 } else { 0.0 };
        x1 = x0 + 1.0;
    }
    if y0.partial_cmp(&y1) != Some(std::cmp::Ordering::Less) {
        y0 = if y0.is_finite() { y0 - 0.5 } else { 0.0 };
        y1 = y0 + 1.0;
    }
    (x0, x1, y0, y1)
}

/// Panels stacked vertically on one shared x range (e.g. one per output channel), each
/// `panel_h` pixels high; points are drawn half transparent so dense clouds stay readable.
/// The legend is drawn in the top panel only; a series with an empty name has no entry.
/// The PNG is compressed (plotters' own encoder writes it nearly raw).
pub fn stacked(path: &Path, title: &str, xlabel: &str, panels: &[Panel], panel_h: u32) -> Result<(), PlotError> {
    register_font();
    let n = panels.len().max(1) as u32;
    let (w, h) = (960u32, 44 + panel_h * n);
    let mut buf = vec![0u8; (w * h * 3) as usize];
    {
        let root = BitMapBackend::with_buffer(&mut buf, (w, h)).into_drawing_area();
        root.fill(&WHITE).map_err(err(path))?;
        let body = root.titled(title, ("sans-serif", 22)).map_err(err(path))?;
        let areas = body.split_evenly((n as usize, 1));
        let (x0, x1, _, _) = finite_range(
            panels
                .iter()
                .flat_map(|p| p.series.iter())
                .flat_map(|(_, xs, ys, _, _)| xs.iter().zip(ys.iter())),
        );
        for (pi, (panel, area)) in panels.iter().zip(areas.iter()).enumerate() {
            let (_, _, y0, y1) = finite_range(
                panel
                    .series
                    .iter()
                    .flat_map(|(_, xs, ys, _, _)| xs.iter().zip(ys.iter())),
            );
            let pad = 0.05 * (y1 - y0);
            let mut chart = ChartBuilder::on(area)
                .margin(8)
                .x_label_area_size(34)
                .y_label_area_size(72)
                .build_cartesian_2d(x0..x1, (y0 - pad)..(y1 + pad))
                .map_err(err(path))?;
            chart
                .configure_mesh()
                .x_desc(xlabel)
                .y_desc(panel.ylabel.as_str())
                .label_style(("sans-serif", 13))
                .light_line_style(RGBColor(240, 240, 240))
                .bold_line_style(RGBColor(215, 215, 215))
                .draw()
                .map_err(err(path))?;
            let mut labelled = false;
            for (name, xs, ys, color, as_points) in &panel.series {
                let c = *color;
                let pts: Vec<(f64, f64)> = xs
                    .iter()
                    .zip(ys.iter())
                    .map(|(&a, &b)| (a, b))
                    .filter(|(a, b)| a.is_finite() && b.is_finite())
                    .collect();
                let label = pi == 0 && !name.is_empty();
                labelled |= label;
                if *as_points {
                    let a = chart
                        .draw_series(pts.iter().map(|&p| Circle::new(p, 1, c.mix(0.55).filled())))
                        .map_err(err(path))?;
                    if label {
                        a.label(*name)
                            .legend(move |(x, y)| Circle::new((x + 8, y), 3, c.filled()));
                    }
                } else {
                    let a = chart
                        .draw_series(LineSeries::new(pts, c.stroke_width(1)))
                        .map_err(err(path))?;
                    if label {
                        a.label(*name)
                            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], c.stroke_width(2)));
                    }
                }
            }
            if labelled {
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::UpperRight)
                    .background_style(WHITE.mix(0.7))
                    .border_style(RGBColor(160, 160, 160))
                    .label_font(("sans-serif", 12))
                    .draw()
                    .map_err(err(path))?;
            }
        }
        root.present().map_err(err(path))?;
    }
    write_png(path, w, h, &buf)
}

/// Writes an RGB buffer as a compressed PNG, atomically (a temporary sibling renamed over
/// `path`: `crate::data::output::AtomicFile`).
pub fn write_png(path: &Path, w: u32, h: u32, rgb: &[u8]) -> Result<(), PlotError> {
    let mut out = crate::data::output::AtomicFile::create(path)?;
    {
        let file = out
            .file()
            .try_clone()
            .map_err(|e| png_err(path)(png::EncodingError::IoError(e)))?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        enc.set_compression(png::Compression::Balanced);
        let mut writer = enc.write_header().map_err(png_err(path))?;
        writer.write_image_data(rgb).map_err(png_err(path))?;
        writer.finish().map_err(png_err(path))?;
    }
    Ok(out.commit()?)
}
