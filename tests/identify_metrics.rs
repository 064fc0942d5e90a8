//! Residual metrics on analytic cases: NRMSE fit % as MATLAB `compare`,
//! whiteness with the 99 % band as MATLAB `resid`, the Hann spectrum, binned residuals, and
//! the regime split of a whole analysis.

use crowntwin::identify::fit::{FitOptions, split_of};
use crowntwin::identify::metrics::*;
use crowntwin::identify::replay::{Experiment, Prediction};
use crowntwin::sim::model::Model;
use crowntwin::sim::plant::RigSetup;
use std::f64::consts::TAU;

/// Deterministic standard normal numbers (xorshift64* and Box–Muller).
struct Gauss(u64);

impl Gauss {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        ((self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 + 0.5) / (1u64 << 53) as f64
    }
    fn next(&mut self) -> f64 {
        let (u1, u2) = (self.uniform(), self.uniform());
        (-2.0 * u1.ln()).sqrt() * (TAU * u2).cos()
    }
    fn vec(&mut self, n: usize) -> Vec<f64> {
        (0..n).map(|_| self.next()).collect()
    }
}

#[test]
fn nrmse_of_a_perfect_model_is_100_and_of_the_mean_is_0() {
    let y: Vec<f64> = (0..500).map(|i| 1900.0 + 300.0 * (i as f64 * 0.05).sin()).collect();
    assert!((nrmse_fit(&y, &y) - 100.0).abs() < 1e-12);
    let mean = y.iter().sum::<f64>() / y.len() as f64;
    assert!(nrmse_fit(&y, &vec![mean; y.len()]).abs() < 1e-9);
    // Worse than the mean is negative.
    let bad: Vec<f64> = y.iter().map(|v| 2.0 * mean - v).collect();
    assert!((nrmse_fit(&y, &bad) + 100.0).abs() < 1e-9);
}

#[test]
fn error_figures_by_hand() {
    // y = 1..4, ŷ = y − 0.5: ‖e‖ = 1, ‖y − ȳ‖ = √5.
    let y = [1.0, 2.0, 3.0, 4.0];
    let yhat = [0.5, 1.5, 2.5, 3.5];
    let s = error_stats(&y, &yhat);
    assert_eq!(s.n, 4);
    assert!((s.rms - 0.5).abs() < 1e-12);
    assert!((s.bias - 0.5).abs() < 1e-12, "residual = measured − model");
    assert!((s.max_abs - 0.5).abs() < 1e-12);
    assert!((s.fit_pct - 100.0 * (1.0 - 1.0 / 5f64.sqrt())).abs() < 1e-9);
    // Non-finite pairs are skipped; nothing at all gives NaN, not a panic.
    let s = error_stats(&[1.0, f64::NAN, 3.0], &[1.0, 2.0, f64::INFINITY]);
    assert_eq!(s.n, 1);
    let s = error_stats(&[], &[]);
    assert_eq!(s.n, 0);
    assert!(s.rms.is_nan() && s.fit_pct.is_nan());
}

#[test]
fn pooled_fit_uses_each_logs_own_mean() {
    // Two runs at different levels (4 and 8 bar): the difference of their means must not
    // count as variation the model explains.
    let a: Vec<f64> = (0..200).map(|i| 4.0 + 0.1 * (i as f64 * 0.1).sin()).collect();
    let b: Vec<f64> = (0..200).map(|i| 8.0 + 0.1 * (i as f64 * 0.1).cos()).collect();
    let ah: Vec<f64> = a.iter().map(|v| v + 0.01).collect();
    let bh: Vec<f64> = b.iter().map(|v| v - 0.01).collect();
    let pooled = error_stats_pooled(&[(&a, &ah), (&b, &bh)]);
    let one = error_stats(&a, &ah);
    assert!(
        (pooled.fit_pct - one.fit_pct).abs() < 0.5,
        "{} vs {}",
        pooled.fit_pct,
        one.fit_pct
    );
    assert!(pooled.bias.abs() < 1e-12);
    assert!((pooled.rms - 0.01).abs() < 1e-12);
    assert_eq!(pooled.n, 400);
}

#[test]
fn white_noise_stays_inside_the_99_percent_band() {
    let n = 20_000;
    let e = Gauss(7).vec(n);
    let c = whiteness(&e, 200, 0.015);
    assert!((c.band - 2.58 / (n as f64).sqrt()).abs() < 1e-12);
    assert!((c.r[0] - 1.0).abs() < 1e-12);
    assert_eq!(c.lags_s.len(), 201);
    assert!((c.lags_s[200] - 3.0).abs() < 1e-9);
    // About 1 % of the lags fall outside by chance.
    assert!(c.outside_fraction <= 0.04, "{} outside", c.outside_fraction);
    // An independent input too.
    let u = Gauss(99).vec(n);
    let x = cross_whiteness("u", &e, &u, 100, 0.015);
    assert_eq!(x.r.len(), 201);
    assert!(x.outside_fraction <= 0.04, "{} outside", x.outside_fraction);
}

