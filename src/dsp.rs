//! Signal utilities shared by runs, plots and identification: statistics, uniform resampling,
//! a radix-2 FFT and the single-sided amplitude spectrum with a Hann window (as the thesis's
//! Fig. 7.6, which applied a Hanning window against leakage).

use std::f64::consts::TAU;

/// Mean, RMS about the mean, min and max of a slice (NaN for an empty one).
pub fn stats(x: &[f64]) -> (f64, f64, f64, f64) {
    if x.is_empty() {
        return (f64::NAN, f64::NAN, f64::NAN, f64::NAN);
    }
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let rms = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    let min = x.iter().copied().fold(f64::INFINITY, f64::min);
    let max = x.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (mean, rms, min, max)
}

/// Linear resampling of (t, y) onto a uniform grid of step dt from t[0].
pub fn resample(t: &[f64], y: &[f64], dt: f64) -> Vec<f64> {
    if t.len() < 2 {
        return y.to_vec();
    }
    let n = ((t[t.len() - 1] - t[0]) / dt).floor() as usize + 1;
    let mut out = Vec::with_capacity(n);
    let mut j = 0;
    for i in 0..n {
        let ti = t[0] + i as f64 * dt;
        while j + 2 < t.len() && t[j + 1] < ti {
            j += 1;
        }
        let (t0, t1) = (t[j], t[j + 1]);
        let a = if t1 > t0 {
            ((ti - t0) / (t1 - t0)).clamp(0.0, 1.0)
        } else {
            0.0
        };
        out.push(y[j] + a * (y[j + 1] - y[j]));
    }
    out
}

/// In-place radix-2 FFT of (re, im); length must be a power of two.
pub fn fft(re: &mut [f64], im: &mut [f64]) {
    let n = re.len();
    debug_assert!(n.is_power_of_two() && im.len() == n);
    let mut j = 0;
    for i in 1..n {
        let mut bit = n >> 1;
        while j & bit != 0 {
            j ^= bit;
            bit >>= 1;
        }
        j |= bit;
        if i < j {
            re.swap(i, j);
            im.swap(i, j);
        }
    }
    let mut len = 2;
    while len <= n {
        let ang = -TAU / len as f64;
        let (ws, wc) = ang.sin_cos();
        for start in (0..n).step_by(len) {
            let (mut cr, mut ci) = (1.0, 0.0);
            for k in 0..len / 2 {
                let (a, b) = (start + k, start + k + len / 2);
                let tr = re[b] * cr - im[b] * ci;
                let ti = re[b] * ci + im[b] * cr;
                re[b] = re[a] - tr;
                im[b] = im[a] - ti;
                re[a] += tr;
                im[a] += ti;
                let ncr = cr * wc - ci * ws;
                ci = cr * ws + ci * wc;
                cr = ncr;
            }
        }
        len <<= 1;
    }
}

/// Single-sided amplitude spectrum of a uniformly sampled signal (mean removed, Hann window,
/// amplitude-corrected so a sine of amplitude A shows as A): (frequencies Hz, amplitudes).
pub fn amplitude_spectrum(y: &[f64], dt: f64) -> (Vec<f64>, Vec<f64>) {
    let n = y.len();
    if n < 4 {
        return (Vec::new(), Vec::new());
    }
    let mean = y.iter().sum::<f64>() / n as f64;
    let m = n.next_power_of_two();
    let mut re = vec![0.0; m];
    let mut im = vec![0.0; m];
    let mut wsum = 0.0;
    for (i, v) in y.iter().enumerate() {
        let w = 0.5 - 0.5 * (TAU * i as f64 / (n - 1) as f64).cos();
        re[i] = (v - mean) * w;
        wsum += w;
    }
    fft(&mut re, &mut im);
    let freqs = (0..=m / 2).map(|k| k as f64 / (m as f64 * dt)).collect();
    let amps = (0..=m / 2)
        .map(|k| 2.0 * (re[k] * re[k] + im[k] * im[k]).sqrt() / wsum)
        .collect();
    (freqs, amps)
}

/// Frequency of the largest amplitude within [f_lo, f_hi].
pub fn peak_in(freqs: &[f64], amps: &[f64], f_lo: f64, f_hi: f64) -> Option<f64> {
    freqs
        .iter()
        .zip(amps)
        .filter(|(f, _)| **f >= f_lo && **f <= f_hi)
        .max_by(|a, b| a.1.total_cmp(b.1))
        .map(|(f, _)| *f)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spectrum_finds_a_sine_with_its_amplitude() {
        let dt = 0.01;
        let y: Vec<f64> = (0..10_000)
            .map(|i| 3.0 * (TAU * 9.0 * i as f64 * dt).sin() + 1.0)
            .collect();
        let (f, a) = amplitude_spectrum(&y, dt);
        let peak = peak_in(&f, &a, 1.0, 40.0).unwrap();
        assert!((peak - 9.0).abs() < 0.02, "{peak}");
        let amax = a.iter().copied().fold(0.0, f64::max);
        assert!((amax - 3.0).abs() < 0.3, "{amax}");
    }
}
