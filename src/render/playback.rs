//! The rig's pose and forces at a time of a run or a rig log, as a [`RigView`], and frame
//! sequences rendered off-screen from it (`crowntwin render`, `crowntwin run --frames`).
//!
//! A run's log holds what the sensors measured (heave, stroke, pressures, rack force, hookload);
//! its `/sim/truth` topic holds what sensors cannot see (lift, seal friction, stuck or sliding).
//! A recorded rig log has no truth topic: lift and friction are then drawn as zero.

use std::path::{Path, PathBuf};

use super::{OffscreenRenderer, OrbitCamera, RenderError, RigView};
use crate::data::channels::ix;
use crate::data::csvlog::Log;
use crate::data::mcap_io::ExtraTopic;
use crate::sim::view::OPERATING_STROKE_M;

/// The log sample at or just before `t` (the first sample before the log starts).
fn index_at(log: &Log, t: f64) -> Option<usize> {
    if log.t.is_empty() {
        return None;
    }
    Some(log.t.partition_point(|&x| x <= t).saturating_sub(1))
}

/// The rig at time `t` of a log, with the plant internals of `truth` (a run's `/sim/truth`
/// topic, rows at the log's times) when given. Missing or non-finite values fall back to the
/// operating point (stroke 0.5 m) or zero, so a damaged log still draws.
pub fn view_at(log: &Log, truth: Option<&ExtraTopic>, t: f64) -> RigView {
    let Some(i) = index_at(log, t) else {
        return RigView {
            time_s: t,
            ..RigView::default()
        };
    };
    let value = |c: usize| log.col(c).and_then(|v| v.get(i).copied()).filter(|x| x.is_finite());
    let field = |name: &str| -> Option<f64> {
        let tr = truth?;
        let k = tr.fields.iter().position(|(f, _)| f == name)?;
        let row = tr.rows.get(i)?;
        row.1.get(k).copied().filter(|x| x.is_finite())
    };
    let heave = value(ix::HEAVE).unwrap_or(0.0);
    let stroke = value(ix::STROKE).unwrap_or(OPERATING_STROKE_M);
    // The crown block's height in the lab frame comes from the pose (kinematics::crown_height);
    // the truth topic's `crown_m` is the plant's z_c, a displacement from the start, not a height.
    let posed = RigView::default().posed(heave, stroke);
    RigView {
        roll_rad: 0.0,
        pitch_rad: 0.0,
        lift_n: field("lift_N").unwrap_or(0.0),
        friction_n: field("friction_N").unwrap_or(0.0),
        rack_n: value(ix::RACK).unwrap_or(0.0),
        hook_n: value(ix::HOOK).unwrap_or(0.0),
        p_air_pa: value(ix::P_AIR).unwrap_or(0.0) * 1e5,
        p_fluid_pa: value(ix::P_FLUID).unwrap_or(0.0) * 1e5,
        stuck: field("stuck").is_some_and(|s| s > 0.5),
        time_s: t,
        ..posed
    }
}

/// Renders frames at `fps` over the log's time span into `dir` as `frame_00000.png`, ...;
/// returns the files written. The directory is created if needed.
pub fn write_frames(
    renderer: &mut OffscreenRenderer,
    log: &Log,
    truth: Option<&ExtraTopic>,
    camera: &OrbitCamera,
    (width, height): (u32, u32),
    fps: f64,
    dir: &Path,
) -> Result<Vec<PathBuf>, FramesError> {
    if !(fps.is_finite() && fps > 0.0) {
        return Err(FramesError::Fps(fps));
    }
    let (Some(&t0), Some(&t1)) = (log.t.first(), log.t.last()) else {
        return Err(FramesError::EmptyLog);
    };
    std::fs::create_dir_all(dir).map_err(|e| FramesError::Io(dir.to_path_buf(), e))?;
    let n = ((t1 - t0) * fps).floor() as usize + 1;
    let mut files = Vec::with_capacity(n);
    for k in 0..n {
        let view = view_at(log, truth, t0 + k as f64 / fps);
        let png = renderer.render_png(&view, camera, width, height)?;
        let path = dir.join(format!("frame_{k:05}.png"));
        crate::data::output::write_bytes(&path, &png, true)
            .map_err(|e| FramesError::Io(path.clone(), std::io::Error::other(e.to_string())))?;
        files.push(path);
    }
    Ok(files)
}