#[test]
fn a_coloured_residual_fails_whiteness() {
    // First-order low-pass noise: strongly autocorrelated.
    let w = Gauss(3).vec(5000);
    let mut e = vec![0.0; w.len()];
    for i in 1..w.len() {
        e[i] = 0.95 * e[i - 1] + w[i];
    }
    let c = whiteness(&e, 50, 0.01);
    assert!(c.outside_fraction > 0.5, "{}", c.outside_fraction);
    assert!((c.r[1] - 0.95).abs() < 0.03, "{}", c.r[1]);
}

#[test]
fn cross_correlation_finds_the_delay_of_an_input() {
    // e(t) = u(t − 7): the input leads the residual by 7 samples, a peak at τ = +7.
    let u = Gauss(11).vec(4000);
    let e: Vec<f64> = (0..u.len()).map(|i| if i >= 7 { u[i - 7] } else { 0.0 }).collect();
    let c = cross_whiteness("u", &e, &u, 20, 0.01);
    assert!((c.lag_of_max_s - 0.07).abs() < 1e-9, "{}", c.lag_of_max_s);
    assert!(c.max_abs > 0.99);
    let r = cross_correlation(&e, &u, 20);
    assert_eq!(r.len(), 41);
    assert!(r[20 + 7] > 0.99 && r[20 - 7].abs() < 0.1);
}

#[test]
fn a_sine_residual_shows_its_frequency_in_the_spectrum() {
    let dt = 0.015;
    let e: Vec<f64> = (0..4000).map(|i| 12.0 * (TAU * 9.0 * i as f64 * dt).sin()).collect();
    let s = residual_spectrum(&e, dt, 25.0, 3);
    let p = s.peaks[0];
    assert!((p.freq_hz - 9.0).abs() < 0.05, "{}", p.freq_hz);
    assert!((p.amp - 12.0).abs() < 1.5, "{}", p.amp);
    assert!(s.freqs_hz.last().is_some_and(|f| *f <= 25.0));
    assert_eq!(s.freqs_hz.len(), s.amps.len());
}

#[test]
fn binned_means_follow_a_linear_residual() {
    let x: Vec<f64> = (0..1000).map(|i| -0.1 + 0.2 * i as f64 / 999.0).collect();
    let e: Vec<f64> = x.iter().map(|v| 500.0 * v).collect();
    let b = binned("stroke_rate_mps", &x, &e, 10);
    assert_eq!(b.centers.len(), 10);
    assert_eq!(b.count.iter().sum::<usize>(), 1000);
    for j in 0..10 {
        assert!(
            (b.mean[j] - 500.0 * b.centers[j]).abs() < 0.5,
            "bin {j}: {} vs {}",
            b.mean[j],
            b.centers[j]
        );
        assert!(b.std[j] < 6.0);
    }
    // A gap leaves an empty bin: NaN mean (null in JSON), count 0.
    let x2 = [0.0, 0.1, 0.9, 1.0];
    let b = binned("x", &x2, &[1.0, 1.0, 2.0, 2.0], 5);
    assert_eq!(b.count, vec![2, 0, 0, 0, 2]);
    assert!(b.mean[2].is_nan());
    let json = serde_json::to_string(&b).unwrap();
    assert!(json.contains("null"));
}

/// A synthetic irregular log: wave-1 heave, stroke following it, a model that is off by a
/// known offset plus a 9 Hz ringing on the hookload.
fn synthetic() -> (Experiment, Prediction) {
    let mut g = Gauss(5);
    let mut t = Vec::new();
    let mut x = 0.0;
    while x < 120.0 {
        t.push(x);
        x += 0.015 + 0.004 * g.uniform();
    }
    let n = t.len();
    let heave: Vec<f64> = t.iter().map(|&t| 0.1 * (TAU * 0.1 * t).sin()).collect();
    let stroke: Vec<f64> = heave.iter().map(|z| 0.5 - z).collect();
    let hook: Vec<f64> = t.iter().map(|&t| 1900.0 + 300.0 * (TAU * 0.1 * t).cos()).collect();
    let p: Vec<f64> = stroke.iter().map(|s| 6.0 + 0.3 * (s - 0.5)).collect();
    let exp = Experiment {
        name: "synthetic.csv".into(),
        t_plc: t.clone(),
        drive_sp: None,
        stroke_observer: false,
        speed_noise_rpm: crowntwin::sim::sensors::SPEED_NOISE_RPM,
        t: t.clone(),
        heave_vel: t.iter().map(|&t| 0.1 * TAU * 0.1 * (TAU * 0.1 * t).cos()).collect(),
        heave,
        rack: vec![0.0; n],
        measured: [
            Some(hook.clone()),
            Some(p.clone()),
            Some(p.clone()),
            Some(stroke.clone()),
            None,
        ],
        setup: RigSetup {
            air_pressure_pa: 6e5,
            stroke_m: 0.5,
            heave_m: 0.0,
            rack_force_n: 0.0,
            drive_inertia_kg: 0.0,
        },
        start: crowntwin::identify::replay::Start::Rest,
    };
    let ring: Vec<f64> = t.iter().map(|&t| 20.0 * (TAU * 9.0 * t).sin()).collect();
    let pred = Prediction {
        out: [
            hook.iter().zip(&ring).map(|(h, r)| h - 10.0 - r).collect(),
            p.clone(),
            p.iter().map(|v| v + 0.01).collect(),
            stroke.clone(),
            vec![0.0; n],
        ],
        stroke_rate: vec![0.0; n],
        friction: vec![0.0; n],
        len: n,
        diverged: false,
        cause: None,
    };
    (exp, pred)
}

