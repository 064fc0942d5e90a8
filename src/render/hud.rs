//! Screen-space overlay: the background gradient and the head-up display (readouts, pressure and
//! stroke bars, force colour legend), as coloured pixel-space triangles.

use super::RigView;
use super::font;
use super::rig::{BIG_FORCE_M_PER_N, SMALL_FORCE_M_PER_N, STROKE_MAX, palette};
use bytemuck::{Pod, Zeroable};

/// One overlay vertex: pixel position (x right, y down, origin top-left) and sRGB colour with
/// straight alpha.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct OverlayVertex {
    /// Position, px.
    pub pos: [f32; 2],
    /// sRGB colour and alpha, 0..1.
    pub color: [f32; 4],
}

/// Full scale of the pressure bars, Pa (PT001/PT002 range: 25 bar).
pub const PRESSURE_FULL_SCALE_PA: f64 = 25e5;

fn rgba(hex: u32, a: f32) -> [f32; 4] {
    [
        ((hex >> 16) & 0xff) as f32 / 255.0,
        ((hex >> 8) & 0xff) as f32 / 255.0,
        (hex & 0xff) as f32 / 255.0,
        a,
    ]
}

/// Appends pixel-space triangles.
#[derive(Debug, Default)]
pub struct Overlay {
    /// The triangles, three vertices each.
    pub vertices: Vec<OverlayVertex>,
}

impl Overlay {
    /// A rectangle with one colour per corner (top-left, top-right, bottom-right, bottom-left).
    pub fn rect4(&mut self, x: f32, y: f32, w: f32, h: f32, c: [[f32; 4]; 4]) {
        let v = |px: f32, py: f32, color: [f32; 4]| OverlayVertex { pos: [px, py], color };
        let (tl, tr, br, bl) = (
            v(x, y, c[0]),
            v(x + w, y, c[1]),
            v(x + w, y + h, c[2]),
            v(x, y + h, c[3]),
        );
        self.vertices.extend_from_slice(&[tl, bl, br, tl, br, tr]);
    }

    /// A filled rectangle.
    pub fn rect(&mut self, x: f32, y: f32, w: f32, h: f32, color: [f32; 4]) {
        self.rect4(x, y, w, h, [color; 4]);
    }

    /// A line of text at `(x, y)` (top-left) with font pixels `scale` screen pixels wide.
    pub fn text(&mut self, x: f32, y: f32, scale: f32, text: &str, color: [f32; 4]) {
        font::for_each_run(text, |fx, fy, w, h| {
            self.rect(
                x + fx as f32 * scale,
                y + fy as f32 * scale,
                w as f32 * scale,
                h as f32 * scale,
                color,
            );
        });
    }

    /// A horizontal bar: frame, filled fraction `frac` (clamped to 0..1).
    pub fn bar(&mut self, x: f32, y: f32, w: f32, h: f32, frac: f32, color: [f32; 4]) {
        self.rect(x, y, w, h, rgba(0x0d1014, 0.85));
        let f = if frac.is_finite() { frac.clamp(0.0, 1.0) } else { 0.0 };
        self.rect(x + 1.0, y + 1.0, (w - 2.0) * f, h - 2.0, color);
    }
}

/// Vertical background gradient filling the viewport (drawn before the 3D scene).
pub fn background(width: u32, height: u32) -> Vec<OverlayVertex> {
    let mut o = Overlay::default();
    let (w, h) = (width as f32, height as f32);
    let top = rgba(0x3a4656, 1.0);
    let bottom = rgba(0x14181e, 1.0);
    o.rect4(0.0, 0.0, w, h, [top, top, bottom, bottom]);
    o.vertices
}

/// Font scale (screen pixels per font pixel) for a viewport height.
pub fn font_scale(height: u32) -> f32 {
    (height / 320).max(1) as f32
}

fn signed(v: f64, decimals: usize) -> String {
    let v = if v.abs() < 0.5 * 10f64.powi(-(decimals as i32)) {
        0.0
    } else {
        v
    };
    format!("{v:+.decimals$}")
}

/// Below this viewport height the HUD shows only time, stroke, oil pressure, hookload and the
/// seal state, so it leaves the rig visible in small images.
pub const COMPACT_BELOW_PX: u32 = 400;

/// Sizes of the HUD panel for a viewport height.
struct Layout {
    sc: f32,
    line: f32,
    pad: f32,
    bar_w: f32,
    text_cols: f32,
    rows: usize,
}

impl Layout {
    fn new(height: u32) -> Self {
        let sc = font_scale(height);
        let compact = height < COMPACT_BELOW_PX;
        Self {
            sc,
            line: 10.0 * sc,
            pad: 4.0 * sc,
            bar_w: if compact { 30.0 } else { 44.0 } * sc,
            text_cols: if compact { 15.0 } else { 17.0 },
            rows: if compact { 5 } else { 12 },
        }
    }

    /// `(x, y, w, h)` of the panel.
    fn panel(&self) -> (f32, f32, f32, f32) {
        let w = self.pad * 3.0 + 9.0 * self.sc + self.text_cols * font::ADVANCE as f32 * self.sc + self.bar_w;
        let h = self.pad * 2.0 + self.rows as f32 * self.line - 3.0 * self.sc;
        (self.pad, self.pad, w, h)
    }
}

/// One HUD row: text, colour swatch, bar (fraction, colour).
type Row = (String, Option<u32>, Option<(f32, [f32; 4])>);

