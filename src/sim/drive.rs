//! The active drive (RIG.md §1, §4; thesis §5.3, §6.4): Siemens 1FT6 servo motor, planetary
//! gear 50, pinion of 50 mm pitch diameter on a rack fixed to the crown block.
//!
//! Sign convention: positive motor torque pushes the crown block up (+ rack force); motor
//! speed is + when the stroke extends, ω_rpm = v·(gear/r_p)·60/(2π).
//!
//! - Torque setpoint → motor torque through the drive's inner torque loop (125 µs cycle),
//!   modelled as a first-order lag; limited to the gearbox's maximum (40 Nm out → 1.6 kN).
//! - Gear friction at the motor (eq. 6.1): T_f(ω) = 3.615e-12ω³ − 1.972e-8ω² + 4.704e-5ω +
//!   0.08957 Nm (ω in rpm, |ω|, opposing the speed), with a slow drift of ±0.025 Nm (±50 N at
//!   the rack) that the thesis saw with running conditions (§6.4).
//! - The PLC adds the nominal T_f from a lookup on the measured speed, zero inside ±5 rpm.
//! - Rack force (before the drive's own inertia): F = (η·τ_m − T_f)·gear/r_p. The drive's
//!   inertia (motor + gear, reflected: (J_m + J_g)·(gear/r_p)² ≈ 108 kg) is handed to the
//!   plant as inertia on the stroke coordinate.

use serde::{Deserialize, Serialize};

/// rpm of the motor per m/s of stroke rate.
pub fn rpm_per_mps(p: &DriveParams) -> f64 {
    p.gear / p.pinion_radius_m * 60.0 / std::f64::consts::TAU
}

/// Drive parameters (Table 5.1 and §5.3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveParams {
    /// Gear ratio.
    pub gear: f64,
    /// Pinion pitch radius, m.
    pub pinion_radius_m: f64,
    /// Gear efficiency: 14.1 Nm rated at the gearbox from 0.3 Nm × 50.
    pub efficiency: f64,
    /// Motor rotor inertia, kg·m² (Table 5.1).
    pub motor_inertia_kgm2: f64,
    /// Gearbox inertia referred to the motor, kg·m² (Table 5.1).
    pub gear_inertia_kgm2: f64,
    /// Time constant of the inner torque loop, s.
    pub torque_lag_s: f64,
    /// Maximum motor torque, Nm (40 Nm at the gearbox output / 50).
    pub max_torque_nm: f64,
    /// Amplitude of the gear-friction drift, Nm.
    pub friction_drift_nm: f64,
    /// Period of the drift, s.
    pub friction_drift_period_s: f64,
    /// Dead band of the PLC's friction compensation, rpm.
    pub deadband_rpm: f64,
    /// Offset the operator tuned into the compensation, Nm, direction dependent (§6.4).
    pub comp_offset_nm: f64,
}

impl Default for DriveParams {
    fn default() -> Self {
        DriveParams {
            gear: 50.0,
            pinion_radius_m: 0.025,
            efficiency: 0.94,
            motor_inertia_kgm2: 0.21e-4,
            gear_inertia_kgm2: 0.06e-4,
            torque_lag_s: 0.4e-3,
            max_torque_nm: 0.8,
            friction_drift_nm: 0.0125,
            friction_drift_period_s: 400.0,
            deadband_rpm: 5.0,
            comp_offset_nm: 0.0,
        }
    }
}

impl DriveParams {
    /// Inertia of motor and gear reflected onto the stroke, kg.
    pub fn reflected_inertia_kg(&self) -> f64 {
        (self.motor_inertia_kgm2 + self.gear_inertia_kgm2) * (self.gear / self.pinion_radius_m).powi(2)
    }

    /// Rack force per motor newton-metre (ideal gear), N/Nm.
    pub fn force_per_torque(&self) -> f64 {
        self.gear / self.pinion_radius_m
    }
}

/// Nominal gear friction magnitude at the motor, Nm, for |ω| in rpm (eq. 6.1).
pub fn gear_friction_nm(rpm_abs: f64) -> f64 {
    ((3.615e-12 * rpm_abs - 1.972e-8) * rpm_abs + 4.704e-5) * rpm_abs + 0.08957
}

