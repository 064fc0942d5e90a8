//! Pixel tests of the off-screen renderer on whatever adapter wgpu finds (Mesa llvmpipe via GL,
//! or lavapipe via Vulkan after `apt-get install -y mesa-vulkan-drivers libvulkan1`).
//!
//! They check meaning, not snapshots: the crown block is where the stroke puts it (by the
//! pinhole projection, computed here independently of the renderer's camera code), the picture
//! follows the platform, a force arrow's length is proportional to its force, the seal tint shows
//! the friction state.
//!
//! Without any adapter these tests FAIL, unless `CROWNTWIN_SKIP_GPU_TESTS=1` is set.

#![cfg(feature = "render")]

use crowntwin::render::hud::hud_panel_rect;
use crowntwin::render::rig::{BIG_FORCE_M_PER_N, CROWN_BASE_Z, CROWN_HALF, CROWN_HEIGHT, hook_point_local};
use crowntwin::render::{OffscreenRenderer, OrbitCamera, RgbaImage, RigView};
use glam::Vec3;

const W: u32 = 320;
const H: u32 = 240;

fn renderer() -> Option<OffscreenRenderer> {
    match OffscreenRenderer::new() {
        Ok(r) => {
            eprintln!(
                "render test adapter: {} ({:?})",
                r.adapter_info().name,
                r.adapter_info().backend
            );
            Some(r)
        }
        Err(e) if std::env::var("CROWNTWIN_SKIP_GPU_TESTS").is_ok_and(|v| v == "1") => {
            eprintln!("SKIPPED: no GPU adapter ({e}); CROWNTWIN_SKIP_GPU_TESTS=1");
            None
        }
        Err(e) => panic!(
            "no GPU adapter for the render tests: {e}\n\
             Mesa's llvmpipe (GL) or lavapipe (Vulkan: apt-get install -y mesa-vulkan-drivers libvulkan1) \
             is enough. Set CROWNTWIN_SKIP_GPU_TESTS=1 to skip these tests."
        ),
    }
}

fn render(r: &mut OffscreenRenderer, view: &RigView, cam: &OrbitCamera) -> RgbaImage {
    r.render_rgba(view, cam, W, H)
        .unwrap_or_else(|e| panic!("render failed: {e}"))
}

/// Pixels outside the head-up display panel for which `pred(r, g, b)` holds.
fn find(img: &RgbaImage, pred: impl Fn(f32, f32, f32) -> bool) -> Vec<(u32, u32)> {
    let (hx, hy, hw, hh) = hud_panel_rect(img.height);
    let mut out = Vec::new();
    for y in 0..img.height {
        for x in 0..img.width {
            let in_hud = (x as f32) < hx + hw && (y as f32) < hy + hh;
            // The arrow-scale legend runs along the bottom edge.
            let in_legend = y + 24 > img.height;
            if in_hud || in_legend {
                continue;
            }
            if let Some([r, g, b, _]) = img.pixel(x, y)
                && pred(r as f32, g as f32, b as f32)
            {
                out.push((x, y));
            }
        }
    }
    out
}

/// The crown block's yellow (sRGB f2b705 under any light): strong red, green ≈ 0.75 red,
/// almost no blue.
fn is_crown_yellow(r: f32, g: f32, b: f32) -> bool {
    r > 90.0 && g > 0.55 * r && g < 0.92 * r && b < 0.3 * r
}

/// The hookload arrow's magenta (sRGB e040fb): red and blue high, green low.
fn is_hook_magenta(r: f32, g: f32, b: f32) -> bool {
    r > 80.0 && b > 80.0 && g < 0.55 * r.min(b) && (r - b).abs() < 0.45 * r.max(b)
}

fn is_seal_red(r: f32, g: f32, b: f32) -> bool {
    r > 110.0 && g < 0.35 * r && b < 0.35 * r
}

fn is_seal_green(r: f32, g: f32, b: f32) -> bool {
    g > 110.0 && r < 0.45 * g && b < 0.6 * g
}

fn centroid(px: &[(u32, u32)]) -> (f64, f64) {
    let n = px.len().max(1) as f64;
    let sx: f64 = px.iter().map(|p| p.0 as f64 + 0.5).sum();
    let sy: f64 = px.iter().map(|p| p.1 as f64 + 0.5).sum();
    (sx / n, sy / n)
}

