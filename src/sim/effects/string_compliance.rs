//! `string_compliance`: finite stiffness and damping of the wires and drill string; the crown
//! block moves.
//!
//!   T = T_pre + ks·z_c + kd·ż_c                                           (eq. 3.47)
//!
//! T = hook tension (+), z_c = crown block displacement from its start (up +). With this
//! effect the crown block is a mass (m + the drive's reflected inertia) between the cylinders
//! and the string, and the stroke follows the platform only through the springs. Without it
//! the string is rigid: z_c ≡ 0 and the hookload is the algebraic balance of the block.
//! Missing, it leaves ringing after slips (≈ 9 Hz steel, ≈ 3 Hz rubber) and a lag between
//! WT002 and stroke.

use super::{CandidateStart, EffectId, EffectSpec, IdentSpec};
use crate::sim::params::{Dim, ParamSpec};

/// Parameters, in order.
pub const PARAMS: &[ParamSpec] = &[
    ParamSpec {
        key: "stiffness",
        dim: Dim::Stiffness,
        min: 1e3,
        max: 1e9,
        default: 1.3e6,
        source: "§7.2: steel rod and wires ≈ 1.3e6 N/m measured (rubber hose ≈ 8e4 N/m)",
        description: "equivalent stiffness ks of wires, travelling block and drill string",
    },
    ParamSpec {
        key: "damping",
        dim: Dim::Damping,
        min: 0.0,
        max: 1e5,
        default: 1500.0,
        source: "not in the thesis; light damping (ζ ≈ 0.04) for the ringing of Fig. 7.6",
        description: "equivalent damping kd of the string",
    },
];

/// Registry entry.
pub static SPEC: EffectSpec = EffectSpec {
    id: EffectId::StringCompliance,
    physics: "finite stiffness and damping of wires and drill string; crown block moves",
    signature: "ringing after slips (≈ 9 Hz steel, ≈ 3 Hz rubber), lag between WT002 and stroke",
    params: PARAMS,
    states: &["crown.z", "crown.v"],
    supersedes: &[],
    ident: IdentSpec {
        fitted: &["stiffness", "damping"],
        scanned: &["stiffness", "damping"],
        refit_beside_candidate: &[],
        from_data: &[],
        // A near-rigid string (ζ ≈ 0.02 at ≈ 34 Hz with the moving mass: it rings lightly after
        // a slip, where the rigid string cannot).
        candidate_start: CandidateStart::Neutral(&[("stiffness", 1e7), ("damping", 2e3)]),
        replaces: &[],
    },
};
