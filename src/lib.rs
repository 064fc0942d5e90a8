//! TEMP (bridge branch): only the bridge module; the lead merges `src/bridge/` into main's lib.rs.
pub mod bridge;