#[test]
fn analysis_of_a_synthetic_log() {
    let (exp, pred) = synthetic();
    let opts = FitOptions::for_model(&Model::default());
    let mo = MetricsOptions::default();
    let m = analyse(std::slice::from_ref(&exp), std::slice::from_ref(&pred), &opts, &mo);
    let h = m.pooled_segment("heldout").unwrap();
    let sp = split_of(&exp, &opts);
    assert_eq!(h.samples, sp.end - sp.split);
    // Hookload: residual = 10 + 20 sin(2π 9 t): bias 10, RMS √(100 + 200).
    let hk = &h.channels["wt002_hook_N"];
    assert!((hk.bias - 10.0).abs() < 0.5, "{}", hk.bias);
    assert!((hk.rms - 300f64.sqrt()).abs() < 0.5, "{}", hk.rms);
    assert!(hk.fit_pct > 90.0 && hk.fit_pct < 100.0);
    assert!((h.channels["pt001_air_bar"].fit_pct - 100.0).abs() < 1e-9);
    assert!((h.channels["pt002_fluid_bar"].bias + 0.01).abs() < 1e-9);
    assert!(
        !h.channels.contains_key("wt003_wob_N"),
        "a channel the log lacks is left out"
    );
    // Regimes partition the segment.
    let sum = |kind: &str| {
        h.regimes
            .iter()
            .filter(|r| r.kind == kind)
            .map(|r| r.samples)
            .sum::<usize>()
    };
    assert_eq!(sum("speed"), h.samples);
    assert_eq!(sum("stroke"), h.samples);
    assert_eq!(sum("time"), h.samples);
    assert!(sum("direction") <= h.samples && sum("direction") + 5 >= h.samples);
    assert_eq!(h.regimes.iter().filter(|r| r.kind == "stroke").count(), 5);
    // The wave's peak stroke rate is 2π·0.1·0.1 = 6.3 cm/s: some samples near zero, most sliding.
    let near = h.regimes.iter().find(|r| r.name.starts_with("near zero")).unwrap();
    assert!(
        near.samples > h.samples / 10 && near.samples < h.samples / 2,
        "{}",
        near.samples
    );
    // Training and whole segments too.
    assert_eq!(m.pooled_segment("training").unwrap().samples, sp.split - sp.start);
    assert_eq!(m.pooled_segment("whole").unwrap().samples, sp.end - sp.start);
    // The residual analysis runs on the uniform grid and finds the 9 Hz ringing.
    let r = m.experiments[0].residuals.as_ref().unwrap();
    assert!((r.dt_s - 0.017).abs() < 0.002, "{}", r.dt_s);
    let c = r.channels.iter().find(|c| c.channel == "wt002_hook_N").unwrap();
    assert!(
        (c.spectrum.peaks[0].freq_hz - 9.0).abs() < 0.1,
        "{:?}",
        c.spectrum.peaks
    );
    assert!(c.autocorrelation.outside_fraction > 0.5, "a sine is not white");
    assert_eq!(c.cross.len(), 4);
    assert_eq!(c.binned.len(), 4);
    // Serialises, with NaN as null.
    let json = serde_json::to_string(&m).unwrap();
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert!(v["pooled"][0]["channels"]["wt002_hook_N"]["fit_pct"].is_number());
}

#[test]
fn a_diverged_prediction_is_measured_on_the_samples_it_reached() {
    let (exp, mut pred) = synthetic();
    let keep = exp.t.len() * 3 / 4;
    for o in pred.out.iter_mut() {
        o.truncate(keep);
    }
    pred.len = keep;
    pred.diverged = true;
    let opts = FitOptions::for_model(&Model::default());
    let m = analyse(
        std::slice::from_ref(&exp),
        std::slice::from_ref(&pred),
        &opts,
        &MetricsOptions::default(),
    );
    let e = &m.experiments[0];
    assert!(e.diverged);
    assert_eq!(e.predicted, keep);
    let h = e.segment("heldout").unwrap();
    assert_eq!(h.samples, keep - split_of(&exp, &opts).split);
    // An empty prediction gives empty segments, not a panic.
    let empty = Prediction::default();
    let m = analyse(
        std::slice::from_ref(&exp),
        std::slice::from_ref(&empty),
        &opts,
        &MetricsOptions::default(),
    );
    assert_eq!(m.pooled_segment("heldout").unwrap().samples, 0);
    assert!(m.experiments[0].residuals.is_none());
}