/// Pinhole model of a yaw = 0, pitch = 0 camera (eye on the −y side looking along +y): image row
/// of a point at height `z` on a plane `depth` metres in front of the eye.
fn pinhole_row(cam: &OrbitCamera, z: f32, depth: f32) -> f64 {
    let f_px = (H as f64 / 2.0) / (cam.fov_y_rad as f64 / 2.0).tan();
    H as f64 / 2.0 - f_px * (z - cam.target.z) as f64 / depth as f64
}

/// Side view with the rig right of the HUD panel.
fn side_camera(target_z: f32, distance: f32) -> OrbitCamera {
    OrbitCamera::side_view(Vec3::new(-1.1, 0.0, target_z), distance)
}

#[test]
fn crown_block_is_where_the_stroke_says() {
    let Some(mut r) = renderer() else { return };
    let cam = side_camera(2.75, 7.0);
    // The crown block's front face (y = −half depth) faces the camera squarely.
    let depth = cam.distance_m - CROWN_HALF.1;
    let mut rows = Vec::new();
    for s in [0.3f32, 0.7] {
        let view = RigView {
            stroke_m: s as f64,
            lift_n: 4000.0,
            rack_n: 500.0,
            ..RigView::default()
        };
        let img = render(&mut r, &view, &cam);
        let px = find(&img, is_crown_yellow);
        // The face is 0.8 m × 0.26 m: about 39 × 12 px at this distance.
        assert!(px.len() > 250, "crown block not found at stroke {s}: {} px", px.len());
        let (cx, cy) = centroid(&px);
        // Heave 0: the crown block's centre is at CROWN_BASE_Z + s + h/2 in the lab frame.
        let expect_row = pinhole_row(&cam, CROWN_BASE_Z + s + 0.5 * CROWN_HEIGHT, depth);
        assert!(
            (cy - expect_row).abs() < 1.5,
            "stroke {s}: centroid row {cy:.2}, pinhole says {expect_row:.2}"
        );
        // Its centre line x = 0 sits target.x to the right of the image centre.
        let f_px = (H as f64 / 2.0) / (cam.fov_y_rad as f64 / 2.0).tan();
        let expect_col = W as f64 / 2.0 + f_px * (0.0 - cam.target.x) as f64 / depth as f64;
        assert!(
            (cx - expect_col).abs() < 1.5,
            "stroke {s}: centroid column {cx:.2}, expected {expect_col:.2}"
        );
        eprintln!(
            "stroke {s}: {} px, centroid ({cx:.2}, {cy:.2}), pinhole ({expect_col:.2}, {expect_row:.2})",
            px.len()
        );
        rows.push(cy);
    }
    // 0.4 m of stroke moves the block up by f·0.4/depth pixels.
    let f_px = (H as f64 / 2.0) / (cam.fov_y_rad as f64 / 2.0).tan();
    let expect_shift = f_px * 0.4 / depth as f64;
    let shift = rows[0] - rows[1];
    eprintln!("stroke 0.3 → 0.7: moved up {shift:.3} px, expected {expect_shift:.3} px");
    assert!(
        (shift - expect_shift).abs() < 1.0,
        "moved up {shift:.2} px, expected {expect_shift:.2} px"
    );
}

#[test]
fn picture_follows_time_and_heave_and_is_deterministic() {
    let Some(mut r) = renderer() else { return };
    let cam = side_camera(2.2, 8.0);
    let a = RigView::default();
    let b = RigView {
        heave_m: 0.15,
        time_s: 2.5,
        stroke_m: 0.42,
        ..RigView::default()
    };
    let img_a = render(&mut r, &a, &cam);
    let img_a2 = render(&mut r, &a, &cam);
    let img_b = render(&mut r, &b, &cam);
    assert_eq!(img_a, img_a2, "same input must give the same image");
    let differing = img_a
        .pixels
        .chunks_exact(4)
        .zip(img_b.pixels.chunks_exact(4))
        .filter(|(p, q)| p.iter().zip(q.iter()).any(|(x, y)| x.abs_diff(*y) > 8))
        .count();
    assert!(differing > (W * H / 50) as usize, "only {differing} pixels changed");
    // The crown block moves with the platform: up by heave + Δstroke = 0.15 − 0.08 m.
    let ya = centroid(&find(&img_a, is_crown_yellow)).1;
    let yb = centroid(&find(&img_b, is_crown_yellow)).1;
    let depth = cam.distance_m - CROWN_HALF.1;
    let f_px = (H as f64 / 2.0) / (cam.fov_y_rad as f64 / 2.0).tan();
    let expect = f_px * 0.07 / depth as f64;
    eprintln!(
        "{differing} px changed; crown block moved {:.3} px, expected {expect:.3}",
        ya - yb
    );
    assert!(
        ((ya - yb) - expect).abs() < 1.0,
        "moved {:.2} px, expected {expect:.2}",
        ya - yb
    );
}

