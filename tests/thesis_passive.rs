//! It behaves like the rig: passive runs of the shipped thesis scenes
//! against Table 7.2 and the thesis's observations of §7.2, Fig. 3.6/3.7 and Fig. 7.6.

mod common;
use common::root;
use crowntwin::data::channels::ix;
use crowntwin::dsp;
use crowntwin::headless::{RunOutput, try_run};
use crowntwin::scene::Scene;

fn run_scene(name: &str) -> (Scene, RunOutput) {
    let scene = Scene::load(&root().join("scenes/thesis").join(format!("{name}.toml"))).unwrap();
    let out = try_run(&scene, |_| {}).unwrap_or_else(|e| panic!("{e}"));
    (scene, out)
}

/// Table 7.2, passive row (and Table 7.1's steel passive cell): within ±25 %.
#[test]
fn passive_rms_within_25_percent_of_table_7_2() {
    let table = [
        ("follow_wave1_6bar_steel", 283.0),
        ("follow_wave2_6bar_steel", 355.0),
        ("follow_wave3_6bar_steel", 319.0),
        ("follow_wave1_7bar_steel", 285.0),
        ("follow_wave2_7bar_steel", 348.0),
        ("follow_wave3_7bar_steel", 328.0),
        ("follow_wave2_6bar_rubber", 403.0),
    ];
    let mut report = String::new();
    for (name, thesis) in table {
        let (_, out) = run_scene(name);
        let rms = out.summary.hookload_rms_n;
        report.push_str(&format!("{name}: {rms:.0} N (thesis {thesis} N)\n"));
        assert!((rms - thesis).abs() <= 0.25 * thesis, "{report}");
    }
    eprintln!("{report}");
}

/// §7.2: "The typical fluctuations were between 1500 - 2300 N" (6 bar, wave 3, passive).
#[test]
fn wave3_6bar_hookload_mostly_1500_to_2300() {
    let (_, out) = run_scene("follow_wave3_6bar_steel");
    let hook: Vec<f64> = out
        .log
        .t
        .iter()
        .zip(out.log.col(ix::HOOK).unwrap())
        .filter(|(t, _)| **t > 10.0)
        .map(|(_, h)| *h)
        .collect();
    let inside = hook.iter().filter(|h| (1450.0..=2350.0).contains(*h)).count() as f64 / hook.len() as f64;
    assert!(
        inside > 0.9,
        "{:.1} % of samples within 1500–2300 N (±50 N)",
        100.0 * inside
    );
}

/// Peak of the first-difference spectrum (which weights the wave harmonics down by f) of the
/// logged hookload within [f_lo, f_hi], smoothed over ±0.1 Hz.
fn spectral_peak_hz(out: &RunOutput, f_lo: f64, f_hi: f64) -> f64 {
    let dt = 0.005;
    let y = dsp::resample(&out.log.t, out.log.col(ix::HOOK).unwrap(), dt);
    let d: Vec<f64> = y.windows(2).map(|w| w[1] - w[0]).collect();
    let (f, a) = dsp::amplitude_spectrum(&d, dt);
    let w = (0.1 / f[1]).ceil() as usize;
    let smooth: Vec<f64> = (0..a.len())
        .map(|i| a[i.saturating_sub(w)..(i + w + 1).min(a.len())].iter().sum::<f64>())
        .collect();
    dsp::peak_in(&f, &smooth, f_lo, f_hi).unwrap()
}

/// Fig. 7.6: the steel string's hookload spectrum has a structural mode near 9 Hz.
#[test]
fn steel_spectrum_has_the_9hz_mode() {
    let (_, steel) = run_scene("follow_wave2_6bar_steel");
    let fs = spectral_peak_hz(&steel, 5.0, 16.0);
    assert!((7.5..=12.0).contains(&fs), "steel mode {fs} Hz");
}

