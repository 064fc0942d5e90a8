//! crowntwin: a digital twin of the 1:7 scale crown-mounted compensator (CMC) with an active
//! rack-and-pinion drive on a Stewart platform (Aalerud & Klevmo, UiA 2013).
//!
//! Layers, from the bottom; a module imports only modules of lower layers (tests/layering.rs
//! checks it), and everything below `app` builds without the GUI:
//! 0. [`data`] (channels, rig-log CSV and MCAP, bounded input, the output rule), [`dsp`], [`clock`]
//!    (the one clock trait, real and mocked).
//! 1. [`sim`]: the pure, deterministic plant: core hydraulics and mechanics, the effect
//!    vocabulary of docs/rig.md §6 as plug-ins, waves, sensors, the drive, the rig's kinematics;
//!    and the multibody twin (`sim::multibody`, rapier3d) coupled to the same hydraulics.
//!    [`plots`]: figures of logs.
//! 2. [`control`]: the PLC's controllers (follow, fb, ff, ffb as the thesis; MPC, adaptive and
//!    stiffness-scheduled beyond it), the Chebyshev filter, scan scheduling, safety.
//!    [`identify`]: model vs measurement — replay, fit, compare, diagnose, discovery, reports.
//!    `render` (feature `render`, on by default and with `gui`): the wgpu 3D view, drawing
//!    `sim::view::RigView`; it computes no physics.
//! 3. [`scene`]: scenario files (`scenes/*.toml`).
//! 4. [`bridge`]: transport to a live rig (OPC UA behind feature `bridge`, UDP), recording,
//!    paced replay, the arming guard for writes.
//! 5. [`runtime`]: the one composition of the rig (wave, drive, plant, sensors, PLC program),
//!    stepped by `crowntwin run`, the app's live twin, the rig simulator's plant source and
//!    batch runners; the simulation thread (commands in, snapshots out) and its sources.
//! 6. [`headless`]: scenario → runtime → CSV/MCAP/JSON/plots, the thesis tables, benchmarks.
//!    `app` (feature `gui`, on by default): the egui HMI, drawing and editing only; it runs the
//!    runtime's simulation thread and the library's use cases.
//! 7. [`cosim`]: the plant behind an FMI 2.0 co-simulation interface (variables, stepping,
//!    `modelDescription.xml`, the `.fmu` archive, reference traces; the C ABI is `fmu/`).
//!    [`sweep`]: sweeps and fleet diagnoses, on this machine's cores or a Ray cluster.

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