#[test]
fn force_arrow_length_is_proportional_to_force() {
    let Some(mut r) = renderer() else { return };
    let hook_z = hook_point_local(0.5).z;
    let cam = side_camera(hook_z - 0.4, 4.5);
    let mut extents = Vec::new();
    for hook_n in [1500.0f64, 3000.0] {
        let view = RigView {
            hook_n,
            ..RigView::default()
        };
        let img = render(&mut r, &view, &cam);
        let px = find(&img, is_hook_magenta);
        assert!(!px.is_empty(), "no hookload arrow at {hook_n} N");
        let top = px.iter().map(|p| p.1).min().unwrap_or(0);
        let bottom = px.iter().map(|p| p.1).max().unwrap_or(0);
        let extent = (bottom - top + 1) as f64;
        // Arrow length = F × 1 m / 5 kN, vertical (the string hangs straight at zero roll/pitch),
        // at the string's depth (y = 0).
        let len = (hook_n as f32 * BIG_FORCE_M_PER_N) as f64;
        let f_px = (H as f64 / 2.0) / (cam.fov_y_rad as f64 / 2.0).tan();
        let expect = f_px * len / cam.distance_m as f64;
        assert!(
            (extent - expect).abs() < 0.08 * expect + 2.0,
            "{hook_n} N: arrow {extent} px, expected {expect:.1} px"
        );
        eprintln!("{hook_n} N: arrow {extent} px, expected {expect:.2} px");
        extents.push(extent);
    }
    // Doubling the force doubles the length; the difference of the two extents is free of the
    // constant loss at the thin cone tip and must be the 1500 N step exactly.
    let ratio = extents[1] / extents[0];
    assert!(
        (ratio - 2.0).abs() < 0.2,
        "doubling the force scaled the arrow by {ratio:.3}"
    );
    let f_px = (H as f64 / 2.0) / (cam.fov_y_rad as f64 / 2.0).tan();
    let step = f_px * (1500.0 * BIG_FORCE_M_PER_N) as f64 / cam.distance_m as f64;
    let grew = extents[1] - extents[0];
    assert!(
        (grew - step).abs() < 1.5,
        "arrow grew by {grew} px, expected {step:.2} px"
    );

    // A negative hookload (compression) flips the arrow above the hook.
    let img = render(
        &mut r,
        &RigView {
            hook_n: -1500.0,
            ..RigView::default()
        },
        &cam,
    );
    let px = find(&img, is_hook_magenta);
    let hook_row = pinhole_row(&cam, hook_z, cam.distance_m);
    let below = px.iter().filter(|p| p.1 as f64 > hook_row + 2.0).count();
    assert!(
        !px.is_empty() && below * 10 < px.len(),
        "compression arrow should point up from the hook"
    );
}

#[test]
fn seal_tint_shows_the_friction_state() {
    let Some(mut r) = renderer() else { return };
    // Close to the glands on top of the main cylinders; no friction arrow (it is red too).
    let cam = OrbitCamera::side_view(Vec3::new(-0.6, 0.0, 2.0), 3.0);
    let base = RigView {
        friction_n: 0.0,
        lift_n: 0.0,
        rack_n: 0.0,
        ..RigView::default()
    };
    let stuck = render(&mut r, &RigView { stuck: true, ..base }, &cam);
    let sliding = render(&mut r, &RigView { stuck: false, ..base }, &cam);
    let (red_stuck, green_stuck) = (find(&stuck, is_seal_red).len(), find(&stuck, is_seal_green).len());
    let (red_slide, green_slide) = (find(&sliding, is_seal_red).len(), find(&sliding, is_seal_green).len());
    eprintln!("stuck: {red_stuck} red / {green_stuck} green px; sliding: {red_slide} red / {green_slide} green px");
    assert!(
        red_stuck > 40 && red_stuck > 10 * red_slide.max(1),
        "stuck: {red_stuck} red px, sliding: {red_slide}"
    );
    assert!(
        green_slide > 40 && green_slide > 10 * green_stuck.max(1),
        "sliding: {green_slide} green px, stuck: {green_stuck}"
    );
}

