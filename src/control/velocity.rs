//! Stroke-rate estimates for the friction feed-forward, from measured signals only.
//!
//! Sign convention: the stroke rate v = ż_c − ż_p, extending + (docs/rig.md §3). The MRU measures
//! the platform heave velocity ż_p; the wire encoder GT001 the stroke s.
//!
//! - `mru` (the thesis's PLC, Fig. 4.4): v = −ż_p,MRU, the crown block assumed still. The MRU's
//!   heave filter leads the true heave by about 2ζω0/ω (10° at wave 2's 0.08 Hz, 0.35 s), so
//!   its reversals come early.
//! - `encoder` (§7.3's recommendation): the backward difference of GT001 through a first-order
//!   low-pass of time constant τ. GT001's steps are 0.082 mm: at 2 ms one step is 41 mm/s, so
//!   the low-pass is not optional; it costs about τ of delay.
//! - `fused`: a complementary observer that takes the shape from the MRU and the level from the
//!   encoder: ŝ' = v̂ + k1·(s − ŝ), v̂ = −ż_p,MRU + b̂, b̂' = k2·(s − ŝ), with the double pole
//!   (σ + ω_o)², k1 = 2ω_o, k2 = ω_o². The MRU's slowly varying error e reaches v̂ as
//!   e·σ²/(σ + ω_o)² (−44 dB at 0.08 Hz for ω_o = 2π·1 Hz), the encoder's quantisation as
//!   ω_o times its position noise; no low-pass delay on the fast part.

use serde::{Deserialize, Serialize};

/// Which signal feeds the friction estimate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum VelocitySource {
    /// MRU heave velocity, sign inverted.
    #[default]
    Mru,
    /// Derivative of the wire encoder, low-passed.
    Encoder,
    /// Complementary MRU + encoder observer.
    Fused,
}

impl VelocitySource {
    /// Short id.
    pub fn as_str(self) -> &'static str {
        match self {
            VelocitySource::Mru => "mru",
            VelocitySource::Encoder => "encoder",
            VelocitySource::Fused => "fused",
        }
    }
}

/// Settings of the estimators.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VelocityParams {
    /// Low-pass time constant on the encoder derivative, s.
    pub encoder_tau_s: f64,
    /// Observer bandwidth ω_o/2π of the fused estimate, Hz.
    pub observer_hz: f64,
}

impl Default for VelocityParams {
    fn default() -> Self {
        VelocityParams {
            encoder_tau_s: 0.01,
            observer_hz: 1.0,
        }
    }
}

/// The estimator's state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VelocityEstimator {
    source: VelocitySource,
    p: VelocityParams,
    last_s: Option<f64>,
    v_enc: f64,
    s_hat: f64,
    b_hat: f64,
    v_hat: f64,
}

impl VelocityEstimator {
    /// At rest.
    pub fn new(source: VelocitySource, p: VelocityParams) -> VelocityEstimator {
        VelocityEstimator {
            source,
            p,
            last_s: None,
            v_enc: 0.0,
            s_hat: 0.0,
            b_hat: 0.0,
            v_hat: 0.0,
        }
    }

    /// The source.
    pub fn source(&self) -> VelocitySource {
        self.source
    }

    /// Last estimate, m/s.
    pub fn value(&self) -> f64 {
        self.v_hat
    }

    /// One PLC cycle of `dt` with the encoder's stroke and the MRU's heave velocity; returns the
    /// stroke-rate estimate, m/s.
    pub fn update(&mut self, stroke_m: f64, mru_vel_mps: f64, dt: f64) -> f64 {
        let v_mru = -mru_vel_mps;
        let first = self.last_s.is_none();
        // Encoder derivative through the first-order low-pass (exact discretisation).
        if let Some(s0) = self.last_s {
            let d = (stroke_m - s0) / dt.max(1e-12);
            let a = 1.0 - (-dt / self.p.encoder_tau_s.max(1e-9)).exp();
            self.v_enc += a * (d - self.v_enc);
        }
        self.last_s = Some(stroke_m);
        // Complementary observer, forward Euler at the PLC rate (ω_o·dt ≪ 1).
        if first {
            self.s_hat = stroke_m;
        } else {
            let wo = std::f64::consts::TAU * self.p.observer_hz;
            let innov = stroke_m - self.s_hat;
            self.s_hat += dt * (v_mru + self.b_hat + 2.0 * wo * innov);
            self.b_hat += dt * wo * wo * innov;
        }
        self.v_hat = match self.source {
            VelocitySource::Mru => v_mru,
            VelocitySource::Encoder => self.v_enc,
            VelocitySource::Fused => v_mru + self.b_hat,
        };
        self.v_hat
    }
}