/// Ringing after a slip: with the seals sliding (stroke extending at 5 cm/s) a step of rack
/// force makes the crown block ring on the string: ≈ 9–10 Hz on steel, ≈ 3 Hz on rubber
/// (§7.2, Fig. 7.4/7.6).
#[test]
fn ringing_after_a_slip_steel_9hz_rubber_3hz() {
    use crowntwin::sim::plant::{Inputs, Plant, RigSetup};
    for (name, lo, hi) in [
        ("follow_wave2_6bar_steel", 8.0, 12.0),
        ("follow_wave2_6bar_rubber", 2.0, 3.5),
    ] {
        let scene = Scene::load(&root().join("scenes/thesis").join(format!("{name}.toml"))).unwrap();
        let h = 1e-3;
        // As in a scene run: the drive's reflected inertia rides on the stroke.
        let setup = RigSetup {
            drive_inertia_kg: crowntwin::sim::drive::DriveParams::default().reflected_inertia_kg(),
            ..Default::default()
        };
        let mut p = Plant::new(&scene.model, &setup, h);
        let v0 = 0.05;
        let mut trace = Vec::new();
        for k in 1..=4000 {
            let t = k as f64 * h;
            let rack = if t >= 2.0 { 200.0 } else { 0.0 };
            p.step(&Inputs {
                heave_m: -v0 * t,
                heave_vel_mps: -v0,
                rack_force_n: rack,
            });
            if t >= 2.0 {
                trace.push(p.outputs().hook_n);
            }
        }
        // Detrend (the pressure falls as the stroke extends) and count zero crossings.
        let n = trace.len() as f64;
        let xs: Vec<f64> = (0..trace.len()).map(|i| i as f64 * h).collect();
        let (mx, my) = (xs.iter().sum::<f64>() / n, trace.iter().sum::<f64>() / n);
        let slope = xs.iter().zip(&trace).map(|(x, y)| (x - mx) * (y - my)).sum::<f64>()
            / xs.iter().map(|x| (x - mx).powi(2)).sum::<f64>();
        let r: Vec<f64> = xs.iter().zip(&trace).map(|(x, y)| y - my - slope * (x - mx)).collect();
        let crossings: Vec<f64> = (1..r.len())
            .filter(|&i| r[i - 1] < 0.0 && r[i] >= 0.0)
            .map(|i| xs[i])
            .collect();
        assert!(crossings.len() >= 3, "{name}: no ringing");
        let f = (crossings.len() - 1) as f64 / (crossings[crossings.len() - 1] - crossings[0]);
        assert!((lo..=hi).contains(&f), "{name}: ringing at {f} Hz");
    }
}

/// Fig. 3.6/3.7: hookload against stroke rate jumps at reversal by about twice the friction
/// level; against heave each branch rises with heave (the pressure slope: heave up, stroke in,
/// gas compressed, more lift).
#[test]
fn loops_have_the_reversal_jump_and_pressure_slope() {
    let (_, out) = run_scene("follow_wave2_6bar_steel");
    let t = &out.log.t;
    let hook = out.log.col(ix::HOOK).unwrap();
    let heave = out.log.col(ix::HEAVE).unwrap();
    let v: Vec<f64> = (0..t.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(1), (i + 1).min(t.len() - 1));
            -(heave[b] - heave[a]) / (t[b] - t[a])
        })
        .collect();
    let mean_where = |f: &dyn Fn(usize) -> bool| {
        let sel: Vec<f64> = (0..t.len()).filter(|&i| t[i] > 10.0 && f(i)).map(|i| hook[i]).collect();
        sel.iter().sum::<f64>() / sel.len() as f64
    };
    let retracting = mean_where(&|i| (-0.03..-0.005).contains(&v[i]));
    let extending = mean_where(&|i| (0.005..0.03).contains(&v[i]));
    let jump = retracting - extending;
    assert!((400.0..900.0).contains(&jump), "jump at reversal {jump} N");
    // Pressure slope on the retracting branch (v < 0): hookload rises with heave.
    let branch: Vec<(f64, f64)> = (0..t.len())
        .filter(|&i| t[i] > 10.0 && v[i] < -0.03)
        .map(|i| (heave[i], hook[i]))
        .collect();
    let n = branch.len() as f64;
    let (mx, my) = (
        branch.iter().map(|p| p.0).sum::<f64>() / n,
        branch.iter().map(|p| p.1).sum::<f64>() / n,
    );
    let slope = branch.iter().map(|p| (p.0 - mx) * (p.1 - my)).sum::<f64>()
        / branch.iter().map(|p| (p.0 - mx).powi(2)).sum::<f64>();
    // Lift change over ±0.26 m of heave is a few hundred newtons (§3.2: < 100 N per side with
    // the equalizer on the full-scale design; the scaled rig shows ≈ 250 N): slope 200–1500 N/m.
    assert!((200.0..1500.0).contains(&slope), "pressure slope {slope} N/m");
}