#[test]
fn non_finite_input_renders_without_panic() {
    let Some(mut r) = renderer() else { return };
    let cam = OrbitCamera::default();
    for x in [f64::NAN, f64::INFINITY, 1e30] {
        let v = RigView {
            heave_m: x,
            stroke_m: x,
            hook_n: x,
            lift_n: x,
            roll_rad: x,
            ..RigView::default()
        };
        // Either a picture or an error, never a panic; the next frame must be fine again.
        let _ = r.render_rgba(&v, &cam, 64, 48);
        let ok = r.render_rgba(&RigView::default(), &cam, 64, 48);
        assert!(ok.is_ok(), "renderer broken after non-finite input: {ok:?}");
    }
    // Zero and absurd sizes are errors, not panics.
    assert!(r.render_rgba(&RigView::default(), &cam, 0, 10).is_err());
    assert!(r.render_rgba(&RigView::default(), &cam, 1 << 20, 10).is_err());
}

/// Frame time at 1280×720 with readback: `cargo test --test render_pixels -- --ignored --nocapture`.
#[test]
#[ignore = "benchmark; run explicitly"]
fn bench_1280x720_with_readback() {
    if renderer().is_none() {
        return;
    }
    for samples in [4, 1] {
        let r = crowntwin::render::bench_with_samples(60, 1280, 720, samples)
            .unwrap_or_else(|e| panic!("bench failed: {e}"));
        eprintln!(
            "render bench: {:.2} ms/frame at {}x{} with readback, {} samples, {} ({} frames)",
            r.ms_per_frame, r.width, r.height, r.sample_count, r.adapter, r.frames
        );
        assert!(r.ms_per_frame.is_finite() && r.ms_per_frame > 0.0);
    }
}

/// Writes preview PNGs (three-quarter view, side view, close-up of the top, platform extremes) to
/// `$CROWNTWIN_PREVIEW_DIR` (default: a `crowntwin-preview` folder in the temp dir), to look at:
/// `cargo test --test render_pixels preview -- --ignored --nocapture`.
#[test]
#[ignore = "writes files; run explicitly"]
fn write_preview_pngs() {
    let Some(mut r) = renderer() else { return };
    let out = std::env::var_os("CROWNTWIN_PREVIEW_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| std::env::temp_dir().join("crowntwin-preview"));
    std::fs::create_dir_all(&out).unwrap_or_else(|e| panic!("{}: {e}", out.display()));
    let view = RigView {
        heave_m: 0.12,
        roll_rad: 0.02,
        pitch_rad: -0.015,
        stroke_m: 0.62,
        lift_n: 4200.0,
        friction_n: 350.0,
        rack_n: 560.0,
        hook_n: 2600.0,
        time_s: 12.5,
        ..RigView::default()
    };
    let top = OrbitCamera {
        yaw_rad: 0.5,
        pitch_rad: 0.5,
        distance_m: 4.0,
        target: Vec3::new(0.0, 0.0, 3.6),
        ..OrbitCamera::default()
    };
    let platform = OrbitCamera {
        target: Vec3::new(0.0, 0.0, 0.1),
        distance_m: 5.5,
        pitch_rad: 0.12,
        ..OrbitCamera::default()
    };
    let shots = [
        ("rig_default", view, OrbitCamera::default()),
        (
            "rig_side_stuck",
            RigView { stuck: true, ..view },
            OrbitCamera::side_view(Vec3::new(0.0, 0.0, 1.6), 10.5),
        ),
        ("rig_top", view, top),
        (
            "rig_platform_low",
            RigView {
                heave_m: -0.26,
                roll_rad: 0.08,
                pitch_rad: -0.06,
                ..view
            },
            platform,
        ),
        (
            "rig_platform_high",
            RigView {
                heave_m: 0.26,
                roll_rad: -0.08,
                pitch_rad: 0.06,
                ..view
            },
            platform,
        ),
    ];
    for (name, v, cam) in shots {
        let png = r
            .render_png(&v, &cam, 1280, 720)
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let path = out.join(format!("{name}.png"));
        std::fs::write(&path, png).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        eprintln!("wrote {}", path.display());
    }
}
