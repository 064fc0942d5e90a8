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
        let (tl, tr, br, bl) = (v(x, y, c[0]), v(x + w, y, c[1]), v(x + w, y + h, c[2]), v(x, y + h, c[3]));
        self.vertices.extend_from_slice(&[tl, bl, br, tl, br, tr]);
    }

    /// A filled rectangle.
    pub fn rect(&mut self, x: f32, y: f32, w: f32, h: f32, color: [f32; 4]) {
        self.rect4(x, y, w, h, [color; 4]);
    }

    /// A line of text at `(x, y)` (top-left) with font pixels `scale` screen pixels wide.
    pub fn text(&mut self, x: f32, y: f32, scale: f32, text: &str, color: [f32; 4]) {
        font::for_each_run(text, |fx, fy, w, h| {
            self.rect(x + fx as f32 * scale, y + fy as f32 * scale, w as f32 * scale, h as f32 * scale, color);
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
    let v = if v.abs() < 0.5 * 10f64.powi(-(decimals as i32)) { 0.0 } else { v };
    format!("{v:+.decimals$}")
}

/// The head-up display for one frame (drawn after the 3D scene).
pub fn build_hud(view: &RigView, width: u32, height: u32) -> Vec<OverlayVertex> {
    let mut o = Overlay::default();
    let sc = font_scale(height);
    let line = 10.0 * sc;
    let pad = 4.0 * sc;
    let white = rgba(0xe8ecf0, 1.0);
    let dim = rgba(0x9aa3ad, 1.0);
    let bar_w = 44.0 * sc;
    let bar_h = 5.0 * sc;
    let text_cols = 17.0;
    let panel_w = pad * 3.0 + text_cols * font::ADVANCE as f32 * sc + bar_w;

    let stroke_frac = (view.stroke_m / STROKE_MAX as f64) as f32;
    let p_frac = |p: f64| (p / PRESSURE_FULL_SCALE_PA) as f32;
    let kn = |n: f64| format!("{} KN", signed(n / 1000.0, 2));
    let state = if view.stuck { ("STUCK", palette::SEAL_STUCK) } else { ("SLIDING", palette::SEAL_SLIDING) };

    // (text, swatch colour, bar (fraction, colour))
    type Row = (String, Option<u32>, Option<(f32, [f32; 4])>);
    let rows: Vec<Row> = vec![
        (format!("T {:.2} S", view.time_s), None, None),
        (format!("HEAVE {} M", signed(view.heave_m, 3)), None, None),
        (
            format!("R/P {}/{} DEG", signed(view.roll_rad.to_degrees(), 1), signed(view.pitch_rad.to_degrees(), 1)),
            None,
            None,
        ),
        (format!("STROKE {:.3} M", view.stroke_m), None, Some((stroke_frac, rgba(0xf2b705, 1.0)))),
        (format!("CROWN {:.3} M", view.crown_m), None, None),
        (format!("P AIR {:.2} BAR", view.p_air_pa / 1e5), None, Some((p_frac(view.p_air_pa), rgba(0x6fa8dc, 1.0)))),
        (format!("P OIL {:.2} BAR", view.p_fluid_pa / 1e5), None, Some((p_frac(view.p_fluid_pa), rgba(0xe69138, 1.0)))),
        (format!("LIFT {}", kn(view.lift_n)), Some(palette::LIFT), None),
        (format!("FRIC {}", kn(view.friction_n)), Some(palette::FRICTION), None),
        (format!("SEAL {}", state.0), Some(state.1), None),
        (format!("RACK {}", kn(view.rack_n)), Some(palette::RACK), None),
        (format!("HOOK {}", kn(view.hook_n)), Some(palette::HOOK), None),
    ];
    let panel_h = pad * 2.0 + rows.len() as f32 * line - 3.0 * sc;
    let (x0, y0) = (pad, pad);
    o.rect(x0, y0, panel_w, panel_h, rgba(0x0d1014, 0.62));
    for (i, (text, swatch, bar)) in rows.iter().enumerate() {
        let y = y0 + pad + i as f32 * line;
        let tx = x0 + pad + 9.0 * sc;
        if let Some(hex) = swatch {
            o.rect(x0 + pad, y, 7.0 * sc, 7.0 * sc, rgba(*hex, 1.0));
        }
        o.text(tx, y, sc, text, if i == 0 { dim } else { white });
        if let Some((frac, color)) = bar {
            let bx = x0 + panel_w - pad - bar_w;
            o.bar(bx, y + sc, bar_w, bar_h, *frac, *color);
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
/// (tests keep the objects they look for out of it).
pub fn hud_panel_rect(height: u32) -> (f32, f32, f32, f32) {
    let sc = font_scale(height);
    let pad = 4.0 * sc;
    let w = pad * 3.0 + 17.0 * font::ADVANCE as f32 * sc + 44.0 * sc;
    let h = pad * 2.0 + 12.0 * 10.0 * sc - 3.0 * sc;
    (pad, pad, w, h)
}
