//! Renders the rig to PNG files (default view, side view) and prints the adapter used.
//!
//! `cargo run --example render_rig -- [out_dir] [width] [height]`

use crowntwin::render::{OffscreenRenderer, OrbitCamera, RigView};
use glam::Vec3;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = std::path::PathBuf::from(args.next().unwrap_or_else(|| ".".into()));
    let w: u32 = args.next().and_then(|s| s.parse().ok()).unwrap_or(1280);
    let h: u32 = args.next().and_then(|s| s.parse().ok()).unwrap_or(720);
    let mut r = OffscreenRenderer::new()?;
    println!("adapter: {:?}, samples {}", r.adapter_info(), r.sample_count());
    let view = RigView {
        heave_m: 0.12,
        roll_rad: 0.02,
        pitch_rad: -0.015,
        stroke_m: 0.62,
        lift_n: 4200.0,
        friction_n: 350.0,
        rack_n: 560.0,
        hook_n: 2600.0,
        stuck: false,
        time_s: 12.5,
        ..RigView::default()
    };
    std::fs::create_dir_all(&out)?;
    std::fs::write(
        out.join("rig_default.png"),
        r.render_png(&view, &OrbitCamera::default(), w, h)?,
    )?;
    let side = OrbitCamera::side_view(Vec3::new(0.0, 0.0, 1.6), 9.5);
    std::fs::write(
        out.join("rig_side.png"),
        r.render_png(&RigView { stuck: true, ..view }, &side, w, h)?,
    )?;
    let top = OrbitCamera {
        yaw_rad: 0.5,
        pitch_rad: 0.5,
        distance_m: 4.0,
        target: Vec3::new(0.0, 0.0, 3.6),
        ..OrbitCamera::default()
    };
    std::fs::write(out.join("rig_top.png"), r.render_png(&view, &top, w, h)?)?;
    // Platform at its extremes (heave ±0.26 m of wave 2, with roll and pitch) to check the legs.
    for (name, heave, roll, pitch) in [("low", -0.26, 0.08, -0.06), ("high", 0.26, -0.08, 0.06)] {
        let v = RigView {
            heave_m: heave,
            roll_rad: roll,
            pitch_rad: pitch,
            ..view
        };
        let cam = OrbitCamera {
            target: Vec3::new(0.0, 0.0, 0.3),
            distance_m: 5.5,
            pitch_rad: 0.12,
            ..OrbitCamera::default()
        };
        std::fs::write(
            out.join(format!("rig_platform_{name}.png")),
            r.render_png(&v, &cam, w, h)?,
        )?;
    }
    println!("wrote {}", out.display());
    Ok(())
}
