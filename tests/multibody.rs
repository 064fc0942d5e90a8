//! The multibody twin: agreement with the reduced model on wave 3 at 6 bar,
//! its own physics against an analytic mass-spring, the Stewart platform's kinematics, and
//! clear errors for what it cannot model.

mod common;
use common::root;
use crowntwin::headless::{self, PlantKind, RunError, RunOutput};
use crowntwin::scene::Scene;
use crowntwin::sim::effects::EffectId;
use crowntwin::sim::model::{GRAVITY, Model, P_ATM_PA, core_ix};
use crowntwin::sim::multibody::stewart::{self, PlatformPose};
use crowntwin::sim::multibody::{Multibody, MultibodyError, PINION_RADIUS_M};
use crowntwin::sim::plant::{Inputs, RigSetup};

fn rms(x: &[f64]) -> f64 {
    (x.iter().map(|v| v * v).sum::<f64>() / x.len() as f64).sqrt()
}

/// The plant's true hookload after the ramp (the truth topic's first field, noise-free).
fn hook_after(out: &RunOutput, ramp_s: f64) -> Vec<f64> {
    assert_eq!(out.truth.fields[0].0, "hook_true_N");
    out.truth
        .rows
        .iter()
        .filter(|r| r.0 >= ramp_s)
        .map(|r| r.1[0])
        .collect()
}

/// Wave 3 at 6 bar on the steel string, follow mode, with the PLC in the loop: the multibody
/// twin and the reduced model agree (hookload RMS within 3 %, RMS of the difference of the two
/// traces under 5 % of the passive RMS). 60 s of the 300 s scene keep the test short.
#[test]
fn agrees_with_the_reduced_model_on_wave3_6bar() {
    let mut scene = Scene::load(&root().join("scenes/thesis/follow_wave3_6bar_steel.toml")).unwrap();
    scene.file.scene.duration_s = 60.0;
    let run = |kind| {
        let plc = headless::build_plc(&scene).unwrap();
        headless::run_plant(&scene, plc, kind, |_| {}).unwrap()
    };
    let red = run(PlantKind::Reduced);
    let mb = run(PlantKind::Multibody);
    assert_eq!(red.summary.plant, "reduced");
    assert_eq!(mb.summary.plant, "multibody");
    assert_eq!(red.truth.rows.len(), mb.truth.rows.len());

    let a = hook_after(&red, scene.ramp_s);
    let b = hook_after(&mb, scene.ramp_s);
    let mean = |x: &[f64]| x.iter().sum::<f64>() / x.len() as f64;
    let (ma, mb_) = (mean(&a), mean(&b));
    let rms_a = rms(&a.iter().map(|x| x - ma).collect::<Vec<_>>());
    let rms_b = rms(&b.iter().map(|x| x - mb_).collect::<Vec<_>>());
    let diff = rms(&a.iter().zip(&b).map(|(x, y)| x - y).collect::<Vec<_>>());
    eprintln!(
        "hookload RMS: reduced {rms_a:.1} N, multibody {rms_b:.1} N ({:+.2} %); RMS of the difference {diff:.2} N ({:.2} % of passive); means {ma:.1} / {mb_:.1} N",
        100.0 * (rms_b - rms_a) / rms_a,
        100.0 * diff / rms_a
    );
    // The wave moves the hookload by hundreds of newtons (Table 7.2: 319 N RMS over the full
    // run; the first minute of wave 3's envelope is smaller).
    assert!(rms_a > 50.0, "passive RMS {rms_a} N: the wave did not move the rig");
    assert!((rms_b - rms_a).abs() < 0.03 * rms_a);
    assert!(diff < 0.05 * rms_a);
    // The logged channels (with the same seeded sensor noise) agree too.
    assert!((mb.summary.hookload_rms_n - red.summary.hookload_rms_n).abs() < 0.03 * red.summary.hookload_rms_n);
}

