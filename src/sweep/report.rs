//! The sweep's HTML report: an operability chart per controller (Hs × Tp heat map of the
//! limit's figure, green within the limit, red beyond) and the controllers side by side; for a
//! fleet, the table of verdicts.

use super::SweepError;
use super::plan::{CellKind, Plan};
use super::table::columns;
use plotters::prelude::*;
use serde_json::{Map, Value};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

const CSS: &str = "body{font-family:sans-serif;max-width:1200px;margin:2em auto;padding:0 1em;color:#222}\
h1{font-size:1.6em}h2{border-bottom:1px solid #ccc;margin-top:2em}\
table{border-collapse:collapse;margin:0.6em 0;font-size:0.85em}th,td{border:1px solid #ccc;padding:3px 7px;text-align:right}\
th{background:#f0f0f0}td.l,th.l{text-align:left}td.ok{background:#e6f4ea}td.bad{background:#f8d0d0}\
figure{margin:1em 0;display:inline-block;vertical-align:top}img{max-width:100%;border:1px solid #ddd}\
figcaption{font-size:0.85em;color:#555}footer{margin-top:3em;font-size:0.8em;color:#777}";

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

fn cell_text(v: Option<&Value>) -> String {
    match v {
        None | Some(Value::Null) => "–".into(),
        Some(Value::String(s)) => s.clone(),
        Some(Value::Number(n)) => match n.as_f64() {
            Some(x) if n.is_f64() => {
                let a = x.abs();
                if a != 0.0 && !(1e-3..1e6).contains(&a) {
                    format!("{x:.3e}")
                } else {
                    let d = if a == 0.0 {
                        0
                    } else {
                        (3 - a.log10().floor() as i32).clamp(0, 6) as usize
                    };
                    format!("{x:.d$}")
                }
            }
            _ => n.to_string(),
        },
        Some(other) => other.to_string(),
    }
}

fn num(r: &Map<String, Value>, k: &str) -> Option<f64> {
    r.get(k).and_then(Value::as_f64).filter(|x| x.is_finite())
}

/// Draws one controller's operability chart: `grid[(hs, tp)]` = worst figure over the other
/// axes and seeds.
fn heat_map(
    path: &Path,
    title: &str,
    hs: &[f64],
    tp: &[f64],
    grid: &BTreeMap<(usize, usize), f64>,
    limit: f64,
) -> Result<(), crate::plots::PlotError> {
    crate::plots::register_font();
    let e = |x: &dyn std::fmt::Display| crate::plots::draw_err(path)(x);
    let root = BitMapBackend::new(path, (560, 440)).into_drawing_area();
    root.fill(&WHITE).map_err(|x| e(&x))?;
    let (nx, ny) = (tp.len() as i32, hs.len() as i32);
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(44)
        .y_label_area_size(56)
        .build_cartesian_2d((0..nx - 1).into_segmented(), (0..ny - 1).into_segmented())
        .map_err(|x| e(&x))?;
    let at = |v: &SegmentValue<i32>, labels: &[f64]| match v {
        SegmentValue::CenterOf(i) => labels.get(*i as usize).map_or(String::new(), |x| format!("{x}")),
        _ => String::new(),
    };
    chart
        .configure_mesh()
        .disable_mesh()
        .x_labels(tp.len())
        .y_labels(hs.len())
        .x_label_formatter(&|v| at(v, tp))
        .y_label_formatter(&|v| at(v, hs))
        .x_desc("peak period Tp [s]")
        .y_desc("Hs full scale [m]")
        .label_style(("sans-serif", 14))
        .draw()
        .map_err(|x| e(&x))?;
    for (&(iy, ix), &v) in grid {
        // Green within the limit, red beyond; paler the further inside the limit.
        let r = (v / limit).clamp(0.0, 2.0);
        let color = if r <= 1.0 {
            RGBColor((200.0 * r) as u8, 190, (120.0 * r) as u8)
        } else {
            RGBColor(220, (150.0 * (2.0 - r)) as u8, (150.0 * (2.0 - r)) as u8)
        };
        let (x, y) = (ix as i32, iy as i32);
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [
                    (SegmentValue::Exact(x), SegmentValue::Exact(y)),
                    (SegmentValue::Exact(x + 1), SegmentValue::Exact(y + 1)),
                ],
                color.filled(),
            )))
            .map_err(|x| e(&x))?;
        chart
            .draw_series(std::iter::once(Rectangle::new(
                [
                    (SegmentValue::Exact(x), SegmentValue::Exact(y)),
                    (SegmentValue::Exact(x + 1), SegmentValue::Exact(y + 1)),
                ],
                WHITE.stroke_width(3),
            )))
            .map_err(|x| e(&x))?;
        chart
            .draw_series(std::iter::once(Text::new(
                format!("{v:.0} N"),
                (SegmentValue::CenterOf(x), SegmentValue::CenterOf(y)),
                ("sans-serif", 15).into_font().color(&BLACK),
            )))
            .map_err(|x| e(&x))?;
    }
    root.present().map_err(|x| e(&x))
}

