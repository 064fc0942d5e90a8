//! The write path to the rig: [`RigWriter`] (what can write), [`ArmSwitch`] (the operator's
//! arming, shared by whoever requests writes and the writer that sends them), [`ArmGuard`]
//! (whether a write may leave *now*), [`WritePath`] (the queue of requested writes, each
//! decided by the guard at the moment it is sent) and [`SetpointLimiter`] (how fast and how
//! far a setpoint may move). Kept apart from [`super::run`] so the OPC UA client
//! ([`super::opcua`]) implements the writer without importing the entry points that open it.
//!
//! The decision is made where the write leaves: the HMI's dialog only *requests* a write
//! (with the time the operator confirmed it); the bridge's reader thread, which owns the link,
//! checks each request when it sends it — armed at that moment, the confirmation at most
//! [`MAX_CONFIRM_AGE_S`] old, no alarm in the latest frame the writer itself received, no alarm
//! shown by the twin, the value in range — and reports a refusal as it reports a write.

use std::collections::VecDeque;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;

use super::{BridgeError, Frame, Mode};

/// Longest time a confirmation stays valid [s]: a write confirmed by the operator must leave
/// within this time, or it is refused (a write queued behind a dead link does not go out later).
pub const MAX_CONFIRM_AGE_S: f64 = 2.0;

/// Shortest interval between two setpoint writes [s] (at most 20 writes a second).
pub const MIN_WRITE_INTERVAL_S: f64 = 0.05;

/// Largest setpoint slew [Nm/s]: full scale ±[`MAX_TORQUE_SP_NM`] in 0.5 s.
pub const MAX_SLEW_NM_PER_S: f64 = 2.0 * MAX_TORQUE_SP_NM / 0.5;

/// Largest torque setpoint accepted [Nm]: 1.6 kN max rack force (docs/rig.md §1) through the
/// 50 mm pinion (r = 0.025 m) and gear 50: 1600 · 0.025 / 50 = 0.8 Nm.
pub const MAX_TORQUE_SP_NM: f64 = 1600.0 * 0.025 / 50.0;

/// Writes waiting in a [`WritePath`] at most (a request beyond is refused, never dropped
/// silently).
pub const MAX_QUEUED_WRITES: usize = 4;

/// Something that can write to the rig (the OPC UA client does).
pub trait RigWriter {
    /// Write the drive torque setpoint [Nm].
    fn write_setpoint(&mut self, torque_nm: f64) -> Result<(), BridgeError>;
    /// Write the control mode.
    fn write_mode(&mut self, mode: Mode) -> Result<(), BridgeError>;
}

/// A write to the rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RigWrite {
    /// Drive torque setpoint, Nm.
    Setpoint(f64),
    /// Control mode.
    Mode(Mode),
}

impl RigWrite {
    /// What it writes, for the HMI.
    pub fn describe(&self) -> String {
        match self {
            RigWrite::Setpoint(nm) => format!("torque setpoint {nm:.3} Nm"),
            RigWrite::Mode(m) => format!("mode {}", m.as_str()),
        }
    }
}

/// A write the operator asked for and confirmed at `confirmed_at`; the [`ArmGuard`] where it
/// leaves decides whether it goes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WriteRequest {
    /// What to write.
    pub write: RigWrite,
    /// When the operator confirmed it.
    pub confirmed_at: Instant,
}

/// The operator's arming, shared (clones see the same state) by the HMI, which shows it and
/// may disarm, and the writer, which reads it at the moment a write leaves. Armed only when
/// the process was started with `--arm`; once disarmed it can be armed again only then. The
/// twin's alarm (the HMI's alarms on the mirrored rig) is published here too, for the writer.
#[derive(Debug, Clone)]
pub struct ArmSwitch {
    allowed: bool,
    armed: Arc<AtomicBool>,
    twin_alarm: Arc<AtomicBool>,
}

impl Default for ArmSwitch {
    fn default() -> Self {
        ArmSwitch::new(false)
    }
}

