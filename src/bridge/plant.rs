//! The twin's own plant as a frame source: the rig simulator serves a simulated rig
//! (`[plant]` in `rig-sim.toml`) instead of a replayed log.
//!
//! A scene file (`scenes/*.toml`) is run as `crowntwin run` runs it — plant, drive and sensors
//! at the scene's step, the scene's PLC program at its cycle ([`crate::runtime::Rig`]) — and
//! every PLC cycle becomes one [`Frame`] with the rig log's tags and units: one datagram per
//! OB34 scan, as the real PLC sends them. The frames come out as fast as they are asked for;
//! [`super::RigSim`] paces them to real time × speed like a replay.

use std::path::Path;

use super::{BridgeError, Frame, FrameSource, Mode, N_CHANNELS};
use crate::control::friction::FeedForwardKind;
use crate::control::safety::Alarm;
use crate::control::{self, Plc};
use crate::runtime::Rig;
use crate::scene::Scene;
use crate::sim::multibody::PlantKind;

/// Alarm bit of a PLC instability trip ([`Alarm::Instability`]).
pub const ALARM_INSTABILITY: u32 = 1 << 0;
/// Alarm bit of a PLC saturation trip ([`Alarm::Saturation`]).
pub const ALARM_SATURATION: u32 = 1 << 1;
/// Alarm bit of a PLC stroke-end trip ([`Alarm::StrokeEnd`]).
pub const ALARM_STROKE_END: u32 = 1 << 2;
/// Alarm bit of a non-finite measurement trip ([`Alarm::NonFinite`]).
pub const ALARM_NON_FINITE: u32 = 1 << 3;

/// The alarm word of a PLC's alarms (each kind one bit; they latch, as the PLC's trips do).
pub fn alarm_bits(alarms: &[Alarm]) -> u32 {
    alarms.iter().fold(0, |w, a| {
        w | match a {
            Alarm::Instability { .. } => ALARM_INSTABILITY,
            Alarm::Saturation { .. } => ALARM_SATURATION,
            Alarm::StrokeEnd { .. } => ALARM_STROKE_END,
            Alarm::NonFinite { .. } => ALARM_NON_FINITE,
        }
    })
}

/// Serves a scene's simulated rig, one frame per PLC cycle, until the scene's duration.
pub struct PlantSource {
    rig: Rig,
    mode: Mode,
    name: String,
    end_s: f64,
    frames: u64,
}

impl PlantSource {
    /// The rig of a loaded scene (its controller built as `crowntwin run` builds it).
    pub fn new(scene: &Scene) -> Result<PlantSource, BridgeError> {
        let rig = Rig::new(scene, PlantKind::Reduced).map_err(|e| BridgeError::Config {
            path: scene.source.clone(),
            message: e.to_string(),
        })?;
        Ok(PlantSource {
            mode: plc_mode(rig.plc()),
            rig,
            name: scene.file.scene.name.clone(),
            end_s: scene.file.scene.duration_s,
            frames: 0,
        })
    }

    /// The rig of a scene file.
    pub fn load(path: &Path) -> Result<PlantSource, BridgeError> {
        let scene = Scene::load(path).map_err(|e| BridgeError::Config {
            path: path.display().to_string(),
            message: e.to_string(),
        })?;
        PlantSource::new(&scene)
    }
}

/// The rig's modes are the thesis's four of the crate's one [`control::Mode`].
impl From<Mode> for control::Mode {
    fn from(m: Mode) -> control::Mode {
        match m {
            Mode::Follow => control::Mode::Follow,
            Mode::Fb => control::Mode::Fb,
            Mode::Ff => control::Mode::Ff,
            Mode::Ffb => control::Mode::Ffb,
        }
    }
}

/// A mode the rig's PLC has (the bridge's checked subset), or the mode back when it has not.
impl TryFrom<control::Mode> for Mode {
    type Error = control::Mode;
    fn try_from(m: control::Mode) -> Result<Mode, control::Mode> {
        match m {
            control::Mode::Follow => Ok(Mode::Follow),
            control::Mode::Fb => Ok(Mode::Fb),
            control::Mode::Ff => Ok(Mode::Ff),
            control::Mode::Ffb => Ok(Mode::Ffb),
            other => Err(other),
        }
    }
}

/// The log's control mode of a PLC program: its own when the rig has it, otherwise by what it
/// runs (feedback and/or feed-forward).
fn plc_mode(plc: &Plc) -> Mode {
    let c = plc.config();
    if let Ok(m) = Mode::try_from(c.mode) {
        return m;
    }
    match (c.has_feedback(), c.feed_forward_kind() != FeedForwardKind::None) {
        (false, false) => Mode::Follow,
        (true, false) => Mode::Fb,
        (false, true) => Mode::Ff,
        (true, true) => Mode::Ffb,
    }
}

impl FrameSource for PlantSource {
    fn next(&mut self) -> Result<Option<Frame>, BridgeError> {
        let c = self.rig.next_cycle();
        if let Some(f) = self.rig.fault() {
            return Err(f.into());
        }
        if c.t_s > self.end_s + 1e-9 {
            return Ok(None);
        }
        self.frames += 1;
        let values: [f64; N_CHANNELS] = c.sample.v;
        // A tripped PLC runs in follow (control/safety.rs).
        let plc = self.rig.plc();
        Ok(Some(Frame {
            t_s: c.t_s,
            values,
            mode: if plc.tripped() { Mode::Follow } else { self.mode },
            alarms: alarm_bits(plc.alarms()),
        }))
    }

    fn describe(&self) -> String {
        format!("plant of scene {} ({} frames)", self.name, self.frames)
    }
}