/// The followers ride the stroke: the pinion turns s/r_p, the hubs turn θ with θ̇ = v/r1(θ)
/// (eq. 3.40), the Stewart legs stay the inverse kinematics of the heave.
#[test]
fn pinion_hubs_and_legs_follow_the_stroke() {
    let model = Model::parse(crowntwin::scene::THESIS_MODEL, "thesis").unwrap();
    let setup = RigSetup {
        air_pressure_pa: 6e5,
        ..Default::default()
    };
    let mut mb = Multibody::new(&model, &setup, 1e-3).unwrap();
    let wave = crowntwin::sim::waves::Wave::Wave2;
    for k in 1..=3000 {
        let (z, zd) = wave.at(k as f64 * 1e-3, 1.0);
        mb.step(&Inputs {
            heave_m: z,
            heave_vel_mps: zd,
            rack_force_n: 0.0,
        });
    }
    let o = *mb.outputs();
    let st = *mb.state();
    let ds = o.stroke_m - setup.stroke_m;
    assert!(ds.abs() > 0.05, "the stroke moved {ds} m");
    let pin = ds / PINION_RADIUS_M;
    assert!(
        (st.pinion_angle_rad - pin).abs() < 0.01 * pin.abs(),
        "pinion {} vs {pin}",
        st.pinion_angle_rad
    );
    let theta = crowntwin::sim::kinematics::hub_angle(o.stroke_m);
    assert!(
        (st.hub_angle_rad - theta).abs() < 1e-3,
        "hub θ {} vs {theta}",
        st.hub_angle_rad
    );
    for a in st.hub_joint_angles_rad {
        assert!((a - theta).abs() < 0.01, "hub joint {a} vs {theta}");
    }
    let x_eq = crowntwin::sim::effects::equalizer::stroke(o.stroke_m);
    assert!(
        (st.eq_stroke_m - x_eq).abs() < 1e-3,
        "x_eq {} vs {x_eq}",
        st.eq_stroke_m
    );
    let legs = stewart::leg_lengths(&mb.platform_pose());
    assert_eq!(legs, st.leg_lengths_m);
    assert!((mb.platform_pose().heave_m - o.heave_m).abs() < 1e-12);
    assert_eq!(
        mb.body_poses().len(),
        20,
        "platform, frame, 6 legs, crown block, 2 rods, rack, travelling block, pinion, 4 hubs, 2 equalizer rods"
    );
}

/// The 3D view shows the hubs and the equalizing cylinders where the twin turns and moves them:
/// over the whole stroke (set-ups from the bottom to the top end, each riding a wave), the
/// rendered pose of the twin's stroke (`render::playback::view_at` on the twin's log) has the
/// twin's hub angle θ (eq. 3.40 from θ0 at stroke 0) and its equalizer travel x_eq (eq. 3.16
/// integrated, as the plant integrates it).
#[test]
#[cfg(feature = "render")]
fn the_rendered_hubs_and_equalizer_are_the_twins_over_the_whole_stroke() {
    use crowntwin::data::channels::ix;
    let model = Model::parse(crowntwin::scene::THESIS_MODEL, "thesis").unwrap();
    let wave = crowntwin::sim::waves::Wave::Wave2;
    let mut log = crowntwin::data::csvlog::Log::new("twin");
    let mut twin = Vec::new();
    for k in 0..12 {
        let setup = RigSetup {
            air_pressure_pa: 6e5,
            stroke_m: 0.05 + 0.1 * k as f64,
            ..Default::default()
        };
        let mut mb = Multibody::new(&model, &setup, 1e-3).unwrap();
        for i in 1..=400 {
            let (z, zd) = wave.at(i as f64 * 1e-3, 1.0);
            mb.step(&Inputs {
                heave_m: z,
                heave_vel_mps: zd,
                rack_force_n: 0.0,
            });
            if i % 20 == 0 {
                let (o, st) = (*mb.outputs(), *mb.state());
                log.t.push(twin.len() as f64 * 0.015);
                for (c, col) in log.cols.iter_mut().enumerate() {
                    if let Some(v) = col.as_mut() {
                        v.push(if c == ix::STROKE { o.stroke_m } else { 0.0 });
                    }
                }
                twin.push((o.stroke_m, st));
            }
        }
    }
    let strokes: Vec<f64> = twin.iter().map(|(s, _)| *s).collect();
    let (lo, hi) = strokes
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &s| (a.min(s), b.max(s)));
    assert!(lo < 0.1 && hi > 1.1, "the set-ups cover the stroke: {lo}..{hi} m");
    for (i, (s, st)) in twin.iter().enumerate() {
        let v = crowntwin::render::playback::view_at(&log, None, i as f64 * 0.015 + 1e-6);
        assert_eq!(v.stroke_m, *s);
        assert!(
            (v.hub_angle_rad - st.hub_angle_rad).abs() < 1e-6,
            "s = {s}: rendered θ {} vs the twin's {}",
            v.hub_angle_rad,
            st.hub_angle_rad
        );
        for a in st.hub_joint_angles_rad {
            assert!(
                (a - v.hub_angle_rad).abs() < 0.01,
                "s = {s}: hub joint {a} vs {}",
                v.hub_angle_rad
            );
        }
        assert!(
            (v.equalizer_travel_m - st.eq_stroke_m).abs() < 1e-3,
            "s = {s}: rendered x_eq {} vs the twin's {}",
            v.equalizer_travel_m,
            st.eq_stroke_m
        );
    }
}

