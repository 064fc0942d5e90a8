//! The plant model: pure, deterministic, no GUI. See [`plant`] for the equations and the
//! integration scheme, [`effects`] for the effect vocabulary.

pub mod bench;
pub mod drive;
pub mod effects;
pub mod expr;
pub mod kinematics;
pub mod model;
pub mod multibody;
pub mod params;
pub mod plant;
pub mod rig;
pub mod rng;
pub mod sensors;
pub mod view;
pub mod waves;