fn table_html(cols: &[String], rows: &[&Map<String, Value>]) -> String {
    let mut s = String::from("<table><tr>");
    for c in cols {
        let _ = write!(s, "<th>{}</th>", esc(c));
    }
    s.push_str("</tr>");
    for r in rows {
        s.push_str("<tr>");
        for c in cols {
            let v = r.get(c);
            let class = if matches!(v, Some(Value::String(_))) {
                " class=\"l\""
            } else {
                ""
            };
            let _ = write!(s, "<td{class}>{}</td>", esc(&cell_text(v)));
        }
        s.push_str("</tr>");
    }
    s.push_str("</table>");
    s
}

/// The controllers side by side: one line per setting of the other axes, one column per
/// controller, the limit's figure coloured against the limit.
fn side_by_side(plan: &Plan, rows: &[&Map<String, Value>], metric: &str, limit: Option<f64>) -> String {
    let ctls: Vec<String> = {
        let mut v: Vec<String> = Vec::new();
        for r in rows {
            let c = cell_text(r.get("controller"));
            if !v.contains(&c) {
                v.push(c);
            }
        }
        v
    };
    let others: Vec<&String> = plan.axes.iter().filter(|a| *a != "controller").collect();
    // (values of the other axes, figure per controller)
    type Line = (Vec<String>, BTreeMap<String, Option<f64>>);
    let mut lines: Vec<Line> = Vec::new();
    for r in rows {
        let key: Vec<String> = others.iter().map(|a| cell_text(r.get(*a))).collect();
        let ctl = cell_text(r.get("controller"));
        let pos = match lines.iter().position(|(k, _)| *k == key) {
            Some(p) => p,
            None => {
                lines.push((key, BTreeMap::new()));
                lines.len() - 1
            }
        };
        lines[pos].1.insert(ctl, num(r, metric));
    }
    let mut s = String::from("<table><tr>");
    for a in &others {
        let _ = write!(s, "<th class=\"l\">{}</th>", esc(a));
    }
    for c in &ctls {
        let _ = write!(s, "<th>{} [{}]</th>", esc(c), esc(metric));
    }
    s.push_str("</tr>");
    let mut ok = vec![(0usize, 0usize); ctls.len()];
    for (key, vals) in &lines {
        s.push_str("<tr>");
        for k in key {
            let _ = write!(s, "<td class=\"l\">{}</td>", esc(k));
        }
        for (i, c) in ctls.iter().enumerate() {
            let v = vals.get(c).copied().flatten();
            let class = match (v, limit) {
                (Some(x), Some(l)) => {
                    ok[i].1 += 1;
                    if x <= l {
                        ok[i].0 += 1;
                        " class=\"ok\""
                    } else {
                        " class=\"bad\""
                    }
                }
                _ => "",
            };
            let _ = write!(s, "<td{class}>{}</td>", v.map_or("–".into(), |x| format!("{x:.1}")));
        }
        s.push_str("</tr>");
    }
    if limit.is_some() {
        s.push_str("<tr>");
        for _ in &others {
            s.push_str("<td></td>");
        }
        if let Some(first) = s.rfind("<td></td>") {
            s.replace_range(first..first + 9, "<td class=\"l\"><b>within the limit</b></td>");
        }
        for (n_ok, n) in &ok {
            let _ = write!(s, "<td><b>{n_ok} / {n}</b></td>");
        }
        s.push_str("</tr>");
    }
    s.push_str("</table>");
    s
}