/// Physics of the multibody alone, platform still, no seal friction: a rack force step ΔF on
/// the crown block (m, string ks and kd, gas spring k_gas = n·p_abs·A1²/V_g, eq. 3.26) must
/// give the analytic response of a damped mass-spring: at rest before the step (static
/// equilibrium), mean hook tension T_pre + ΔF·ks/(ks + k_gas) after it, ringing at
/// ω_d = ω0·√(1 − ζ²) with ω0² = (ks + k_gas)/m and ζ = kd/(2·√((ks + k_gas)·m)).
#[test]
fn rack_force_step_rings_as_the_analytic_mass_spring() {
    let model = Model::new("free", &[EffectId::StringCompliance]).unwrap();
    let p_set = 6e5;
    let setup = RigSetup {
        air_pressure_pa: p_set,
        ..Default::default()
    };
    let h = 1e-3;
    let mut mb = Multibody::new(&model, &setup, h).unwrap();
    let m = model.core[core_ix::MASS];
    let a1 = model.core[core_ix::AREA_MAIN];
    let vg = model.core[core_ix::GAS_VOLUME];
    let n = model.core[core_ix::POLY_N];
    let ks = model.effects[&EffectId::StringCompliance][0];
    let kd = model.effects[&EffectId::StringCompliance][1];
    let t_pre = p_set * a1 - m * GRAVITY;
    assert!((mb.outputs().hook_n - t_pre).abs() < 1e-6);

    // 0.5 s at rest: static equilibrium holds.
    let still = |f: f64| Inputs {
        heave_m: 0.0,
        heave_vel_mps: 0.0,
        rack_force_n: f,
    };
    for _ in 0..500 {
        mb.step(&still(0.0));
        assert!((mb.outputs().hook_n - t_pre).abs() < 1.0, "{}", mb.outputs().hook_n);
    }
    // The step, then 3 s of ringing.
    let df = 500.0;
    let mut hook = Vec::new();
    for _ in 0..3000 {
        mb.step(&still(df));
        hook.push(mb.outputs().hook_n);
    }
    let k_gas = n * (p_set + P_ATM_PA) * a1 * a1 / vg;
    let k = ks + k_gas;
    let w0 = (k / m).sqrt();
    let zeta = kd / (2.0 * (k * m).sqrt());
    let wd = w0 * (1.0 - zeta * zeta).sqrt();
    let t_final = t_pre + df * ks / k;
    // Mean over the last 1 s (an integer number of periods is not needed: the ringing there
    // is e^(−ζω0·2 s) ≈ 1 % of ΔF).
    let tail = &hook[2000..];
    let mean = tail.iter().sum::<f64>() / tail.len() as f64;
    assert!((mean - t_final).abs() < 0.01 * df, "mean {mean} vs {t_final}");
    // Period from the upward crossings of the final value over the first 2 s.
    let ups: Vec<f64> = (1..2000)
        .filter(|&i| hook[i - 1] < t_final && hook[i] >= t_final)
        .map(|i| {
            let f = (t_final - hook[i - 1]) / (hook[i] - hook[i - 1]);
            (i as f64 - 1.0 + f) * h
        })
        .collect();
    assert!(ups.len() > 10, "{} crossings", ups.len());
    let period = (ups[ups.len() - 1] - ups[0]) / (ups.len() - 1) as f64;
    let expect = std::f64::consts::TAU / wd;
    assert!(
        (period - expect).abs() < 0.01 * expect,
        "period {period} s vs analytic {expect} s"
    );
    // Damping: the first overshoot is ΔF·e^(−ζπ/√(1−ζ²)) (the peaks of the step response).
    let peak = hook[..(expect / h) as usize].iter().cloned().fold(f64::MIN, f64::max);
    let overshoot = (peak - t_final) / (t_final - t_pre);
    let expect_os = (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
    assert!(
        (overshoot - expect_os).abs() < 0.05,
        "overshoot {overshoot} vs analytic {expect_os}"
    );
}

/// Inverse kinematics of the hexapod, checked by the forward solve and, level, by Pythagoras.
#[test]
fn stewart_inverse_kinematics_round_trips() {
    // Level at heave z: every leg has the same length √((H + z)² + d²), d the horizontal
    // distance between a leg's joints.
    for z in [-0.2, 0.0, 0.15] {
        let l = stewart::leg_lengths(&PlatformPose {
            heave_m: z,
            ..Default::default()
        });
        for (i, li) in l.iter().enumerate() {
            let (b, p) = stewart::joints(i);
            let d = (p - b).length();
            let expect = ((stewart::NEUTRAL_HEIGHT_M + z).powi(2) + d * d).sqrt();
            assert!((li - expect).abs() < 1e-12, "leg {i}: {li} vs {expect}");
            assert!((li - l[0]).abs() < 1e-12);
        }
    }
    // A heaved, rolled and pitched pose: pose → lengths → forward kinematics → the same pose.
    let pose = PlatformPose {
        heave_m: 0.12,
        roll_rad: 0.05,
        pitch_rad: -0.08,
        ..Default::default()
    };
    let lengths = stewart::leg_lengths(&pose);
    let back = stewart::forward(&lengths, PlatformPose::default()).unwrap();
    for (a, b) in [
        (back.x_m, pose.x_m),
        (back.y_m, pose.y_m),
        (back.heave_m, pose.heave_m),
        (back.roll_rad, pose.roll_rad),
        (back.pitch_rad, pose.pitch_rad),
        (back.yaw_rad, pose.yaw_rad),
    ] {
        assert!((a - b).abs() < 1e-9, "{back:?} vs {pose:?}");
    }
    // Tilting lengthens the legs on one side and shortens them on the other.
    let level = stewart::leg_lengths(&PlatformPose {
        heave_m: 0.12,
        ..Default::default()
    });
    assert!(lengths.iter().zip(&level).any(|(a, b)| a > b));
    assert!(lengths.iter().zip(&level).any(|(a, b)| a < b));
    // Lengths no pose can have: a clear error, no panic.
    assert!(stewart::forward(&[0.1, 5.0, 0.1, 5.0, 0.1, 5.0], PlatformPose::default()).is_err());
}

/// What the twin cannot model is a clear error.
#[test]
fn unsupported_models_and_set_ups_are_errors() {
    let setup = RigSetup::default();
    let rigid = Model::new("rigid", &[EffectId::Lugre]).unwrap();
    assert_eq!(
        Multibody::new(&rigid, &setup, 1e-3).unwrap_err(),
        MultibodyError::RigidString
    );
    let coulomb = Model::new("coulomb", &[EffectId::CoulombFriction, EffectId::StringCompliance]).unwrap();
    assert_eq!(
        Multibody::new(&coulomb, &setup, 1e-3).unwrap_err(),
        MultibodyError::StaticFriction
    );
    let thesis = Model::parse(crowntwin::scene::THESIS_MODEL, "thesis").unwrap();
    let bad = RigSetup { stroke_m: 2.0, ..setup };
    let e = Multibody::new(&thesis, &bad, 1e-3).unwrap_err();
    assert!(e.to_string().contains("stroke"), "{e}");
    assert!(Multibody::new(&thesis, &setup, f64::NAN).is_err());
    // Through the headless runner: the scene's name and the cause.
    let mut scene = Scene::load(&root().join("scenes/thesis/follow_wave3_6bar_steel.toml")).unwrap();
    scene.model = rigid;
    let plc = headless::build_plc(&scene).unwrap();
    match headless::run_plant(&scene, plc, PlantKind::Multibody, |_| {}) {
        Err(RunError::Multibody {
            scene: name,
            cause: source,
        }) => {
            assert_eq!(name, "follow_wave3_6bar_steel");
            assert_eq!(source, MultibodyError::RigidString);
        }
        other => panic!("expected a multibody error, got {:?}", other.map(|o| o.summary)),
    }
    assert!("quantum".parse::<PlantKind>().is_err());
}
