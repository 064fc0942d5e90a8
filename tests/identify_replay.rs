//! Identity replay: a log made by crowntwin's own plant and sensors, replayed
//! through the model the run wrote beside it (`model.toml`), without fitting, matches the log
//! to the sensors' noise — on every channel, over the whole log, the held-out part and every
//! regime `compare` reports (near zero and sliding, extending and retracting, each stroke
//! bin, each half) — for thesis scenes on both strings, passive and active, regular waves and
//! JONSWAP seas. The bound is in units of each sensor's noise floor (its noise and its
//! quantisation, `sim::sensors::noise_floor`): a residual of pure sensor noise is 1.0.
//!
//! On the steel rod the bound is not 1.5 × the noise: there the plant is not a function of
//! its log. Inside the PLC's ±5 rpm dead band the drive's friction compensation switches
//! every 2 ms cycle on the speed sensor's noise (§6.4; the rig logs show it: their setpoint in
//! follow mode is eq. 6.1 at the logged, noisy speed, zero inside the band, to the last digit),
//! the log holds one cycle in seven, and on the stiff rod each switch rings the hookload. So
//! the steel tests measure that floor in the same units — the same scene run again with
//! another draw of the sensors' noise, its noise-free outputs taken as a "model" of the first
//! run's log — and bound the replay by [`FLOOR_MULTIPLE`] times it, cell by cell (never
//! below 1.5 × the noise). `-- --nocapture` prints every table.

mod common_rig;

use common_rig::{record, record_with_noise, scene_from, thesis_scene};
use crowntwin::data::channels::{CHANNELS, ix};
use crowntwin::data::csvlog::Log;
use crowntwin::headless;
use crowntwin::identify::fit::FitOptions;
use crowntwin::identify::metrics::{ErrorStats, MetricsOptions, SegmentMetrics, analyse};
use crowntwin::identify::replay::{Experiment, OUT_CHANNELS, Prediction, REPLAY_STEP_S, simulate};
use crowntwin::scene::Scene;
use crowntwin::sim::model::Model;
use crowntwin::sim::sensors::{ENCODER_LSB_M, noise_floor};
use std::collections::BTreeMap;

/// Largest residual RMS allowed, in units of the sensor's noise floor.
const BOUND: f64 = 1.5;

/// On the steel rod: largest residual allowed in units of the plant-vs-plant floor (the RMS
/// of [`FLOOR_DRAWS`] other draws' residuals against the log), cell by cell. Measured 1.08–1.97
/// on six of the seven steel scenes here and 2.22 on wave 3, whose single worst stroke cell moves
/// with any perturbation of the run (docs/replay.md, "Identity replay"). The stroke observer does
/// not run on the rod (`StrokeObserver::useful_for`).
const FLOOR_MULTIPLE: f64 = 3.0;

/// Other draws of the sensors' noise the plant-vs-plant floor is the RMS over.
const FLOOR_DRAWS: u64 = 3;

/// Residual RMS / noise floor of each channel ([`OUT_CHANNELS`] order; None: no samples)
/// in each cell (segment or regime), labelled, the stroke about its segment's bias.
type Cells = Vec<(String, [Option<f64>; 5])>;

/// The cells of a prediction of `exp`; the stroke biases of the segments come back too.
fn cells(model: &Model, exp: &Experiment, pred: &Prediction) -> (Cells, Vec<f64>) {
    let opts = FitOptions::for_model(model);
    let m = analyse(
        std::slice::from_ref(exp),
        std::slice::from_ref(pred),
        &opts,
        &MetricsOptions::default(),
    );
    let stroke = CHANNELS[ix::STROKE].name;
    let mut out = Cells::new();
    let mut biases = Vec::new();
    for seg in ["whole", "heldout"] {
        let s: &SegmentMetrics = m.pooled_segment(seg).unwrap_or_else(|| panic!("no {seg}"));
        let b = s.channels[stroke].bias;
        biases.push(b);
        let row = |ch: &BTreeMap<String, ErrorStats>| -> [Option<f64>; 5] {
            std::array::from_fn(|k| {
                let c = OUT_CHANNELS[k];
                let name = CHANNELS[c].name;
                let e = ch.get(name).filter(|e| e.n > 0)?;
                let rms = if name == stroke {
                    (e.rms * e.rms - 2.0 * b * e.bias + b * b).max(0.0).sqrt()
                } else {
                    e.rms
                };
                Some(rms / noise_floor(c).unwrap_or(f64::NAN))
            })
        };
        out.push((seg.to_string(), row(&s.channels)));
        for r in &s.regimes {
            out.push((format!("{seg} {}", r.name), row(&r.channels)));
        }
    }
    (out, biases)
}

