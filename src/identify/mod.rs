//! Model versus measurement: replay a log through a model, measure where it fails, estimate
//! parameters, and find the physical effect a model is missing. No GUI.

pub mod bench;
pub mod cancel;
pub mod diagnose;
pub mod discover;
pub mod evidence;
pub mod explain;
pub mod fit;
pub mod init;
pub mod learned;
pub mod metrics;
pub mod propose;
pub mod replay;
pub mod report;
pub mod shape;
pub mod significance;
pub mod sparse;
pub mod stream;
pub mod structure;
pub mod usecase;

use crate::data::load_replayable;
use replay::Experiment;
use std::path::Path;

/// Loads logs and prepares them for replay. The same log given twice (by content, whatever
/// the names) is refused: every statistic would count its samples twice.
pub fn load_experiments(paths: &[impl AsRef<Path>]) -> Result<Vec<Experiment>, crate::data::LoadError> {
    load_experiments_noted(paths).map(|(e, _)| e)
}

/// Metadata keys on which logs fitted or compared together must agree: they describe the rig
/// (the rig itself and the drill string, docs/rig.md); pressures, waves and dates may differ.
pub const RIG_KEYS: [&str; 2] = ["rig", "drill_string"];

/// [`load_experiments`], and the notes a user must see: logs that disagree on the rig
/// ([`RIG_KEYS`]) are fitted as if one rig had made them.
pub fn load_experiments_noted(
    paths: &[impl AsRef<Path>],
) -> Result<(Vec<Experiment>, Vec<String>), crate::data::LoadError> {
    prepare_experiments(paths.iter().map(|p| load_replayable(p.as_ref())))
}

/// [`load_experiments_noted`] of logs already read (or the error of reading each), in order:
/// the same rules for logs that come from files and logs built in memory (the caller has
/// checked them with [`crate::data::check_replayable`]). Each log is dropped once prepared.
pub fn prepare_experiments(
    logs: impl IntoIterator<Item = Result<crate::data::csvlog::Log, crate::data::LoadError>>,
) -> Result<(Vec<Experiment>, Vec<String>), crate::data::LoadError> {
    let mut exps = Vec::new();
    // (content hash, file, metadata) of each log read: a 64-bit SipHash of every sample's bits,
    // so two different logs collide with odds of 2^-64 (the logs themselves are not kept twice).
    let mut seen: Vec<(u64, String, Vec<(String, String)>)> = Vec::new();
    let mut notes = Vec::new();
    for log in logs {
        let log = log?;
        let h = content_hash(&log);
        if let Some((_, first, _)) = seen.iter().find(|(k, ..)| *k == h) {
            return Err(crate::data::LoadError::SameLog {
                first: first.clone(),
                second: log.source.clone(),
            });
        }
        exps.push(Experiment::from_log(&log)?);
        seen.push((h, log.source.clone(), log.meta.clone()));
    }
    let value =
        |meta: &[(String, String)], key: &str| meta.iter().find(|(k, _)| k == key).map(|(_, v)| v.trim().to_string());
    if let Some((_, first, meta0)) = seen.first() {
        for key in RIG_KEYS {
            let a = value(meta0, key);
            for (_, other, meta) in seen.iter().skip(1) {
                if let (Some(a), Some(b)) = (&a, value(meta, key))
                    && *a != b
                {
                    notes.push(format!(
                        "logs disagree on the rig: {first} has {key} = {a:?}, {other} has {key} = {b:?}; they are fitted as one rig"
                    ));
                }
            }
        }
    }
    Ok((exps, notes))
}

/// A hash of a log's samples (times and every channel, bit for bit), not of its name.
fn content_hash(log: &crate::data::csvlog::Log) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::collections::hash_map::DefaultHasher::new();
    for x in &log.t {
        x.to_bits().hash(&mut h);
    }
    for c in &log.cols {
        match c {
            Some(v) => v.iter().for_each(|x| x.to_bits().hash(&mut h)),
            None => 0u8.hash(&mut h),
        }
    }
    h.finish()
}