impl ArmSwitch {
    /// A switch; `armed` comes from `--arm` only.
    pub fn new(armed: bool) -> Self {
        ArmSwitch {
            allowed: armed,
            armed: Arc::new(AtomicBool::new(armed)),
            twin_alarm: Arc::new(AtomicBool::new(false)),
        }
    }
    /// Whether writes are armed now.
    pub fn is_armed(&self) -> bool {
        self.armed.load(Ordering::SeqCst)
    }
    /// Disarms: every write still queued or requested later is refused.
    pub fn disarm(&self) {
        self.armed.store(false, Ordering::SeqCst);
    }
    /// Arms again; refused unless the process was started with `--arm`.
    pub fn arm(&self) -> Result<(), BridgeError> {
        if !self.allowed {
            return Err(BridgeError::Refused(
                "bridge is read-only; start it with --arm to write".into(),
            ));
        }
        self.armed.store(true, Ordering::SeqCst);
        Ok(())
    }
    /// The twin shows (or clears) an alarm of its own (residuals, stroke end, diagnosis).
    pub fn set_twin_alarm(&self, active: bool) {
        self.twin_alarm.store(active, Ordering::SeqCst);
    }
    /// Whether the twin shows an alarm.
    pub fn twin_alarm(&self) -> bool {
        self.twin_alarm.load(Ordering::SeqCst)
    }
}

/// Read-only unless armed: every write to the rig goes through here, at the moment it leaves.
///
/// A write needs all of: armed ([`ArmSwitch`], from `--arm`, not disarmed since), the operator's
/// confirmation at most [`MAX_CONFIRM_AGE_S`] old, no alarm bit in the latest rig frame, no
/// alarm shown by the twin, and a finite setpoint within ±[`MAX_TORQUE_SP_NM`].
#[derive(Debug, Clone, Default)]
pub struct ArmGuard {
    switch: ArmSwitch,
    confirmed: Option<Instant>,
    rig_alarms: u32,
    refused: u64,
}

impl ArmGuard {
    /// A guard with a switch of its own; `armed` comes from `--arm` only.
    pub fn new(armed: bool) -> Self {
        ArmGuard::with_switch(ArmSwitch::new(armed))
    }
    /// A guard on a shared switch.
    pub fn with_switch(switch: ArmSwitch) -> Self {
        ArmGuard {
            switch,
            ..ArmGuard::default()
        }
    }
    /// The switch it reads.
    pub fn switch(&self) -> &ArmSwitch {
        &self.switch
    }
    /// The operator confirmed (for writes through [`ArmGuard::write_setpoint`] and
    /// [`ArmGuard::write_mode`]; a [`WriteRequest`] carries its own confirmation).
    pub fn confirm(&mut self) {
        self.confirmed = Some(Instant::now());
    }
    /// Withdraw the confirmation.
    pub fn revoke(&mut self) {
        self.confirmed = None;
    }
    /// Track the latest frame's alarm word.
    pub fn observe(&mut self, f: &Frame) {
        self.rig_alarms = f.alarms;
    }
    /// The twin shows (or clears) an alarm of its own (on the shared switch).
    pub fn set_twin_alarm(&mut self, active: bool) {
        self.switch.set_twin_alarm(active);
    }
    /// Writes refused so far.
    pub fn refused(&self) -> u64 {
        self.refused
    }

    /// Whether writes are armed now.
    pub fn armed(&self) -> bool {
        self.switch.is_armed()
    }

    /// Why a write would be refused now even with the operator's confirmation, if it would:
    /// not armed, a rig alarm, or a twin alarm (the HMI asks for the confirmation only after).
    pub fn ready(&self) -> Result<(), BridgeError> {
        if !self.switch.is_armed() {
            return Err(BridgeError::Refused(if self.switch.allowed {
                "disarmed: writes are refused until armed again".into()
            } else {
                "bridge is read-only; start it with --arm to write".into()
            }));
        }
        if self.rig_alarms != 0 {
            return Err(BridgeError::Refused(format!(
                "rig alarm active (bits {:#010x})",
                self.rig_alarms
            )));
        }
        if self.switch.twin_alarm() {
            return Err(BridgeError::Refused("twin alarm active".into()));
        }
        Ok(())
    }

    /// Why a write confirmed at `confirmed` would be refused at `now`, if it would.
    pub fn authorise(&self, confirmed: Option<Instant>, now: Instant) -> Result<(), BridgeError> {
        self.ready()?;
        match confirmed {
            None => Err(BridgeError::Refused("armed but not confirmed by the operator".into())),
            Some(at) => {
                let age = now.saturating_duration_since(at).as_secs_f64();
                if age > MAX_CONFIRM_AGE_S {
                    Err(BridgeError::Refused(format!(
                        "the confirmation is {age:.1} s old (limit {MAX_CONFIRM_AGE_S} s); confirm again"
                    )))
                } else {
                    Ok(())
                }
            }
        }
    }

