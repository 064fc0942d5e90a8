//! The 3D viewport: [`RigRenderer`] draws into a texture of the viewport's pixel size, which
//! egui shows as an image (the renderer's "own texture" path, `render/renderer.rs` docs).
//!
//! Why a texture rather than an `egui_wgpu` paint callback: egui's render pass then needs a
//! depth attachment (`NativeOptions::depth_buffer`) and the renderer's MSAA count must equal
//! egui's. The texture path has its own depth and 4× MSAA attachments, works with egui's default
//! settings, and works in egui_kittest's headless renderer (whose pass has no depth buffer), so
//! the UI tests see the same 3D pixels the window shows. The cost is one texture sample per pixel.
//!
//! Mouse: drag with the primary button to orbit, with the secondary or middle button (or
//! shift + primary) to pan, scroll to zoom, double-click to reset the camera.

use crate::render::{OrbitCamera, RenderOptions, RigRenderer, RigView};
use eframe::egui;
use eframe::egui_wgpu::{self, wgpu};

/// Format of the viewport texture: egui samples textures as gamma-encoded values, and the
/// renderer gamma-encodes in its shader for non-sRGB targets.
const FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;

struct Target {
    size: [u32; 2],
    // Kept alive while egui samples it.
    _texture: wgpu::Texture,
    view: wgpu::TextureView,
    id: egui::TextureId,
}

/// The 3D view of the rig.
pub struct Viewport3d {
    renderer: Option<RigRenderer>,
    target: Option<Target>,
    /// The camera (orbit/pan/zoom).
    pub camera: OrbitCamera,
    /// Force arrows, HUD, background.
    pub options: RenderOptions,
    /// Why there is no 3D view, if there is none.
    pub unavailable: Option<String>,
    /// CPU time of the last 3D frame (prepare + encode + submit), ms; measured by the app
    /// with its clock.
    pub last_ms: f64,
}

impl Viewport3d {
    /// A viewport on `render_state`; without one (no wgpu) it shows why.
    pub fn new(render_state: Option<&egui_wgpu::RenderState>) -> Viewport3d {
        let (renderer, unavailable) = match render_state {
            Some(rs) => {
                let samples = RigRenderer::pick_sample_count(&rs.adapter, FORMAT, 4);
                (Some(RigRenderer::new(&rs.device, FORMAT, samples)), None)
            }
            None => (None, Some("3D view unavailable: no wgpu render state".to_string())),
        };
        Viewport3d {
            renderer,
            target: None,
            camera: OrbitCamera::default(),
            options: RenderOptions::default(),
            unavailable,
            last_ms: 0.0,
        }
    }

    /// Draws the viewport into the space `ui` offers and handles the mouse.
    pub fn ui(&mut self, ui: &mut egui::Ui, render_state: Option<&egui_wgpu::RenderState>, view: &RigView) {
        let rect = ui.available_rect_before_wrap();
        let response = ui.allocate_rect(rect, egui::Sense::click_and_drag()).on_hover_text(
            "3D view: drag to orbit, right-drag or shift-drag to pan, scroll to zoom, double-click to reset",
        );
        self.handle_input(ui, &response, rect);
        let (Some(rs), Some(renderer)) = (render_state, self.renderer.as_mut()) else {
            let msg = self.unavailable.as_deref().unwrap_or("3D view unavailable");
            ui.painter().rect_filled(rect, 0.0, egui::Color32::from_gray(20));
            ui.painter().text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                msg,
                egui::FontId::proportional(14.0),
                egui::Color32::LIGHT_GRAY,
            );
            return;
        };
        let ppp = ui.ctx().pixels_per_point();
        let max = rs.device.limits().max_texture_dimension_2d.max(1);
        let w = ((rect.width() * ppp).round() as u32).clamp(1, max);
        let h = ((rect.height() * ppp).round() as u32).clamp(1, max);
        if self.target.as_ref().is_none_or(|t| t.size != [w, h]) {
            let texture = rs.device.create_texture(&wgpu::TextureDescriptor {
                label: Some("crowntwin viewport"),
                size: wgpu::Extent3d {
                    width: w,
                    height: h,
                    depth_or_array_layers: 1,
                },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::TEXTURE_BINDING,
                view_formats: &[],
            });
            let tv = texture.create_view(&wgpu::TextureViewDescriptor::default());
            let mut egui_renderer = rs.renderer.write();
            let id = match self.target.take() {
                Some(old) => {
                    egui_renderer.update_egui_texture_from_wgpu_texture(
                        &rs.device,
                        &tv,
                        wgpu::FilterMode::Linear,
                        old.id,
                    );
                    old.id
                }
                None => egui_renderer.register_native_texture(&rs.device, &tv, wgpu::FilterMode::Linear),
            };
            self.target = Some(Target {
                size: [w, h],
                _texture: texture,
                view: tv,
                id,
            });
        }
        let Some(target) = &self.target else {
            return;
        };
        renderer.set_options(self.options);
        renderer.render(&rs.device, &rs.queue, &target.view, w, h, view, &self.camera);
        ui.painter().image(
            target.id,
            rect,
            egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
            egui::Color32::WHITE,
        );
    }

    fn handle_input(&mut self, ui: &egui::Ui, response: &egui::Response, rect: egui::Rect) {
        let delta = response.drag_delta();
        let shift = ui.input(|i| i.modifiers.shift);
        let d = glam::Vec2::new(delta.x, delta.y);
        if response.dragged_by(egui::PointerButton::Primary) && !shift {
            self.camera.orbit(d);
        } else if response.dragged_by(egui::PointerButton::Secondary)
            || response.dragged_by(egui::PointerButton::Middle)
            || (response.dragged_by(egui::PointerButton::Primary) && shift)
        {
            self.camera.pan(d, rect.height().max(1.0));
        }
        if response.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.zoom(scroll);
            }
        }
        if response.double_clicked() {
            self.camera = OrbitCamera::default();
        }
    }
}
