//! The active drive (docs/rig.md §1, §4; thesis §5.3, Table 5.1, §6.4): Siemens 1FT6 servo motor,
//! two-stage planetary gear 50, pinion of 50 mm pitch diameter on a rack fixed to the crown
//! block.
//!
//! Sign convention: positive motor torque pushes the crown block up (+ rack force, + stroke);
//! motor speed is + when the stroke extends, ω_rpm = v·(gear/r_p)·60/(2π).
//!
//! - Torque setpoint → motor torque through the drive's inner torque loop (125 µs cycle, §6.4,
//!   Fig. 6.17c), modelled as a first-order lag.
//! - Limits (§5.3, eq. 5.2–5.3, Table 5.1): the gearbox's maximum output torque 40 Nm →
//!   F_max = 40 Nm·2/d_p = 1.6 kN at the rack (a hard clamp on the commanded torque); the rated
//!   output 14.1 Nm (0.3 Nm × 50 × η) → 564 N continuous, enforced like a drive's I²t monitor:
//!   a thermal state θ̇ = ((F/F_rated)² − θ)/τ_th, and while θ ≥ 1 the force is clamped to the
//!   rated 564 N until θ has cooled below 0.9.
//! - Gear friction at the motor (eq. 6.1): T_f(ω) = 3.615e-12ω³ − 1.972e-8ω² + 4.704e-5ω +
//!   0.08957 Nm (ω in rpm, |ω|), opposing the speed. It is direction dependent and drifts
//!   slowly with running conditions (§6.4: "more than 50 N in each direction", 0.025 Nm at the
//!   motor): T_f,±(ω, t) = T_f(|ω|) ± a/2 + d_±(t), with a constant asymmetry a between the
//!   two directions and a slow drift d_± = A·sin(2πt/P + φ_±), independent phases per direction.
//! - The PLC's compensation (§6.4): the nominal T_f from a lookup table on the measured |speed|
//!   (points computed from eq. 6.1 every `lookup_step_rpm`, linear interpolation), added with
//!   the sign of the speed, zero between −5 and +5 rpm, plus the operator's direction-dependent
//!   offsets (`comp_offset_pos_nm`, `comp_offset_neg_nm`).
//! - Rack force (before the drive's own inertia): F = (η·τ_m − T_f)·gear/r_p. The drive's
//!   inertia (motor + gear, reflected: (J_m + J_g)·(gear/r_p)² ≈ 108 kg) is handed to the
//!   plant as inertia on the stroke coordinate ([`crate::sim::plant::RigSetup::drive_inertia_kg`]).

use serde::{Deserialize, Serialize};
use std::f64::consts::TAU;

/// rpm of the motor per m/s of stroke rate: gear/r_p·60/(2π).
pub fn rpm_per_mps(p: &DriveParams) -> f64 {
    p.gear / p.pinion_radius_m * 60.0 / TAU
}

/// Drive parameters (Table 5.1 and §5.3).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveParams {
    /// Gear ratio (Table 5.1).
    pub gear: f64,
    /// Pinion pitch radius, m (module 2, 25 teeth: d_p = 50 mm).
    pub pinion_radius_m: f64,
    /// Gear efficiency: 14.1 Nm rated at the gearbox from 0.3 Nm × 50.
    pub efficiency: f64,
    /// Motor rotor inertia, kg·m² (Table 5.1).
    pub motor_inertia_kgm2: f64,
    /// Gearbox inertia referred to the motor, kg·m² (Table 5.1).
    pub gear_inertia_kgm2: f64,
    /// Time constant of the inner torque loop, s.
    pub torque_lag_s: f64,
    /// Maximum rack force, N (gearbox maximum output 40 Nm, eq. 5.3).
    pub max_force_n: f64,
    /// Continuous (rated) rack force, N (rated output 14.1 Nm, eq. 5.2).
    pub rated_force_n: f64,
    /// Thermal time constant of the I²t monitor, s (not in the thesis; an assumption).
    pub thermal_tau_s: f64,
    /// Amplitude of the slow gear-friction drift per direction, Nm (§6.4: 0.025 Nm ≈ 50 N).
    pub friction_drift_nm: f64,
    /// Period of the drift, s (not in the thesis; "slowly", over a run).
    pub friction_drift_period_s: f64,
    /// Constant difference between the two directions' friction, Nm (+ adds to the
    /// extending direction, removes from the retracting one, half each).
    pub friction_asymmetry_nm: f64,
    /// Dead band of the PLC's friction compensation, rpm (§6.4: ±5 rpm).
    pub deadband_rpm: f64,
    /// Spacing of the PLC's lookup points, rpm.
    pub lookup_step_rpm: f64,
    /// Last lookup point, rpm (rated speed 6000 rpm, Table 5.1).
    pub lookup_max_rpm: f64,
    /// Offset the operator tuned into the compensation for the extending direction, Nm (§6.4).
    pub comp_offset_pos_nm: f64,
    /// Offset the operator tuned into the compensation for the retracting direction, Nm.
    pub comp_offset_neg_nm: f64,
}