/// Why a frame sequence could not be written.
#[derive(Debug, thiserror::Error)]
pub enum FramesError {
    /// The frame rate is not a positive number.
    #[error("--fps must be a positive number of frames per second, got {0}")]
    Fps(f64),
    /// The run produced no samples.
    #[error("the run has no samples to render")]
    EmptyLog,
    /// Writing a frame failed.
    #[error("cannot write {0}: {1}")]
    Io(PathBuf, std::io::Error),
    /// The renderer failed.
    #[error(transparent)]
    Render(#[from] RenderError),
}

#[cfg(test)]
mod tests {
    use super::*;

    fn log_with(stroke: &[f64]) -> Log {
        let mut log = Log::new("test");
        log.t = (0..stroke.len()).map(|k| k as f64 * 0.015).collect();
        for (c, col) in log.cols.iter_mut().enumerate() {
            let v = col.as_mut().unwrap();
            *v = if c == ix::STROKE {
                stroke.to_vec()
            } else {
                vec![0.0; stroke.len()]
            };
        }
        log
    }

    #[test]
    fn the_view_poses_the_hubs_pinion_and_equalizer_by_the_rigs_kinematics() {
        use crate::sim::kinematics;
        let log = log_with(&[0.0, 0.6, 1.2]);
        for (t, s) in [(0.0, 0.0), (0.016, 0.6), (0.031, 1.2)] {
            let v = view_at(&log, None, t);
            assert_eq!(v.hub_angle_rad, kinematics::hub_angle(s));
            assert_eq!(v.equalizer_travel_m, kinematics::equalizer_travel(s));
            assert_eq!(v.pinion_angle_rad, kinematics::pinion_angle(s));
        }
        assert_eq!(view_at(&log, None, 0.0).hub_angle_rad, kinematics::THETA0_RAD);
    }

    #[test]
    fn view_follows_the_log_sample_before_t_and_survives_nan() {
        let mut log = log_with(&[0.2, 0.4, 0.6]);
        assert_eq!(view_at(&log, None, 0.016).stroke_m, 0.4);
        assert_eq!(view_at(&log, None, -1.0).stroke_m, 0.2);
        assert_eq!(view_at(&log, None, 9.0).stroke_m, 0.6);
        log.cols[ix::STROKE].as_mut().unwrap()[1] = f64::NAN;
        let v = view_at(&log, None, 0.016);
        assert_eq!(v.stroke_m, OPERATING_STROKE_M);
        assert!(v.hub_angle_rad.is_finite());
        let empty = Log::new("empty");
        assert_eq!(view_at(&empty, None, 1.0).stroke_m, RigView::default().stroke_m);
    }

    #[test]
    fn truth_topic_supplies_friction_and_the_stuck_state() {
        let log = log_with(&[0.5, 0.5]);
        let truth = ExtraTopic {
            topic: "/sim/truth".into(),
            fields: vec![("friction_N".into(), "N".into()), ("stuck".into(), "1".into())],
            rows: vec![(0.0, vec![120.0, 1.0]), (0.015, vec![-80.0, 0.0])],
        };
        let v0 = view_at(&log, Some(&truth), 0.0);
        let v1 = view_at(&log, Some(&truth), 0.02);
        assert_eq!((v0.friction_n, v0.stuck), (120.0, true));
        assert_eq!((v1.friction_n, v1.stuck), (-80.0, false));
    }

    #[test]
    fn the_crown_readout_is_the_lab_height_not_the_plants_displacement() {
        use crate::sim::kinematics;
        let mut log = log_with(&[0.5, 0.7]);
        log.cols[ix::HEAVE].as_mut().unwrap()[1] = 0.03;
        let truth = ExtraTopic {
            topic: "/sim/truth".into(),
            fields: vec![("crown_m".into(), "m".into())],
            rows: vec![(0.0, vec![0.0]), (0.015, vec![0.004])],
        };
        let v = view_at(&log, Some(&truth), 0.02);
        assert_eq!(v.crown_m, kinematics::crown_height(0.03, 0.7));
        assert!(v.crown_m > kinematics::CROWN_BASE_Z_M);
    }
}
