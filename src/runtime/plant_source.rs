//! The twin's own plant as a frame source: the rig simulator serves a simulated rig
//! (`[plant]` in `rig-sim.toml`) instead of a replayed log.
//!
//! A scene file (`scenes/*.toml`) is run as `crowntwin run` runs it — plant, drive and sensors
//! at the scene's step, the scene's PLC program at its cycle ([`crate::runtime::Rig`]) — and
//! every PLC cycle becomes one [`Frame`] with the rig log's tags and units: one datagram per
//! OB34 scan, as the real PLC sends them. The frames come out as fast as they are asked for;
//! [`crate::bridge::run::RigSim`] paces them to real time × speed like a replay.
//!
//! The source lives here, above the bridge: the bridge is transport (it serves any
//! [`FrameSource`]), the runtime composes the rig.

use std::path::Path;

use super::Rig;
use crate::bridge::config::{RigSimConfig, RigSimSource};
use crate::bridge::{BridgeError, Frame, FrameSource, Mode, N_CHANNELS, alarm_bits};
use crate::control::Plc;
use crate::control::friction::FeedForwardKind;
use crate::scene::Scene;
use crate::sim::multibody::PlantKind;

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
            return Err(BridgeError::Plant(Box::new(f)));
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
        match self.frames {
            0 => format!("plant of scene {} ({} s)", self.name, self.end_s),
            n => format!("plant of scene {} ({} s, {n} frames served)", self.name, self.end_s),
        }
    }
}

/// The source a rig-simulator config names: its `[replay]` log (repeating if asked) or the
/// plant running its `[plant]` scene. Unpaced: [`crate::bridge::run::RigSim::start`] paces it.
pub fn rig_sim_source(cfg: &RigSimConfig) -> Result<Box<dyn FrameSource>, BridgeError> {
    match cfg.source {
        RigSimSource::Replay => crate::bridge::run::replay_source(&cfg.replay),
        RigSimSource::Plant => {
            if cfg.plant.scene.as_os_str().is_empty() {
                return Err(BridgeError::Config {
                    path: "[plant]".into(),
                    message: "source = \"plant\" needs [plant] scene = \"path/to/scene.toml\"".into(),
                });
            }
            Ok(Box::new(PlantSource::load(&cfg.plant.scene)?))
        }
    }
}