impl Default for DriveParams {
    fn default() -> Self {
        DriveParams {
            gear: super::rig::GEAR_RATIO,
            pinion_radius_m: super::rig::PINION_RADIUS_M,
            efficiency: 0.94,
            motor_inertia_kgm2: 0.21e-4,
            gear_inertia_kgm2: 0.06e-4,
            torque_lag_s: 0.4e-3,
            max_force_n: super::rig::MAX_RACK_FORCE_N,
            rated_force_n: 564.0,
            thermal_tau_s: 300.0,
            friction_drift_nm: 0.0125,
            friction_drift_period_s: 400.0,
            friction_asymmetry_nm: 0.0,
            deadband_rpm: 5.0,
            lookup_step_rpm: 250.0,
            lookup_max_rpm: 6000.0,
            comp_offset_pos_nm: 0.0,
            comp_offset_neg_nm: 0.0,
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

    /// Motor torque setpoint for a rack force, through the gear with its efficiency, Nm:
    /// τ = F / (η·gear/r_p). The inverse of the drive's force law without friction.
    pub fn torque_for_force(&self, force_n: f64) -> f64 {
        force_n / (self.efficiency * self.force_per_torque())
    }

    /// Rack force of a motor torque through the gear with its efficiency, N.
    pub fn force_for_torque(&self, torque_nm: f64) -> f64 {
        torque_nm * self.efficiency * self.force_per_torque()
    }
}

/// Nominal gear friction magnitude at the motor, Nm, for |ω| in rpm (eq. 6.1).
pub fn gear_friction_nm(rpm_abs: f64) -> f64 {
    ((3.615e-12 * rpm_abs - 1.972e-8) * rpm_abs + 4.704e-5) * rpm_abs + 0.08957
}

/// The PLC's friction-compensation lookup table (§6.4): points of eq. 6.1, linear in between.
#[derive(Debug, Clone, PartialEq)]
pub struct CompensationTable {
    step_rpm: f64,
    points_nm: Vec<f64>,
    deadband_rpm: f64,
    offset_pos_nm: f64,
    offset_neg_nm: f64,
}

impl CompensationTable {
    /// The table the PLC holds for these drive parameters.
    pub fn new(p: &DriveParams) -> CompensationTable {
        let step = p.lookup_step_rpm.max(1.0);
        let n = (p.lookup_max_rpm / step).ceil().max(1.0) as usize;
        let points_nm = (0..=n).map(|i| gear_friction_nm(i as f64 * step)).collect();
        CompensationTable {
            step_rpm: step,
            points_nm,
            deadband_rpm: p.deadband_rpm,
            offset_pos_nm: p.comp_offset_pos_nm,
            offset_neg_nm: p.comp_offset_neg_nm,
        }
    }

    /// Compensation torque for a measured speed, Nm: +T for + speed, −T for − speed, zero
    /// inside the dead band; held at the last point beyond the table.
    pub fn lookup(&self, measured_rpm: f64) -> f64 {
        let a = measured_rpm.abs();
        // NaN speeds (a broken channel) fall in the dead band too.
        if a.is_nan() || a <= self.deadband_rpm {
            return 0.0;
        }
        let x = a / self.step_rpm;
        let i = x.floor() as usize;
        let last = self.points_nm.len() - 1;
        let mag = if i >= last {
            self.points_nm[last]
        } else {
            let f = x - i as f64;
            self.points_nm[i] + f * (self.points_nm[i + 1] - self.points_nm[i])
        };
        if measured_rpm > 0.0 {
            mag + self.offset_pos_nm
        } else {
            -(mag + self.offset_neg_nm)
        }
    }
}

/// The drive's state.
#[derive(Debug, Clone)]
pub struct Drive {
    /// Parameters.
    pub p: DriveParams,
    table: CompensationTable,
    torque_nm: f64,
    phase: f64,
    thermal: f64,
    derated: bool,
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
    /// Gear friction at the motor, Nm (signed, opposing the speed).
    pub friction_nm: f64,
    /// Whether a limit (maximum, or rated when derated) clipped the command.
    pub saturated: bool,
    /// Whether the I²t monitor holds the drive at its rated force.
    pub derated: bool,
    /// Thermal state of the I²t monitor (1 = rated force continuously).
    pub thermal: f64,
}

impl Drive {
    /// A drive at rest; `phase` sets where the friction drift starts.
    pub fn new(p: DriveParams, phase: f64) -> Drive {
        Drive {
            table: CompensationTable::new(&p),
            p,
            torque_nm: 0.0,
            phase,
            thermal: 0.0,
            derated: false,
        }
    }

    /// The PLC's compensation lookup for a measured speed (zero inside the dead band), Nm.
    pub fn compensation_nm(&self, measured_rpm: f64) -> f64 {
        self.table.lookup(measured_rpm)
    }

    /// Present motor torque limit, Nm: the maximum, or the rated while the I²t monitor derates.
    pub fn torque_limit_nm(&self) -> f64 {
        let f = if self.derated {
            self.p.rated_force_n
        } else {
            self.p.max_force_n
        };
        self.p.torque_for_force(f)
    }

    /// The true gear friction at the motor for a speed at time t, Nm (signed, opposing it).
    pub fn gear_friction_at(&self, rpm: f64, t: f64) -> f64 {
        let p = &self.p;
        let w = TAU * t / p.friction_drift_period_s.max(1e-9);
        let drift_pos = p.friction_drift_nm * (w + self.phase).sin();
        let drift_neg = p.friction_drift_nm * (w + self.phase + 2.0).sin();
        let pos = (gear_friction_nm(rpm.abs()) + 0.5 * p.friction_asymmetry_nm + drift_pos).max(0.0);
        let neg = (gear_friction_nm(rpm.abs()) - 0.5 * p.friction_asymmetry_nm + drift_neg).max(0.0);
        // Friction opposes the speed; smooth over 1 rpm at standstill (the motor then holds).
        let dir = rpm / (rpm * rpm + 1.0).sqrt();
        if dir >= 0.0 { dir * pos } else { dir * neg }
    }

    /// Advances by `h` with the controller's torque setpoint (Nm, without compensation), the
    /// measured speed the PLC sees (rpm), the true stroke rate (m/s) and time t. The PLC's
    /// compensation lookup is added to the setpoint.
    pub fn step(&mut self, torque_sp_nm: f64, measured_rpm: f64, stroke_rate_mps: f64, t: f64, h: f64) -> DriveOutput {
        let comp = self.compensation_nm(measured_rpm);
        let mut out = self.step_setpoint(torque_sp_nm + comp, stroke_rate_mps, t, h);
        out.compensation_nm = comp;
        out
    }

    /// Advances by `h` from a total torque setpoint (compensation included, as the rig log's
    /// `drive_torque_sp_Nm`), the true stroke rate and time: what a model needs to run from a
    /// logged setpoint instead of the measured rack force.
    pub fn step_setpoint(&mut self, total_sp_nm: f64, stroke_rate_mps: f64, t: f64, h: f64) -> DriveOutput {
        let lim = self.torque_limit_nm();
        let limited = total_sp_nm.clamp(-lim, lim);
        let a = 1.0 - (-h / self.p.torque_lag_s.max(1e-9)).exp();
        self.torque_nm += a * (limited - self.torque_nm);
        let rpm = stroke_rate_mps * rpm_per_mps(&self.p);
        let friction = self.gear_friction_at(rpm, t);
        let force = (self.p.efficiency * self.torque_nm - friction) * self.p.force_per_torque();
        // I²t monitor on the motor torque (current), exact first-order update.
        let load = (self.p.force_for_torque(self.torque_nm) / self.p.rated_force_n).powi(2);
        let b = 1.0 - (-h / self.p.thermal_tau_s.max(1e-9)).exp();
        self.thermal += b * (load - self.thermal);
        if self.thermal >= 1.0 {
            self.derated = true;
        } else if self.thermal < 0.9 {
            self.derated = false;
        }
        DriveOutput {
            force_n: force,
            motor_torque_nm: self.torque_nm,
            speed_rpm: rpm,
            compensation_nm: 0.0,
            friction_nm: friction,
            saturated: limited != total_sp_nm,
            derated: self.derated,
            thermal: self.thermal,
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
        assert!((p.force_for_torque(0.3) - 564.0).abs() < 2.0);
        assert!((p.force_for_torque(Drive::new(p, 0.0).torque_limit_nm()) - 1600.0).abs() < 1e-9);
        // docs/rig.md §3: ≈100 kg reflected.
        assert!((p.reflected_inertia_kg() - 108.0).abs() < 0.5);
        // Eq. 6.1 at 0 rpm: 0.0896 Nm ≈ 179 N at the rack.
        assert!((gear_friction_nm(0.0) * p.force_per_torque() - 179.1).abs() < 0.5);
    }

    #[test]
    fn lookup_has_the_dead_band_and_follows_eq_6_1() {
        let d = Drive::new(DriveParams::default(), 0.0);
        assert_eq!(d.compensation_nm(4.9), 0.0);
        assert_eq!(d.compensation_nm(-5.0), 0.0);
        // On a lookup point the table is eq. 6.1; in between, linear interpolation errs by at
        // most h²/8·max|T_f''| over the interval: on [1000, 1250] rpm |T_f''| ≤ |6·3.615e-12·1000
        // − 2·1.972e-8| = 1.77e-8 Nm/rpm², so 250²/8·1.77e-8 = 1.38e-4 Nm (0.3 N at the rack).
        assert!((d.compensation_nm(1000.0) - gear_friction_nm(1000.0)).abs() < 1e-12);
        assert!((d.compensation_nm(-1130.0) + gear_friction_nm(1130.0)).abs() < 1.39e-4);
    }

    #[test]
    fn follow_mode_leaves_only_the_drift_outside_the_dead_band() {
        let p = DriveParams {
            friction_drift_nm: 0.0,
            friction_asymmetry_nm: 0.0,
            ..Default::default()
        };
        let mut d = Drive::new(p, 0.0);
        let v = 0.1;
        let rpm = v * rpm_per_mps(&d.p);
        let mut out = DriveOutput::default();
        for i in 0..100 {
            out = d.step(0.0, rpm, v, i as f64 * 1e-3, 1e-3);
        }
        // Compensation cancels friction up to the efficiency loss on the compensating torque.
        let residual = out.force_n;
        let expected = -(1.0 - d.p.efficiency) * d.compensation_nm(rpm) * d.p.force_per_torque();
        assert!((residual - expected).abs() < 1.0, "{residual} vs {expected}");
    }

    #[test]
    fn asymmetry_and_drift_stay_within_the_thesis_band() {
        // §6.4: the friction changes by about 50 N (0.025 Nm) in each direction.
        let d = Drive::new(DriveParams::default(), 0.3);
        let base = gear_friction_nm(600.0);
        for k in 0..400 {
            let t = k as f64;
            let pos = d.gear_friction_at(600.0, t) - base;
            let neg = -d.gear_friction_at(-600.0, t) - base;
            assert!(pos.abs() <= 0.0251 && neg.abs() <= 0.0251, "{pos} {neg}");
        }
    }

    #[test]
    fn i2t_derates_to_the_rated_force() {
        let p = DriveParams {
            thermal_tau_s: 1.0,
            friction_drift_nm: 0.0,
            ..Default::default()
        };
        let mut d = Drive::new(p, 0.0);
        let sp = p.torque_for_force(1200.0);
        let mut out = DriveOutput::default();
        for i in 0..5000 {
            out = d.step_setpoint(sp, 0.0, i as f64 * 1e-3, 1e-3);
        }
        // (1200/564)² ≈ 4.5 times the rated heating: derated within a second; the force is
        // then the rated 564 N (less the friction at standstill, which is smoothed to 0).
        assert!(out.derated);
        assert!((out.force_n - 564.0).abs() < 1.0, "{}", out.force_n);
    }
}