/// Writes `report.html` (and its PNG charts) into `dir`; returns the page's path.
pub fn write_report(plan: &Plan, recs: &[Option<Map<String, Value>>], dir: &Path) -> Result<String, SweepError> {
    let rows: Vec<&Map<String, Value>> = recs.iter().flatten().collect();
    let mut body = format!(
        "<h1>crowntwin sweep: {}</h1><p>{} cells, {} with rows. Table: <a href=\"table.csv\">table.csv</a>, \
         <a href=\"table.json\">table.json</a>; each cell's scene is in <code>cells/</code>.</p>",
        esc(&plan.name),
        plan.cells.len(),
        rows.len()
    );
    if plan.kind == CellKind::Scene {
        let limit = plan.limit.clone();
        let metric = limit
            .as_ref()
            .map_or("hookload_rms_table_N".to_string(), |l| l.metric.clone());
        let limit_n = limit.as_ref().map(|l| l.limit_n);
        let has = |a: &str| plan.axes.iter().any(|x| x == a);
        if has("hs_full_m") && has("tp_s") {
            let _ = write!(
                body,
                "<h2>Operability</h2><p>For each controller, each Hs × Tp cell shows the worst <code>{}</code> over \
                 the other axes and the seeds{}.</p>",
                esc(&metric),
                limit_n.map_or(String::new(), |l| format!(
                    ", green within the limit of {l} N, red beyond (the text is the figure in N)"
                ))
            );
            let mut by_ctl: Vec<(String, Vec<&Map<String, Value>>)> = Vec::new();
            for r in &rows {
                let c = cell_text(r.get("controller"));
                match by_ctl.iter_mut().find(|(n, _)| *n == c) {
                    Some((_, v)) => v.push(r),
                    None => by_ctl.push((c, vec![r])),
                }
            }
            for (ci, (ctl, rs)) in by_ctl.iter().enumerate() {
                let mut hs: Vec<f64> = rs.iter().filter_map(|r| num(r, "hs_full_m")).collect();
                let mut tp: Vec<f64> = rs.iter().filter_map(|r| num(r, "tp_s")).collect();
                for v in [&mut hs, &mut tp] {
                    v.sort_by(f64::total_cmp);
                    v.dedup();
                }
                if hs.is_empty() || tp.is_empty() {
                    continue;
                }
                let mut grid: BTreeMap<(usize, usize), f64> = BTreeMap::new();
                for r in rs {
                    let (Some(h), Some(t), Some(v)) = (num(r, "hs_full_m"), num(r, "tp_s"), num(r, &metric)) else {
                        continue;
                    };
                    let (Some(iy), Some(ix)) = (hs.iter().position(|x| *x == h), tp.iter().position(|x| *x == t))
                    else {
                        continue;
                    };
                    let e = grid.entry((iy, ix)).or_insert(v);
                    *e = e.max(v);
                }
                let file = format!("operability_{ci}.png");
                let lim = limit_n.unwrap_or_else(|| grid.values().copied().fold(1.0, f64::max));
                heat_map(
                    &dir.join(&file),
                    &format!("{ctl}: {metric} (limit {lim} N)"),
                    &hs,
                    &tp,
                    &grid,
                    lim,
                )
                .map_err(SweepError::Plot)?;
                let ok = grid.values().filter(|v| **v <= lim).count();
                let _ = write!(
                    body,
                    "<figure><img src=\"{file}\" alt=\"operability of {c}\"><figcaption>{c}: {ok} of {n} sea states \
                     within the limit</figcaption></figure>",
                    c = esc(ctl),
                    n = grid.len()
                );
            }
        }
        if has("controller") {
            body.push_str("<h2>Controllers side by side</h2>");
            body.push_str(&side_by_side(plan, &rows, &metric, limit_n));
        }
    } else {
        body.push_str("<h2>Verdicts</h2>");
    }
    body.push_str("<h2>Every cell</h2>");
    body.push_str(&table_html(&columns(plan), &rows));
    let html = format!(
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>{}</title><style>{CSS}</style></head>\
         <body>{body}<footer>Written by crowntwin {}. Figures after each scene's start-up ramp; hookload RMS \
         about the setpoint when the controller has one (Tables 7.1/7.2), about the mean otherwise.</footer></body></html>\n",
        esc(&plan.name),
        env!("CARGO_PKG_VERSION")
    );
    let p = dir.join("report.html");
    super::plan::write_atomic(&p, &html)?;
    Ok(p.display().to_string())
}