    /// Why a write would be refused now with the guard's own confirmation, if it would.
    pub fn check(&self) -> Result<(), BridgeError> {
        self.authorise(self.confirmed, Instant::now())
    }

    /// Sends `w` through `writer` if the guard allows it now (confirmed at `confirmed`);
    /// a refusal is counted and returned, and nothing is written.
    pub fn send(
        &mut self,
        writer: &mut dyn RigWriter,
        w: RigWrite,
        confirmed: Option<Instant>,
    ) -> Result<(), BridgeError> {
        let verdict = self.authorise(confirmed, Instant::now()).and_then(|()| match w {
            RigWrite::Setpoint(nm) if !(nm.is_finite() && nm.abs() <= MAX_TORQUE_SP_NM) => Err(BridgeError::Refused(
                format!("setpoint {nm} Nm outside ±{MAX_TORQUE_SP_NM} Nm"),
            )),
            _ => Ok(()),
        });
        if let Err(e) = verdict {
            self.refused += 1;
            return Err(e);
        }
        match w {
            RigWrite::Setpoint(nm) => writer.write_setpoint(nm),
            RigWrite::Mode(m) => writer.write_mode(m),
        }
    }

    /// Write a torque setpoint if allowed (the guard's own confirmation).
    pub fn write_setpoint(&mut self, w: &mut dyn RigWriter, torque_nm: f64) -> Result<(), BridgeError> {
        self.send(w, RigWrite::Setpoint(torque_nm), self.confirmed)
    }

    /// Write the control mode if allowed (the guard's own confirmation).
    pub fn write_mode(&mut self, w: &mut dyn RigWriter, mode: Mode) -> Result<(), BridgeError> {
        self.send(w, RigWrite::Mode(mode), self.confirmed)
    }
}

/// The writes requested of one link, in order, and the guard that decides each one when it
/// is sent: a write queued while armed that leaves after a disarm, an alarm or the end of its
/// confirmation's validity is refused, and the refusal is reported like a write.
#[derive(Debug, Clone, Default)]
pub struct WritePath {
    guard: ArmGuard,
    queue: VecDeque<WriteRequest>,
}

impl WritePath {
    /// A write path deciding on `switch`.
    pub fn new(switch: ArmSwitch) -> Self {
        WritePath {
            guard: ArmGuard::with_switch(switch),
            queue: VecDeque::new(),
        }
    }
    /// Queues a request; refused (and counted) when [`MAX_QUEUED_WRITES`] are waiting.
    pub fn request(&mut self, r: WriteRequest) -> Result<(), BridgeError> {
        if self.queue.len() >= MAX_QUEUED_WRITES {
            self.guard.refused += 1;
            return Err(BridgeError::Refused(format!(
                "{} not queued: {MAX_QUEUED_WRITES} writes are still pending",
                r.write.describe()
            )));
        }
        self.queue.push_back(r);
        Ok(())
    }
    /// Tracks the latest frame the link delivered (its alarm word).
    pub fn observe(&mut self, f: &Frame) {
        self.guard.observe(f);
    }
    /// Requests waiting.
    pub fn pending(&self) -> usize {
        self.queue.len()
    }
    /// Writes refused so far.
    pub fn refused(&self) -> u64 {
        self.guard.refused()
    }
    /// Sends every waiting request through `writer` (None: the source cannot write), each
    /// decided by the guard now; returns each request with its outcome.
    pub fn send_pending(
        &mut self,
        mut writer: Option<&mut dyn RigWriter>,
    ) -> Vec<(WriteRequest, Result<(), BridgeError>)> {
        let mut out = Vec::with_capacity(self.queue.len());
        while let Some(r) = self.queue.pop_front() {
            let res = match writer.as_deref_mut() {
                Some(w) => self.guard.send(w, r.write, Some(r.confirmed_at)),
                None => {
                    self.guard.refused += 1;
                    Err(BridgeError::Refused(
                        "this source has no write path (OPC UA has)".into(),
                    ))
                }
            };
            out.push((r, res));
        }
        out
    }
}

/// Rate and slew limit on setpoint writes, applied where the write leaves (the OPC UA
/// client): a write sooner than [`MIN_WRITE_INTERVAL_S`] after the last, or a step larger than
/// [`MAX_SLEW_NM_PER_S`] × the time since the last write, or outside ±[`MAX_TORQUE_SP_NM`], or
/// not finite, is refused and the rig keeps its last setpoint.
#[derive(Debug, Clone, Default)]
pub struct SetpointLimiter {
    last: Option<(Instant, f64)>,
}

