//! crowntwin: a digital twin of the 1:7 scale crown-mounted compensator (CMC) with an active
//! rack-and-pinion drive on a Stewart platform (Aalerud & Klevmo, UiA 2013).
//!
//! Layers (lower never imports higher; `sim`, `control`, `data`, `identify` never touch a GUI):
//! - [`sim`]: the pure, deterministic plant: core hydraulics and mechanics, the effect
//!   vocabulary of docs/rig.md §6 as plug-ins, waves, sensors, the drive; and the multibody twin
//!   (`sim::multibody`, rapier3d) coupled to the same hydraulics.
//! - [`control`]: the PLC's controllers (follow, fb, ff, ffb as the thesis; MPC, adaptive and
//!   stiffness-scheduled beyond it), the Chebyshev filter, scan scheduling, safety.
//! - [`data`]: channels, rig-log CSV reading/writing, MCAP recording.
//! - [`scene`]: scenario files (`scenes/*.toml`).
//! - [`runtime`]: the one composition of the rig (wave, drive, plant, sensors, PLC program),
//!   stepped by `crowntwin run`, the app's live twin, the rig simulator and batch runners; the
//!   simulation thread (commands in, snapshots out), its sources and clock.
//! - [`headless`]: scenario → runtime → CSV/MCAP/JSON/plots, the thesis tables, benchmarks.
//! - `bridge`: live rig adapters (OPC UA, UDP), recording, the rig simulator (OPC UA behind feature `bridge`).
//! - [`sweep`]: sweeps and fleet diagnoses, on this machine's cores or a Ray cluster.
//! - [`cosim`]: the plant behind an FMI 2.0 co-simulation interface (variables, stepping,
//!   `modelDescription.xml`, the `.fmu` archive, reference traces); the C ABI is `fmu/`.
//! - `render` (feature `render`, on by default and with `gui`): wgpu 3D view of the rig, drawn
//!   into any texture view (window or off-screen); it draws `sim::view::RigView` and computes no physics.
//! - `app` (feature `gui`, on by default): the egui HMI, drawing and editing only; it runs the
//!   runtime's simulation thread.

// Numerical code walks several parallel arrays by one index; iterator chains over zipped
// slices would be harder to check against the equations.
#![allow(clippy::needless_range_loop)]

#[cfg(feature = "gui")]
pub mod app;
pub mod bridge;
pub mod clock;
pub mod control;
pub mod cosim;
pub mod data;
pub mod dsp;
pub mod headless;
pub mod identify;
pub mod plots;
#[cfg(feature = "render")]
pub mod render;
pub mod runtime;
pub mod scene;
pub mod sim;
pub mod sweep;
