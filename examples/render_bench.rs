//! Frame time of the off-screen renderer with readback, for a few option sets.
//!
//! `cargo run --example render_bench -- [frames] [width] [height]`

use crowntwin::render::{OffscreenRenderer, OrbitCamera, RenderOptions, RigView};
use std::time::Instant;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let frames: u32 = args.next().and_then(|s| s.parse().ok()).unwrap_or(30);
    let w: u32 = args.next().and_then(|s| s.parse().ok()).unwrap_or(1280);
    let h: u32 = args.next().and_then(|s| s.parse().ok()).unwrap_or(720);
    println!("CPU scene + HUD build: {:.3} ms/frame", cpu_only(200));
    for samples in [4, 1] {
        let mut r = OffscreenRenderer::with_sample_count(samples)?;
        for (name, opts) in [
            ("all", RenderOptions::default()),
            (
                "no hud",
                RenderOptions {
                    show_hud: false,
                    ..RenderOptions::default()
                },
            ),
            (
                "no hud, no background",
                RenderOptions {
                    show_hud: false,
                    show_background: false,
                    ..RenderOptions::default()
                },
            ),
            (
                "empty view (clear+readback)",
                RenderOptions {
                    show_hud: false,
                    show_background: false,
                    ..RenderOptions::default()
                },
            ),
        ] {
            r.set_options(opts);
            let mut cam = OrbitCamera::default();
            if name.starts_with("empty") {
                cam = OrbitCamera::side_view(glam::Vec3::new(0.0, 0.0, 500.0), 10.0);
            }
            r.render_rgba(&RigView::default(), &cam, w, h)?;
            let t = Instant::now();
            for i in 0..frames {
                let view = RigView {
                    time_s: i as f64 * 0.02,
                    heave_m: 0.001 * i as f64,
                    ..RigView::default()
                };
                r.render_rgba(&view, &cam, w, h)?;
            }
            let ms = t.elapsed().as_secs_f64() * 1e3 / frames as f64;
            println!(
                "{:?} x{} {name:<24} {ms:7.2} ms/frame",
                r.adapter_info().backend,
                r.sample_count()
            );
        }
    }
    Ok(())
}

/// CPU cost of building one frame's geometry and HUD (no GPU).
#[allow(dead_code)]
fn cpu_only(frames: u32) -> f64 {
    let t = Instant::now();
    let mut n = 0;
    for i in 0..frames {
        let view = RigView {
            time_s: i as f64 * 0.02,
            ..RigView::default()
        };
        n += crowntwin::render::rig::build_scene(&view).len();
        n += crowntwin::render::hud::build_hud(&view, 1280, 720).len();
    }
    std::hint::black_box(n);
    t.elapsed().as_secs_f64() * 1e3 / frames as f64
}