fn rows(view: &RigView, compact: bool) -> Vec<Row> {
    let stroke_frac = (view.stroke_m / STROKE_MAX as f64) as f32;
    let p_frac = |p: f64| (p / PRESSURE_FULL_SCALE_PA) as f32;
    let kn = |n: f64| format!("{} KN", signed(n / 1000.0, 2));
    let seal = if view.stuck {
        ("STUCK", palette::SEAL_STUCK)
    } else {
        ("SLIDING", palette::SEAL_SLIDING)
    };
    let time = (format!("T {:.2} S", view.time_s), None, None);
    let stroke = (
        format!("STROKE {:.3} M", view.stroke_m),
        None,
        Some((stroke_frac, rgba(palette::CROWN_BLOCK, 1.0))),
    );
    let p_oil = (
        format!("P OIL {:.2} BAR", view.p_fluid_pa / 1e5),
        None,
        Some((p_frac(view.p_fluid_pa), rgba(0xe69138, 1.0))),
    );
    let hook = (format!("HOOK {}", kn(view.hook_n)), Some(palette::HOOK), None);
    let seal = (format!("SEAL {}", seal.0), Some(seal.1), None);
    if compact {
        return vec![time, stroke, p_oil, hook, seal];
    }
    vec![
        time,
        (format!("HEAVE {} M", signed(view.heave_m, 3)), None, None),
        (
            format!(
                "R/P {}/{} DEG",
                signed(view.roll_rad.to_degrees(), 1),
                signed(view.pitch_rad.to_degrees(), 1)
            ),
            None,
            None,
        ),
        stroke,
        (format!("CROWN {:.3} M", view.crown_m), None, None),
        (
            format!("P AIR {:.2} BAR", view.p_air_pa / 1e5),
            None,
            Some((p_frac(view.p_air_pa), rgba(0x6fa8dc, 1.0))),
        ),
        p_oil,
        (format!("LIFT {}", kn(view.lift_n)), Some(palette::LIFT), None),
        (format!("FRIC {}", kn(view.friction_n)), Some(palette::FRICTION), None),
        seal,
        (format!("RACK {}", kn(view.rack_n)), Some(palette::RACK), None),
        hook,
    ]
}

/// The head-up display for one frame (drawn after the 3D scene).
pub fn build_hud(view: &RigView, width: u32, height: u32) -> Vec<OverlayVertex> {
    let mut o = Overlay::default();
    let lay = Layout::new(height);
    let (sc, pad, line) = (lay.sc, lay.pad, lay.line);
    let white = rgba(0xe8ecf0, 1.0);
    let dim = rgba(0x9aa3ad, 1.0);
    let rows = rows(view, height < COMPACT_BELOW_PX);
    let (x0, y0, panel_w, panel_h) = lay.panel();
    o.rect(x0, y0, panel_w, panel_h, rgba(0x0d1014, 0.62));
    for (i, (text, swatch, bar)) in rows.iter().enumerate() {
        let y = y0 + pad + i as f32 * line;
        let tx = x0 + pad + 9.0 * sc;
        if let Some(hex) = swatch {
            o.rect(x0 + pad, y, 7.0 * sc, 7.0 * sc, rgba(*hex, 1.0));
        }
        o.text(tx, y, sc, text, if i == 0 { dim } else { white });
        if let Some((frac, color)) = bar {
            let bx = x0 + panel_w - pad - lay.bar_w;
            o.bar(bx, y + sc, lay.bar_w, 5.0 * sc, *frac, *color);
        }
    }
    // Arrow scale legend along the bottom edge.
    let legend = format!(
        "ARROWS 1 M = {:.0} KN LIFT,HOOK  {:.0} KN FRIC,RACK",
        1.0 / BIG_FORCE_M_PER_N / 1000.0,
        1.0 / SMALL_FORCE_M_PER_N / 1000.0
    );
    let lw = font::text_width(&legend) as f32 * sc;
    let ly = height as f32 - pad - 7.0 * sc;
    if lw + 2.0 * pad <= width as f32 {
        o.rect(0.0, ly - pad, lw + 2.0 * pad, 7.0 * sc + 2.0 * pad, rgba(0x0d1014, 0.5));
        o.text(pad, ly, sc, &legend, dim);
    }
    o.vertices
}

/// Pixel rectangle `(x, y, w, h)` covered by the HUD panel at the top-left for a viewport
/// height (tests keep the objects they look for out of it).
pub fn hud_panel_rect(height: u32) -> (f32, f32, f32, f32) {
    Layout::new(height).panel()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_fit_the_panel_and_compact_mode_is_small() {
        for (h, n) in [(240, 5), (720, 12)] {
            let view = RigView::default();
            let lay = Layout::new(h);
            let r = rows(&view, h < COMPACT_BELOW_PX);
            assert_eq!(r.len(), n);
            assert_eq!(lay.rows, n);
            for (text, _, bar) in &r {
                let cols = text.chars().count() as f32;
                let room = if bar.is_some() {
                    lay.text_cols
                } else {
                    lay.text_cols + (lay.bar_w + lay.pad) / (font::ADVANCE as f32 * lay.sc)
                };
                assert!(cols <= room + 0.5, "{text:?} does not fit at height {h}");
            }
        }
        // The compact panel leaves the middle of a 320×240 image free.
        let (x, _, w, h) = hud_panel_rect(240);
        assert!(x + w < 150.0 && h < 70.0, "{w}×{h}");
    }
}