/// The drive's state.
#[derive(Debug, Clone)]
pub struct Drive {
    /// Parameters.
    pub p: DriveParams,
    torque_nm: f64,
    phase: f64,
}

/// What the drive did in a step.
#[derive(Debug, Clone, Copy, Default)]
pub struct DriveOutput {
    /// Rack force before the drive's inertia, N.
    pub force_n: f64,
    /// Motor torque, Nm.
    pub motor_torque_nm: f64,
    /// Motor speed, rpm.
    pub speed_rpm: f64,
    /// Friction compensation the PLC added, Nm.
    pub compensation_nm: f64,
    /// Whether the torque limit clipped the command.
    pub saturated: bool,
}

impl Drive {
    /// A drive at rest; `phase` sets where the friction drift starts.
    pub fn new(p: DriveParams, phase: f64) -> Drive {
        Drive {
            p,
            torque_nm: 0.0,
            phase,
        }
    }

    /// The PLC's compensation lookup for a measured speed (zero inside the dead band), Nm.
    pub fn compensation_nm(&self, measured_rpm: f64) -> f64 {
        if measured_rpm.abs() <= self.p.deadband_rpm {
            0.0
        } else {
            measured_rpm.signum() * (gear_friction_nm(measured_rpm.abs()) + self.p.comp_offset_nm)
        }
    }

    /// Advances by `h` with the controller's torque setpoint (Nm, without compensation), the
    /// measured speed the PLC sees (rpm), the true stroke rate (m/s) and time t.
    pub fn step(&mut self, torque_sp_nm: f64, measured_rpm: f64, stroke_rate_mps: f64, t: f64, h: f64) -> DriveOutput {
        let comp = self.compensation_nm(measured_rpm);
        let cmd = torque_sp_nm + comp;
        let limited = cmd.clamp(-self.p.max_torque_nm, self.p.max_torque_nm);
        let a = 1.0 - (-h / self.p.torque_lag_s).exp();
        self.torque_nm += a * (limited - self.torque_nm);
        let rpm = stroke_rate_mps * rpm_per_mps(&self.p);
        let drift =
            self.p.friction_drift_nm * (std::f64::consts::TAU * t / self.p.friction_drift_period_s + self.phase).sin();
        // Friction opposes the speed; smooth over 1 rpm at standstill.
        let dir = rpm / (rpm * rpm + 1.0).sqrt();
        let friction = dir * (gear_friction_nm(rpm.abs()) + drift);
        let force = (self.p.efficiency * self.torque_nm - friction) * self.p.force_per_torque();
        DriveOutput {
            force_n: force,
            motor_torque_nm: self.torque_nm,
            speed_rpm: rpm,
            compensation_nm: comp,
            saturated: limited != cmd,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_numbers() {
        let p = DriveParams::default();
        // §5.3: rated 0.3 Nm → 564 N at the rack; max 40 Nm gearbox → 1.6 kN.
        assert!((0.3 * p.efficiency * p.force_per_torque() - 564.0).abs() < 2.0);
        assert!((p.max_torque_nm * p.force_per_torque() - 1600.0).abs() < 1.0);
        // RIG.md §3: ≈100 kg reflected.
        assert!((p.reflected_inertia_kg() - 108.0).abs() < 0.5);
        // Eq. 6.1 at 0 rpm: 0.0896 Nm ≈ 179 N at the rack.
        assert!((gear_friction_nm(0.0) * p.force_per_torque() - 179.1).abs() < 0.5);
    }

    #[test]
    fn follow_mode_leaves_only_the_drift_outside_the_dead_band() {
        let mut d = Drive::new(
            DriveParams {
                friction_drift_nm: 0.0,
                ..Default::default()
            },
            0.0,
        );
        let v = 0.1;
        let rpm = v * rpm_per_mps(&d.p);
        let mut out = DriveOutput::default();
        for i in 0..100 {
            out = d.step(0.0, rpm, v, i as f64 * 1e-3, 1e-3);
        }
        // Compensation cancels friction up to the efficiency loss on the compensating torque.
        let residual = out.force_n;
        let expected = -(1.0 - d.p.efficiency) * gear_friction_nm(rpm) * d.p.force_per_torque();
        assert!((residual - expected).abs() < 1.0, "{residual} vs {expected}");
    }
}
