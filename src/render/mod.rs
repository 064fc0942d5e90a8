//! 3D view of the rig, drawn with wgpu (no egui, no winit).
//!
//! The renderer draws into any [`wgpu::TextureView`]: the GUI hands it the texture of its 3D
//! viewport, the headless path ([`headless::OffscreenRenderer`]) hands it an off-screen texture
//! and reads the pixels back. Both go through the same [`RigRenderer::render`] (the pattern of the
//! wgpu examples' `render(&view, &device, &queue)`), so what the tests check is what users see.
//!
//! # What is drawn
//!
//! The 1:7 scale test rig of docs/rig.md §1: the Stewart platform (base plate, six legs, top plate),
//! the crown-mounted compensator on its deck (two main plunger cylinders with their piston rods,
//! guide posts and a top frame), the crown block riding in the guides, two pairs of eccentric hubs
//! on the top frame with chains to the crown block and to the two equalizing cylinders, the rack on
//! top of the crown block with the drive pinion, the travelling block hanging under the crown block
//! and the drill string from the hook to the anchor on the lab floor. Force arrows show the lift,
//! the seal friction, the rack force and the hookload; the rod seals are tinted by the friction
//! state; a small head-up display prints the readouts and draws pressure/stroke bars.
//!
//! # Geometry convention
//!
//! - Lab frame, metres, **z up**; x is across the rig (the line through the two main cylinders),
//!   y is depth. The lab floor ("seabed") is the plane z = [`rig::FLOOR_Z`].
//! - The Stewart platform's **top plate surface is at z = `heave_m`** when roll and pitch are zero.
//!   Everything on the CMC moves with the top plate: the platform pose is
//!   `T = translate(0, 0, heave) · Rx(roll) · Ry(pitch)` (roll about the lab x axis, pitch about the
//!   lab y axis, right-handed, applied to points in the platform frame).
//! - **Main stroke** `stroke_m` = s is the crown block position along the CMC axis relative to its
//!   fully retracted position (s = 0: crown block resting on the rods, 1.27 m: full stroke; docs/rig.md
//!   §1, GT001). The crown block's underside is at height
//!   [`crate::sim::kinematics::CROWN_BASE_Z_M`] + s above the top plate, in the platform frame.
//!   The operating point is s = 0.5 m ([`RigView::default`]).
//! - `crown_m` is the crown block height in the lab frame
//!   ([`crate::sim::kinematics::crown_height`]); it is shown as a readout only: the drawing places
//!   the crown block from the platform pose and the stroke so the picture cannot disagree with the
//!   encoder reading.
//! - Forces use the signs of the crown-block equation of docs/rig.md §3,
//!   `m·z̈_c = p2·A1 + f_eq − F_fric − m·g − T + F_rack`:
//!   `lift_n` = p2·A1 + f_eq (up when positive), `friction_n` = F_fric (positive opposes a
//!   positive stroke rate, so its arrow points down), `rack_n` = F_rack (up when positive),
//!   `hook_n` = T (tension when positive; its arrow at the hook points along the string towards the
//!   floor anchor). Arrow lengths are force × scale ([`RenderOptions`]).
//!
//! # Use
//!
//! ```no_run
//! use crowntwin::render::{OrbitCamera, RigView, headless::OffscreenRenderer};
//! # fn main() -> Result<(), crowntwin::render::RenderError> {
//! let mut r = OffscreenRenderer::new()?;
//! let png = r.render_png(&RigView::default(), &OrbitCamera::default(), 640, 480)?;
//! std::fs::write("rig.png", png).ok();
//! # Ok(()) }
//! ```

#![warn(missing_docs)]

pub mod camera;
pub mod font;
pub mod headless;
pub mod hud;
pub mod mesh;
pub mod playback;
pub mod renderer;
pub mod rig;

pub use camera::OrbitCamera;
pub use headless::{BenchResult, OffscreenRenderer, RgbaImage, bench, bench_with_samples, render_png};
pub use renderer::{DEPTH_FORMAT, RenderOptions, RigRenderer};

pub use crate::sim::view::RigView;

/// Why a frame could not be rendered. Nothing here panics: a machine without a GPU or a
/// software rasterizer gets [`RenderError::NoAdapter`].
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    /// No graphics adapter could be created (no GPU, no Mesa llvmpipe/lavapipe, or the backend
    /// chosen by `WGPU_BACKEND` is absent).
    #[error("no graphics adapter available (WGPU_BACKEND={backend_env:?}): {reason}")]
    NoAdapter {
        /// Value of the `WGPU_BACKEND` environment variable, if set.
        backend_env: Option<String>,
        /// What wgpu said.
        reason: String,
    },
    /// The adapter refused to create a device.
    #[error("could not create a device on adapter {adapter}: {reason}")]
    NoDevice {
        /// Adapter name and backend.
        adapter: String,
        /// What wgpu said.
        reason: String,
    },
    /// The requested image size is zero or larger than the device allows.
    #[error("image size {width}×{height} is not supported (max {max} per side)")]
    BadSize {
        /// Requested width, px.
        width: u32,
        /// Requested height, px.
        height: u32,
        /// Largest texture side the device supports, px.
        max: u32,
    },
    /// A wgpu validation or out-of-memory error reported by the device.
    #[error("GPU error: {0}")]
    Gpu(String),
    /// Reading the rendered image back from the GPU failed.
    #[error("reading the frame back failed: {0}")]
    Readback(String),
    /// PNG encoding failed.
    #[error("PNG encoding failed: {0}")]
    Png(png::EncodingError),
}

impl From<png::EncodingError> for RenderError {
    fn from(e: png::EncodingError) -> Self {
        RenderError::Png(e)
    }
}
