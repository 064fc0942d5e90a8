//! `crowntwin render SCENE --time T --out FILE.png` and `crowntwin run SCENE --frames DIR --fps N`
//!: off-screen renders of a scene through the CLI, checked for meaning — the
//! crown block is drawn where the simulated stroke and heave put it, at two different times.
//!
//! Needs a software renderer (Mesa llvmpipe on GL is on a fresh machine).

#![cfg(feature = "render")]

mod common;
use common::root;
use crowntwin::render::rig::crown_block_centre;
use crowntwin::render::{OrbitCamera, playback};
use crowntwin::scene::Scene;
use std::path::Path;
use std::process::Command;

const W: u32 = 640;
const H: u32 = 480;

/// A copy of a thesis scene, shortened to `duration` seconds.
fn short_scene(dir: &Path, duration: f64) -> std::path::PathBuf {
    let text = std::fs::read_to_string(root().join("scenes/thesis/follow_wave3_6bar_steel.toml"))
        .unwrap()
        .replace(
            "../models/thesis.toml",
            root().join("scenes/models/thesis.toml").to_str().unwrap(),
        );
    let text = text
        .lines()
        .map(|l| {
            if l.starts_with("duration_s") {
                format!("duration_s = {duration}")
            } else {
                l.to_string()
            }
        })
        .collect::<Vec<_>>()
        .join("\n");
    let path = dir.join("short.toml");
    std::fs::write(&path, text).unwrap();
    path
}

fn decode(path: &Path) -> (u32, u32, Vec<u8>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut reader = dec.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let info = reader.next_frame(&mut buf).unwrap();
    buf.truncate(info.buffer_size());
    // As RGB, whatever the file's colour type (the renderer writes opaque RGB).
    let rgb = match info.color_type {
        png::ColorType::Rgb => buf,
        png::ColorType::Rgba => buf.chunks(4).flat_map(|p| [p[0], p[1], p[2]]).collect(),
        other => panic!("unexpected PNG colour type {other:?}"),
    };
    (info.width, info.height, rgb)
}

/// Centroid of the crown block's yellow (sRGB f2b705 under any light) pixels, right of the
/// head-up display panel.
fn crown_centroid((w, h, px): &(u32, u32, Vec<u8>)) -> Option<(f64, f64)> {
    let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
    for y in 0..*h {
        for x in (w / 4)..*w {
            let i = 3 * (y * w + x) as usize;
            let (r, g, b) = (px[i] as f32, px[i + 1] as f32, px[i + 2] as f32);
            if r > 90.0 && g > 0.55 * r && g < 0.92 * r && b < 0.3 * r {
                sx += x as f64 + 0.5;
                sy += y as f64 + 0.5;
                n += 1;
            }
        }
    }
    (n > 50).then(|| (sx / n as f64, sy / n as f64))
}

fn crowntwin(args: &[&str]) -> std::process::Output {
    let out = Command::new(env!("CARGO_BIN_EXE_crowntwin"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "crowntwin {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

#[test]
fn render_draws_the_crown_block_where_the_simulation_puts_it() {
    let dir = tempfile::tempdir().unwrap();
    let scene_path = short_scene(dir.path(), 20.0);
    // The same scene in-process: where the crown block must be drawn at each time.
    let scene = Scene::load(&scene_path).unwrap();
    let run = crowntwin::headless::try_run(&scene, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let cam = OrbitCamera::default();
    let mut rows = Vec::new();
    for t in ["12.0", "15.5"] {
        let png = dir.path().join(format!("t{t}.png"));
        crowntwin(&[
            "render",
            scene_path.to_str().unwrap(),
            "--time",
            t,
            "--out",
            png.to_str().unwrap(),
            "--size",
            &format!("{W}x{H}"),
        ]);
        let img = decode(&png);
        assert_eq!((img.0, img.1), (W, H));
        let (cx, cy) = crown_centroid(&img).expect("no crown block in the picture");
        let view = playback::view_at(&run.log, Some(&run.truth), t.parse().unwrap());
        let expect = cam.project(crown_block_centre(&view), W, H).unwrap();
        eprintln!(
            "t = {t} s: heave {:.3} m, stroke {:.3} m; crown block drawn at ({cx:.1}, {cy:.1}) px, expected ({:.1}, {:.1})",
            view.heave_m, view.stroke_m, expect.x, expect.y
        );
        assert!(
            (cx - expect.x as f64).abs() < 8.0 && (cy - expect.y as f64).abs() < 8.0,
            "t = {t}: crown block at ({cx:.1}, {cy:.1}), expected ({}, {})",
            expect.x,
            expect.y
        );
        rows.push((view.heave_m + view.stroke_m, img.2));
    }
    assert_ne!(rows[0].1, rows[1].1, "the two times render the same picture");
}

#[test]
fn run_writes_a_frame_sequence_and_render_rejects_bad_arguments() {
    let dir = tempfile::tempdir().unwrap();
    let scene_path = short_scene(dir.path(), 2.0);
    let frames = dir.path().join("frames");
    crowntwin(&[
        "run",
        scene_path.to_str().unwrap(),
        "--out",
        dir.path().join("out").to_str().unwrap(),
        "--frames",
        frames.to_str().unwrap(),
        "--fps",
        "5",
        "--size",
        "320x240",
    ]);
    let mut names: Vec<_> = std::fs::read_dir(&frames)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    // 2 s of log at 5 frames per second: frames at 0, 0.2, ..., up to the last sample.
    assert!((10..=11).contains(&names.len()), "{names:?}");
    assert_eq!(names[0], "frame_00000.png");
    for n in &names {
        let (w, h, _) = decode(&frames.join(n));
        assert_eq!((w, h), (320, 240), "{n}");
    }
    // Bad arguments: a clear error, no file, no panic.
    let bad = |args: &[&str], says: &str| {
        let out = Command::new(env!("CARGO_BIN_EXE_crowntwin"))
            .args(args)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success() && err.contains(says), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    };
    let png = dir.path().join("never.png");
    let (s, p) = (scene_path.to_str().unwrap(), png.to_str().unwrap());
    bad(&["render", s, "--time", "5", "--out", p], "the scene lasts 2 s");
    bad(&["render", s, "--time=-1", "--out", p], "--time");
    bad(&["render", s, "--out", p, "--size", "12"], "--size 12");
    bad(&["render", "no/such/scene.toml", "--out", p], "no/such/scene.toml");
    assert!(!png.exists());
    let out = dir.path().join("out2");
    bad(
        &[
            "run",
            s,
            "--out",
            out.to_str().unwrap(),
            "--frames",
            frames.to_str().unwrap(),
            "--fps",
            "0",
        ],
        "--fps",
    );
}