impl SetpointLimiter {
    /// A limiter that has not written yet (the first write is only range-checked).
    pub fn new() -> Self {
        SetpointLimiter::default()
    }

    /// Whether `torque_nm` may be written at `now`; records it when it may.
    pub fn admit(&mut self, torque_nm: f64, now: Instant) -> Result<(), BridgeError> {
        if !(torque_nm.is_finite() && torque_nm.abs() <= MAX_TORQUE_SP_NM) {
            return Err(BridgeError::Refused(format!(
                "setpoint {torque_nm} Nm outside ±{MAX_TORQUE_SP_NM} Nm"
            )));
        }
        if let Some((at, prev)) = self.last {
            let dt = now.saturating_duration_since(at).as_secs_f64();
            if dt < MIN_WRITE_INTERVAL_S {
                return Err(BridgeError::Refused(format!(
                    "setpoint written {:.0} ms after the last (at most one per {:.0} ms)",
                    dt * 1e3,
                    MIN_WRITE_INTERVAL_S * 1e3
                )));
            }
            let step = (torque_nm - prev).abs();
            if step > MAX_SLEW_NM_PER_S * dt {
                return Err(BridgeError::Refused(format!(
                    "setpoint step {step:.3} Nm in {dt:.2} s exceeds the slew limit {MAX_SLEW_NM_PER_S} Nm/s"
                )));
            }
        }
        self.last = Some((now, torque_nm));
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    #[test]
    fn limiter_refuses_fast_steep_and_out_of_range_setpoints() {
        let t0 = Instant::now();
        let mut l = SetpointLimiter::new();
        assert!(l.admit(f64::NAN, t0).is_err());
        assert!(l.admit(1e9, t0).is_err());
        assert!(l.admit(0.3, t0).is_ok());
        // 10 ms later: too soon.
        assert!(l.admit(0.3, t0 + Duration::from_millis(10)).is_err());
        // 0.1 s later a 0.5 Nm step needs 5 Nm/s > 3.2 Nm/s.
        assert!(l.admit(-0.2, t0 + Duration::from_millis(100)).is_err());
        // 0.1 s later 0.3 Nm is within 0.32 Nm.
        assert!(l.admit(0.0, t0 + Duration::from_millis(100)).is_ok());
    }

    /// Counts what reaches it (the rig side of the write path, for the guard's own checks).
    #[derive(Default)]
    struct Sink(Vec<RigWrite>);
    impl RigWriter for Sink {
        fn write_setpoint(&mut self, torque_nm: f64) -> Result<(), BridgeError> {
            self.0.push(RigWrite::Setpoint(torque_nm));
            Ok(())
        }
        fn write_mode(&mut self, mode: Mode) -> Result<(), BridgeError> {
            self.0.push(RigWrite::Mode(mode));
            Ok(())
        }
    }

    #[test]
    fn a_write_is_decided_when_it_leaves_not_when_it_was_queued() {
        let switch = ArmSwitch::new(true);
        let mut path = WritePath::new(switch.clone());
        let now = Instant::now();
        path.request(WriteRequest {
            write: RigWrite::Setpoint(0.1),
            confirmed_at: now,
        })
        .expect("queued");
        switch.disarm();
        let mut sink = Sink::default();
        let out = path.send_pending(Some(&mut sink));
        assert!(
            out[0].1.as_ref().is_err_and(|e| e.to_string().contains("disarmed")),
            "{out:?}"
        );
        assert!(sink.0.is_empty());
        switch.arm().expect("started armed");
        path.request(WriteRequest {
            write: RigWrite::Mode(Mode::Fb),
            confirmed_at: now,
        })
        .expect("queued");
        path.send_pending(Some(&mut sink));
        assert_eq!(sink.0, vec![RigWrite::Mode(Mode::Fb)]);
        assert_eq!(path.refused(), 1);
        // Never armed: cannot be armed later.
        assert!(ArmSwitch::new(false).arm().is_err());
    }

    #[test]
    fn a_stale_confirmation_is_refused() {
        let mut g = ArmGuard::new(true);
        g.confirmed = Some(Instant::now() - Duration::from_secs_f64(MAX_CONFIRM_AGE_S + 1.0));
        let e = g.check().unwrap_err().to_string();
        assert!(e.contains("old"), "{e}");
        g.confirm();
        assert!(g.check().is_ok());
    }
}
