//! Channels, rig logs (CSV import/export) and MCAP recording. No GUI, no simulation.

pub mod channels;
pub mod csvlog;
pub mod mcap_io;

use std::path::Path;

/// Reads a rig log from CSV or MCAP (by extension), with an error that names the file.
pub fn load_log(path: &Path) -> Result<csvlog::Log, String> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("mcap") => mcap_io::read_log(path).map_err(|e| e.to_string()),
        _ => csvlog::Log::read_csv(path).map_err(|e| e.to_string()),
    }
}