/// Prints cells (and, for each, the allowed figure beside when given).
fn print_cells(title: &str, c: &Cells) {
    println!("{title}");
    println!(
        "  {:<40}{}",
        "",
        OUT_CHANNELS
            .iter()
            .map(|&k| format!("{:>16}", CHANNELS[k].name))
            .collect::<String>()
    );
    for (label, row) in c {
        let line: String = row
            .iter()
            .map(|x| x.map_or(format!("{:>16}", "-"), |x| format!("{x:>16.2}")))
            .collect();
        println!("  {label:<40}{line}");
    }
}

/// Runs a scene as `crowntwin run` does, writes its outputs, reads run.csv and model.toml
/// back: the log and the model that made it.
fn run_and_read(scene: &Scene) -> (Log, Model) {
    let out = headless::try_run(scene, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    let dir = std::env::temp_dir().join(format!(
        "crowntwin-identity-{}-{}",
        scene.file.scene.name,
        std::process::id()
    ));
    headless::write_outputs(scene, &out, &dir).unwrap_or_else(|e| panic!("{e}"));
    let log = crowntwin::data::load_log(&dir.join("run.csv")).unwrap_or_else(|e| panic!("{e}"));
    let model = Model::load(&dir.join("model.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(model, scene.model, "model.toml is the plant that ran");
    let _ = std::fs::remove_dir_all(&dir);
    (log, model)
}

/// The identity replay's cells (drive in the loop and the stroke observer, no fitting). The stroke is taken about its
/// whole-log bias, which is bounded on its own: the 12-bit encoder's step (82 µm) is four
/// times its noise, so the mean of the readings at rest — the replay's starting stroke — is
/// off by up to half a step whichever way the true stroke sits between two steps.
fn identity(log: &Log, model: &Model) -> (Experiment, Cells) {
    let exp = Experiment::from_log_with_drive(log).unwrap_or_else(|e| panic!("{e}"));
    let pred = simulate(model, &exp, exp.t.len(), REPLAY_STEP_S);
    assert!(!pred.diverged && pred.len == exp.t.len());
    let (c, biases) = cells(model, &exp, &pred);
    for b in biases {
        assert!(
            b.abs() <= 0.5 * ENCODER_LSB_M,
            "stroke bias {b} m beyond half an encoder step"
        );
    }
    (exp, c)
}

fn worst(c: &Cells) -> f64 {
    c.iter()
        .flat_map(|(_, r)| r.iter().flatten())
        .fold(0.0, |a, &b| a.max(b))
}

fn check(scene: Scene) {
    let (log, model) = run_and_read(&scene);
    let (_, c) = identity(&log, &model);
    print_cells(
        &format!(
            "\n{} ({} s): residual RMS / sensor noise floor (stroke about its bias)",
            scene.file.scene.name, scene.file.scene.duration_s
        ),
        &c,
    );
    let w = worst(&c);
    println!("  worst {w:.2} × noise");
    assert!(
        w <= BOUND,
        "{}: the identity replay is {w:.2} × the sensors' noise (bound {BOUND})",
        scene.file.scene.name
    );
}

/// The plant-vs-plant floor of a scene's log: the same run with another draw of the sensors'
/// noise (the drive's friction drift and the logger's timing are the scene's), its noise-free
/// outputs at the log's samples taken as the prediction.
fn plant_vs_plant(scene: &Scene, log: &Log, model: &Model) -> Cells {
    let rec = record(scene);
    // (run.csv holds the stamps and values to their decimals.)
    let same =
        |a: &[f64], b: &[f64], tol: f64| a.len() == b.len() && a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol);
    assert!(same(&rec.log.t, &log.t, 1e-9), "the recording is the run: stamps");
    let hook = |l: &Log| l.col(ix::HOOK).map(|c| c.to_vec()).unwrap_or_default();
    assert!(
        same(&hook(&rec.log), &hook(log), 1e-6),
        "the recording is the run: hookload"
    );
    let exp = Experiment::from_log(log).unwrap_or_else(|e| panic!("{e}"));
    // One other draw's residual in a small cell (an 84 mm stroke bin of the held-out 36 s) is
    // itself a noisy figure (on wave 3: 1.41 × the noise in the held-out 0.455–0.539 m cell,
    // 3.82 over the whole log in the same cell): the floor is the RMS over FLOOR_DRAWS draws.
    let mut sum: Vec<(String, [Option<f64>; 5])> = Vec::new();
    for d in 1..=FLOOR_DRAWS {
        let other = record_with_noise(scene, scene.file.sensors.seed + 1000 * d);
        let mut pred = Prediction::default();
        for &k in &other.step_of_sample {
            let o = other.out_at(k);
            for (v, x) in
                pred.out
                    .iter_mut()
                    .zip([o.hook_n, o.p_air_pa * 1e-5, o.p_fluid_pa * 1e-5, o.stroke_m, o.wob_n])
            {
                v.push(x);
            }
            pred.stroke_rate.push(o.stroke_rate_mps);
            pred.friction.push(o.friction_n);
        }
        pred.len = pred.out[0].len();
        let c = cells(model, &exp, &pred).0;
        if sum.is_empty() {
            sum = c.iter().map(|(l, _)| (l.clone(), [Some(0.0); 5])).collect();
        }
        for ((_, acc), (_, row)) in sum.iter_mut().zip(&c) {
            for k in 0..5 {
                acc[k] = match (acc[k], row[k]) {
                    (Some(a), Some(x)) => Some(a + x * x / FLOOR_DRAWS as f64),
                    _ => None,
                };
            }
        }
    }
    for (_, acc) in sum.iter_mut() {
        for x in acc.iter_mut() {
            *x = x.map(f64::sqrt);
        }
    }
    sum
}

/// The steel rod: the replay within [`FLOOR_MULTIPLE`] × the plant-vs-plant floor, and
/// within [`BOUND`] wherever that floor is below the noise.
fn check_against_floor(scene: Scene) {
    let (log, model) = run_and_read(&scene);
    let (_, c) = identity(&log, &model);
    let floor = plant_vs_plant(&scene, &log, &model);
    let name = &scene.file.scene.name;
    print_cells(
        &format!(
            "\n{name} ({} s): replay, residual RMS / sensor noise floor",
            scene.file.scene.duration_s
        ),
        &c,
    );
    print_cells(
        &format!("{name}: the plant again, other noise draw (plant-vs-plant floor)"),
        &floor,
    );
    let mut worst_ratio: f64 = 0.0;
    let mut fails = Vec::new();
    for ((label, r), (_, f)) in c.iter().zip(&floor) {
        for k in 0..5 {
            let (Some(x), Some(fl)) = (r[k], f[k]) else { continue };
            let allowed = (FLOOR_MULTIPLE * fl).max(BOUND);
            worst_ratio = worst_ratio.max(x / fl.max(BOUND / FLOOR_MULTIPLE));
            if x > allowed {
                fails.push(format!(
                    "{label} {}: {x:.2} > {allowed:.2}",
                    CHANNELS[OUT_CHANNELS[k]].name
                ));
            }
        }
    }
    println!(
        "  worst {:.2} × noise; worst {worst_ratio:.2} × the plant-vs-plant floor",
        worst(&c)
    );
    assert!(
        fails.is_empty(),
        "{name}: beyond {FLOOR_MULTIPLE} × the floor: {fails:?}"
    );
}

/// The thesis scene `base` (wave 2, 6 bar) on a JONSWAP sea instead, 120 s: the same rig,
/// string and controller settings (§7.2).
fn jonswap(base: &str, hs: f64, tp: f64, seed: u64) -> Scene {
    let path = common_rig_root().join(format!("scenes/thesis/{base}.toml"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    assert!(text.contains("kind = \"wave2\""), "{base} is a wave 2 scene");
    let text = text.replace(
        "kind = \"wave2\"",
        &format!("kind = \"jonswap\"\nhs_full_m = {hs}\ntp_s = {tp}\nseed = {seed}"),
    );
    let mut scene = scene_from(&text);
    scene.file.scene.name = format!("{}_jonswap_hs{hs}_tp{tp}_seed{seed}", base.replace("_wave2", ""));
    scene.file.scene.duration_s = 120.0;
    scene
}

fn common_rig_root() -> std::path::PathBuf {
    std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn passive_rubber_wave2() {
    check(thesis_scene("follow_wave2_6bar_rubber", 120.0));
}

#[test]
fn active_rubber_wave2() {
    check(thesis_scene("ffb_wave2_6bar_rubber", 120.0));
}

/// Without the stroke observer the replay's seals stick 60–370 µm off the plant's after slow
/// reversals on this sea (3.2 × the stroke's noise); the observer keeps them on the measured stroke.
#[test]
fn passive_rubber_jonswap() {
    check(jonswap("follow_wave2_6bar_rubber", 1.5, 10.0, 4));
}

#[test]
fn passive_steel_wave3() {
    check_against_floor(thesis_scene("follow_wave3_6bar_steel", 120.0));
}

#[test]
fn active_steel_wave2() {
    check_against_floor(thesis_scene("ffb_wave2_6bar_steel", 120.0));
}

#[test]
fn passive_steel_jonswap() {
    check_against_floor(jonswap("follow_wave2_6bar_steel", 1.5, 10.0, 4));
}

#[test]
fn feedback_rubber_wave2() {
    check(thesis_scene("fb_wave2_6bar_rubber", 120.0));
}

#[test]
fn feed_forward_rubber_wave2() {
    check(thesis_scene("ff_wave2_6bar_rubber", 120.0));
}

#[test]
fn active_rubber_jonswap() {
    check(jonswap("ffb_wave2_6bar_rubber", 1.0, 8.0, 9));
}

#[test]
fn passive_steel_wave1() {
    check_against_floor(thesis_scene("follow_wave1_6bar_steel", 120.0));
}

#[test]
fn passive_steel_wave2_7bar() {
    check_against_floor(thesis_scene("follow_wave2_7bar_steel", 120.0));
}

#[test]
fn active_steel_wave3_7bar() {
    check_against_floor(thesis_scene("ffb_wave3_7bar_steel", 120.0));
}

#[test]
fn active_steel_jonswap() {
    check_against_floor(jonswap("ffb_wave2_6bar_steel", 1.0, 8.0, 9));
}

/// The observer's correction (`Plant::shift_stuck_stroke`) moves the stroke along the stuck
/// equilibrium: held at the same inputs afterwards, the block stays where it was put (no
/// force pulls it back: the bristles took what the string's tension changed, docs/rig.md §3), the
/// hookload moved by the string's ks·Δs (eq. 3.47), and the fluid the cylinders took came out
/// of the gas (A1·Δs + A2·Δx_eq, eq. 3.46: the gas volume grew by it).
#[test]
fn stuck_stroke_shift_is_an_equilibrium() {
    use crowntwin::sim::plant::{Inputs, Plant, RigSetup};
    for string in ["rubber", "steel"] {
        let scene = thesis_scene(&format!("follow_wave2_6bar_{string}"), 1.0);
        let setup = RigSetup::default();
        let mut plant = Plant::new(&scene.model, &setup, REPLAY_STEP_S);
        let inp = Inputs {
            heave_m: setup.heave_m,
            heave_vel_mps: 0.0,
            rack_force_n: setup.rack_force_n,
        };
        for _ in 0..100 {
            plant.step(&inp);
        }
        let before = *plant.outputs();
        let ks = plant.string_stiffness().expect("a compliant string");
        let ds = 1e-4;
        assert!(plant.shift_stuck_stroke(ds));
        let shifted = *plant.outputs();
        for _ in 0..500 {
            plant.step(&inp);
        }
        let after = *plant.outputs();
        let moved = after.stroke_m - before.stroke_m;
        let hook = after.hook_n - before.hook_n;
        let gas = after.gas_volume_m3 - before.gas_volume_m3;
        let cyl = scene.model.core[crowntwin::sim::model::core_ix::AREA_MAIN] * ds;
        println!(
            "{string}: stroke moved {:.2} µm of {:.0}, after 1 s held {:.2} µm; hookload {hook:.2} N (ks·Δs {:.2} N); \
             gas volume {:.3e} m³ (A1·Δs {cyl:.3e} m³, with the equalizer's share)",
            (shifted.stroke_m - before.stroke_m) * 1e6,
            ds * 1e6,
            moved * 1e6,
            ks * ds,
            gas
        );
        assert!((shifted.stroke_m - before.stroke_m - ds).abs() < 1e-12);
        assert!((moved - ds).abs() < 0.02 * ds, "the block stays where it was put");
        assert!((hook - ks * ds).abs() < 0.03 * ks * ds, "the string carries ks·Δs");
        assert!(gas > cyl && gas < 1.5 * cyl, "the cylinders' fluid came from the gas");
    }
}

// ---- A replay that starts mid-run ----

/// Largest RMS of a cut replay less the whole one over the cut's first seconds, in sensor
/// scales (`SENSOR_SCALE`). Measured at most 5.6 (the hookload at a reversal on a log whose
/// friction the model lacks, and on the rubber hose with the drive in the loop, whose rack
/// observer relearns the gear friction's drift per direction); the start from the mean of the
/// first 0.3 s reaches 214.
const CUT_FIRST_BOUND: f64 = 6.0;
/// ... and over the whole cut: measured at most 1.6; the start from the mean, 38.
const CUT_WHOLE_BOUND: f64 = 2.0;

/// The log from the first sample at or after `t_cut` on: a recording that begins mid-motion.
fn cut(log: &Log, t_cut: f64) -> Log {
    let i = log.t.partition_point(|&t| t < t_cut);
    let mut c = log.clone();
    c.t.drain(..i);
    for col in c.cols.iter_mut().flatten() {
        col.drain(..i);
    }
    c
}

/// Where to cut a log's run, found in its heave command after `after` s: at speed (the
/// largest |heave rate| of a wave period), at a reversal (the heave rate's sign change
/// after it) and half-way between (half the speed, accelerating or braking).
fn cut_points(exp: &Experiment, after: f64) -> Vec<(&'static str, f64)> {
    let (t, v) = (&exp.t, &exp.heave_vel);
    let i0 = exp.index_at(after);
    let i1 = exp.index_at(after + 12.0).min(t.len() - 1);
    let fast = (i0..i1)
        .max_by(|&a, &b| v[a].abs().total_cmp(&v[b].abs()))
        .expect("samples after the cut's start");
    let rev = (fast..t.len() - 1)
        .find(|&i| v[i].signum() != v[i + 1].signum())
        .expect("a reversal after the fastest sample");
    let half = (fast..rev).find(|&i| v[i].abs() < 0.5 * v[fast].abs()).unwrap_or(fast);
    vec![
        ("at speed", t[fast]),
        ("half speed", t[half]),
        ("at a reversal", t[rev]),
    ]
}

/// RMS over samples `range` of the cut's prediction less the whole log's on the same samples,
/// per channel, over its sensor scale (the residuals' normalisation, `SENSOR_SCALE`).
fn cut_vs_whole(whole: &Prediction, offset: usize, cut: &Prediction, range: std::ops::Range<usize>) -> [f64; 5] {
    std::array::from_fn(|k| {
        let scale = crowntwin::identify::replay::SENSOR_SCALE[k];
        let n = range.len() as f64;
        (range
            .clone()
            .map(|i| ((cut.out[k][i] - whole.out[k][i + offset]) / scale).powi(2))
            .sum::<f64>()
            / n)
            .sqrt()
    })
}

/// A log cut mid-run — at speed, half-way to a reversal and at a reversal — replays like the
/// same interval of the whole log's replay: every channel within the order of its sensor's
/// noise floor over the cut's first 3 s and over the whole cut (the mid-run start estimated
/// from the first samples, `Plant::new_in_motion`), on rig logs of both strings, passive and
/// active, WT001 as the input and the drive in the loop. A start from the mean of the first
/// 0.3 s of motion misses by two orders of magnitude at first (PT002 to 110 bar) and by
/// several floors for the rest of the run (the gas mass and the pretension it sets).
#[test]
fn a_replay_cut_mid_run_matches_the_whole_one() {
    use crowntwin::identify::replay::Start;
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data");
    let steel = Model::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/models/april_fitted.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    let rubber =
        Model::load(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/models/may_rubber_fitted.toml"))
            .unwrap_or_else(|e| panic!("{e}"));
    let cases = [
        ("rig/april/passive_wave2_6bar.csv", &steel, false),
        ("rig/may/ffb_wave3_7bar_steel.csv", &steel, true),
        ("rig/may/follow_wave2_6bar_rubber.csv", &rubber, true),
        ("rig/may/ffb_wave2_6bar_rubber.csv", &rubber, false),
        ("diagnosis/demo_pressure_friction/run_wave2_8bar.csv", &steel, false),
    ];
    let first_s = 3.0;
    let mut worst = [0.0f64; 2];
    for (file, model, drive) in cases {
        let log = crowntwin::data::load_log(&data.join(file)).unwrap_or_else(|e| panic!("{e}"));
        let prepare = |l: &Log| {
            if drive {
                Experiment::from_log_with_drive(l)
            } else {
                Experiment::from_log(l)
            }
            .unwrap_or_else(|e| panic!("{e}"))
        };
        let whole = prepare(&log);
        assert_eq!(whole.start, Start::Rest, "{file} starts at rest");
        let pw = simulate(model, &whole, whole.t.len(), REPLAY_STEP_S);
        assert!(!pw.diverged, "{file}: the whole replay diverged");
        println!(
            "\n{file} (drive in the loop: {drive}): cut − whole, RMS / sensor scale, first {first_s} s | whole cut"
        );
        for (label, t_cut) in cut_points(&whole, 20.0) {
            let c = prepare(&cut(&log, t_cut));
            assert!(
                matches!(c.start, Start::Motion { .. }),
                "{file} cut at {t_cut} s: {:?}",
                c.start
            );
            let pc = simulate(model, &c, c.t.len(), REPLAY_STEP_S);
            assert!(!pc.diverged, "{file} cut at {t_cut} s diverged");
            let offset = whole.index_at(c.t[0]);
            let n_first = c.index_at(c.t[0] + first_s);
            let first = cut_vs_whole(&pw, offset, &pc, 0..n_first);
            let all = cut_vs_whole(&pw, offset, &pc, 0..pc.len);
            let cell = |x: &[f64; 5]| x.iter().map(|v| format!("{v:>7.2}")).collect::<String>();
            println!("  {label:<14} t = {t_cut:>7.2} s  {} |{}", cell(&first), cell(&all));
            // Against the measurements on the cut's samples: the cut's error and the whole's.
            let err = |p: &Prediction, off: usize| -> [f64; 5] {
                std::array::from_fn(|k| {
                    let Some(m) = &whole.measured[k] else { return f64::NAN };
                    let scale = crowntwin::identify::replay::SENSOR_SCALE[k];
                    let n = pc.len as f64;
                    ((0..pc.len)
                        .map(|i| ((p.out[k][i + off] - m[i + offset]) / scale).powi(2))
                        .sum::<f64>()
                        / n)
                        .sqrt()
                })
            };
            println!(
                "  {:<14}   error cut {} | whole {}",
                "",
                cell(&err(&pc, 0)),
                cell(&err(&pw, offset))
            );
            // The start from the mean of the first 0.3 s, as for a log at rest.
            let mut rest = c.clone();
            rest.start = Start::Rest;
            let n0 = rest.t.iter().take_while(|&&x| x < rest.t[0] + 0.3).count().max(5);
            let mean = |x: &[f64]| x[..n0].iter().sum::<f64>() / n0 as f64;
            rest.setup.air_pressure_pa = mean(rest.measured[1].as_deref().unwrap()) * 1e5;
            rest.setup.stroke_m = mean(rest.measured[3].as_deref().unwrap());
            rest.setup.heave_m = mean(&rest.heave);
            rest.setup.rack_force_n = mean(&rest.rack);
            let pr = simulate(model, &rest, rest.t.len(), REPLAY_STEP_S);
            if pr.len > n_first {
                let rf = cut_vs_whole(&pw, offset, &pr, 0..n_first);
                let ra = cut_vs_whole(&pw, offset, &pr, 0..pr.len);
                println!("  {:<14}   rest start   {} |{}", "", cell(&rf), cell(&ra));
            }
            for (k, (f, a)) in first.iter().zip(&all).enumerate() {
                worst[0] = worst[0].max(*f);
                worst[1] = worst[1].max(*a);
                let ch = crowntwin::identify::replay::out_name(k);
                assert!(
                    *f <= CUT_FIRST_BOUND && *a <= CUT_WHOLE_BOUND,
                    "{file} cut {label} at {t_cut:.2} s: {ch} {f:.2} over the first {first_s} s, {a:.2} over the cut \
                     (× its sensor scale; bounds {CUT_FIRST_BOUND}, {CUT_WHOLE_BOUND})"
                );
            }
        }
    }
    println!(
        "worst: first {first_s} s {:.2}, whole cut {:.2} × the sensor scale",
        worst[0], worst[1]
    );
}
