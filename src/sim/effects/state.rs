//! The state a custom term reads: the names, dimensions and sign conventions of the plant's
//! state variables (docs/rig.md §3), in the order of the values slice the plant passes to a term.
//! Expressions ([`super::custom`]) and tables ([`super::table`]) both read it.

use crate::sim::expr::Dimension;

/// A state variable an expression may read.
#[derive(Debug, Clone, Copy)]
pub struct StateVar {
    /// The name in expressions.
    pub name: &'static str,
    /// Its dimension (SI values).
    pub dim: Dimension,
    /// What it is, with its sign convention.
    pub description: &'static str,
}

/// The documented state variables, in the order of the values slice the plant passes to
/// [`super::custom::CustomEffect::eval`] (see [`var`]).
pub const STATE_VARS: &[StateVar] = &[
    StateVar {
        name: "t",
        dim: Dimension::TIME,
        description: "time since the start of the run, s",
    },
    StateVar {
        name: "s",
        dim: Dimension::LENGTH,
        description: "main stroke (what GT001 measures), m, extending +",
    },
    StateVar {
        name: "v",
        dim: Dimension::VELOCITY,
        description: "stroke rate ṡ = ż_c − ż_p, m/s, extending +",
    },
    StateVar {
        name: "zc",
        dim: Dimension::LENGTH,
        description: "crown-block displacement from its start, lab frame, m, up +",
    },
    StateVar {
        name: "vc",
        dim: Dimension::VELOCITY,
        description: "crown-block velocity, lab frame, m/s, up +",
    },
    StateVar {
        name: "zp",
        dim: Dimension::LENGTH,
        description: "platform heave, m, up +",
    },
    StateVar {
        name: "vp",
        dim: Dimension::VELOCITY,
        description: "platform heave velocity, m/s, up +",
    },
    StateVar {
        name: "p1",
        dim: Dimension::PRESSURE,
        description: "accumulator fluid-side pressure, Pa gauge",
    },
    StateVar {
        name: "p2",
        dim: Dimension::PRESSURE,
        description: "cylinder fluid pressure (what PT002 measures), Pa gauge",
    },
    StateVar {
        name: "pt001",
        dim: Dimension::PRESSURE,
        description: "air pressure at the accumulator top (what PT001 measures), Pa gauge",
    },
    StateVar {
        name: "pt002",
        dim: Dimension::PRESSURE,
        description: "the same as p2: cylinder fluid pressure, Pa gauge",
    },
    StateVar {
        name: "vg",
        dim: Dimension::VOLUME,
        description: "gas volume of accumulator and air vessels, m³",
    },
    StateVar {
        name: "tg",
        dim: Dimension::TEMPERATURE,
        description: "gas temperature, K",
    },
    StateVar {
        name: "hook",
        dim: Dimension::FORCE,
        description: "hook tension (what WT002 measures), N, tension +",
    },
    StateVar {
        name: "rack",
        dim: Dimension::FORCE,
        description: "rack force on the crown block (what WT001 measures), N, up +",
    },
    StateVar {
        name: "x",
        dim: Dimension::ONE,
        description: "sensor terms only: the true value of the channel, in its SI unit (N, Pa, m)",
    },
];

/// Indices into the values slice, in [`STATE_VARS`] order.
pub mod var {
    /// t
    pub const T: usize = 0;
    /// s
    pub const S: usize = 1;
    /// v
    pub const V: usize = 2;
    /// zc
    pub const ZC: usize = 3;
    /// vc
    pub const VC: usize = 4;
    /// zp
    pub const ZP: usize = 5;
    /// vp
    pub const VP: usize = 6;
    /// p1
    pub const P1: usize = 7;
    /// p2
    pub const P2: usize = 8;
    /// pt001
    pub const PT001: usize = 9;
    /// pt002
    pub const PT002: usize = 10;
    /// vg
    pub const VG: usize = 11;
    /// tg
    pub const TG: usize = 12;
    /// hook
    pub const HOOK: usize = 13;
    /// rack
    pub const RACK: usize = 14;
    /// x (sensor terms)
    pub const X: usize = 15;
    /// Number of values.
    pub const N: usize = 16;
}
