//! GPU side: pipelines, buffers and the one render path shared by the window and headless.
//!
//! Per frame: [`RigRenderer::prepare`] uploads the rig, camera and HUD (a few hundred instances,
//! a few thousand overlay vertices); then either [`RigRenderer::encode`] records a render pass of
//! its own into a target view (window texture, egui-registered texture, off-screen texture), or
//! [`RigRenderer::draw`] draws into a pass someone else began. [`RigRenderer::render`] does
//! prepare + encode + submit.
//!
//! # In an egui app (eframe 0.37, `egui_wgpu`)
//!
//! Two ways, both without egui types in this module:
//!
//! - **Own texture** (simplest, any egui settings): create a texture of the viewport's pixel size
//!   (`RENDER_ATTACHMENT | TEXTURE_BINDING`), `RigRenderer::new(device, format, 4)`, call
//!   [`RigRenderer::render`] each frame and show the texture with
//!   `egui_wgpu::Renderer::register_native_texture` / `update_egui_texture_from_wgpu_texture`.
//! - **Paint callback** (the `custom3d_wgpu` pattern): insert a `RigRenderer` made with
//!   `render_state.target_format` and the app's MSAA count into `callback_resources` (it is
//!   `Send + Sync`); in `CallbackTrait::prepare` call [`RigRenderer::prepare`] with the
//!   callback rect's pixel size; in `paint` call [`RigRenderer::draw`]. This needs
//!   `NativeOptions { depth_buffer: 32, .. }` so egui's pass has a [`DEPTH_FORMAT`] attachment.
//!
//! One `RigRenderer` holds one prepared frame: use one per viewport.

use super::RigView;
use super::camera::OrbitCamera;
use super::hud::{self, OverlayVertex};
use super::mesh::{MeshKind, MeshSet, Vertex};
use super::rig::{self, Material, Part, Role};
use bytemuck::{Pod, Zeroable};
use glam::Vec3;
use std::ops::Range;

/// Depth buffer format of the scene pass. A caller that draws into its own pass with
/// [`RigRenderer::draw`] must attach a depth buffer of this format.
pub const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

/// What to draw besides the rig.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RenderOptions {
    /// The head-up display (readouts, bars, force legend).
    pub show_hud: bool,
    /// The force arrows.
    pub show_forces: bool,
    /// The background gradient (otherwise the pass clears to its colour only).
    pub show_background: bool,
}

impl Default for RenderOptions {
    fn default() -> Self {
        Self {
            show_hud: true,
            show_forces: true,
            show_background: true,
        }
    }
}

/// Uniforms shared by both shaders (layout of `Globals` in `shaders/*.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct Globals {
    view_proj: [[f32; 4]; 4],
    eye: [f32; 4],
    light_dir: [f32; 4],
    light_color: [f32; 4],
    sky: [f32; 4],
    ground: [f32; 4],
    fog: [f32; 4],
    viewport: [f32; 4],
}

/// Per-instance data (locations 2..=10 of `shaders/scene.wgsl`).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
struct InstanceRaw {
    model: [[f32; 4]; 4],
    normal: [[f32; 4]; 3],
    color: [f32; 4],
    params: [f32; 4],
}

impl InstanceRaw {
    fn from_part(p: &Part) -> Self {
        let n = rig::normal_matrix(&p.model);
        let (kind, specular, emissive) = match p.material {
            Material::Lit { specular, emissive } => (0.0, specular, emissive),
            Material::FloorGrid => (1.0, 0.05, 0.0),
        };
        Self {
            model: p.model.to_cols_array_2d(),
            normal: [
                n.x_axis.extend(0.0).into(),
                n.y_axis.extend(0.0).into(),
                n.z_axis.extend(0.0).into(),
            ],
            color: p.color.extend(1.0).into(),
            params: [kind, specular, emissive, 0.0],
        }
    }
}

const CLEAR: wgpu::Color = wgpu::Color {
    r: 0.012,
    g: 0.016,
    b: 0.022,
    a: 1.0,
};

/// Colour + depth (and MSAA) attachments sized to the target.
struct Attachments {
    width: u32,
    height: u32,
    depth: wgpu::TextureView,
    msaa: Option<wgpu::TextureView>,
}

/// Draws the rig. Create once per device and target format; call [`Self::render`] (or
/// [`Self::prepare`] + [`Self::encode`]) every frame.
pub struct RigRenderer {
    format: wgpu::TextureFormat,
    sample_count: u32,
    options: RenderOptions,
    scene_pipeline: wgpu::RenderPipeline,
    overlay_pipeline: wgpu::RenderPipeline,
    background_pipeline: wgpu::RenderPipeline,
    globals: wgpu::Buffer,
    bind_group: wgpu::BindGroup,
    mesh_vertices: wgpu::Buffer,
    mesh_indices: wgpu::Buffer,
    mesh_ranges: [Range<u32>; 5],
    instances: wgpu::Buffer,
    instance_capacity: u64,
    overlay: wgpu::Buffer,
    overlay_capacity: u64,
    /// Instance ranges per mesh kind of the prepared frame.
    draws: Vec<(MeshKind, Range<u32>)>,
    background_range: Range<u32>,
    hud_range: Range<u32>,
    attachments: Option<Attachments>,
    /// Viewport size of the last [`Self::prepare`].
    prepared_size: (u32, u32),
}

fn create_buffer(device: &wgpu::Device, label: &str, size: u64, usage: wgpu::BufferUsages) -> wgpu::Buffer {
    device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size,
        usage,
        mapped_at_creation: false,
    })
}

/// Pipeline for screen-space triangles: the HUD (blended, on top of everything) or the
/// background (opaque, at the far plane behind the scene).
fn make_overlay_pipeline(
    device: &wgpu::Device,
    layout: &wgpu::PipelineLayout,
    shader: &wgpu::ShaderModule,
    format: wgpu::TextureFormat,
    multisample: wgpu::MultisampleState,
    background: bool,
) -> wgpu::RenderPipeline {
    let attrs = wgpu::vertex_attr_array![0 => Float32x2, 1 => Float32x4];
    device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some(if background {
            "crowntwin background"
        } else {
            "crowntwin hud"
        }),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module: shader,
            entry_point: Some(if background { "vs_background" } else { "vs_main" }),
            compilation_options: Default::default(),
            buffers: &[Some(wgpu::VertexBufferLayout {
                array_stride: std::mem::size_of::<OverlayVertex>() as u64,
                step_mode: wgpu::VertexStepMode::Vertex,
                attributes: &attrs,
            })],
        },
        primitive: wgpu::PrimitiveState {
            topology: wgpu::PrimitiveTopology::TriangleList,
            ..Default::default()
        },
        depth_stencil: Some(wgpu::DepthStencilState {
            format: DEPTH_FORMAT,
            depth_write_enabled: Some(false),
            depth_compare: Some(if background {
                wgpu::CompareFunction::LessEqual
            } else {
                wgpu::CompareFunction::Always
            }),
            stencil: Default::default(),
            bias: Default::default(),
        }),
        multisample,
        fragment: Some(wgpu::FragmentState {
            module: shader,
            entry_point: Some("fs_main"),
            compilation_options: Default::default(),
            targets: &[Some(wgpu::ColorTargetState {
                format,
                blend: if background {
                    None
                } else {
                    Some(wgpu::BlendState::ALPHA_BLENDING)
                },
                write_mask: wgpu::ColorWrites::ALL,
            })],
        }),
        multiview_mask: None,
        cache: None,
    })
}

fn create_init(device: &wgpu::Device, label: &str, data: &[u8], usage: wgpu::BufferUsages) -> wgpu::Buffer {
    use wgpu::util::DeviceExt;
    device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some(label),
        contents: data,
        usage,
    })
}

impl RigRenderer {
    /// Creates pipelines and static buffers for drawing into targets of `format` with
    /// `sample_count` samples per pixel (1 = no MSAA; use [`Self::pick_sample_count`]).
    pub fn new(device: &wgpu::Device, format: wgpu::TextureFormat, sample_count: u32) -> Self {
        let sample_count = sample_count.max(1);
        let scene_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("crowntwin scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/scene.wgsl").into()),
        });
        let overlay_shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("crowntwin overlay.wgsl"),
            source: wgpu::ShaderSource::Wgsl(include_str!("../../shaders/overlay.wgsl").into()),
        });
        let bgl = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("crowntwin globals layout"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX | wgpu::ShaderStages::FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: wgpu::BufferSize::new(std::mem::size_of::<Globals>() as u64),
                },
                count: None,
            }],
        });
        let globals = create_buffer(
            device,
            "crowntwin globals",
            std::mem::size_of::<Globals>() as u64,
            wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
        );
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("crowntwin globals"),
            layout: &bgl,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: globals.as_entire_binding(),
            }],
        });
        let layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("crowntwin layout"),
            bind_group_layouts: &[Some(&bgl)],
            immediate_size: 0,
        });

        let vertex_attrs = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3];
        let instance_attrs = wgpu::vertex_attr_array![
            2 => Float32x4, 3 => Float32x4, 4 => Float32x4, 5 => Float32x4,
            6 => Float32x4, 7 => Float32x4, 8 => Float32x4,
            9 => Float32x4, 10 => Float32x4
        ];
        let multisample = wgpu::MultisampleState {
            count: sample_count,
            mask: !0,
            alpha_to_coverage_enabled: false,
        };
        let scene_pipeline = device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
            label: Some("crowntwin scene"),
            layout: Some(&layout),
            vertex: wgpu::VertexState {
                module: &scene_shader,
                entry_point: Some("vs_main"),
                compilation_options: Default::default(),
                buffers: &[
                    Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<Vertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &vertex_attrs,
                    }),
                    Some(wgpu::VertexBufferLayout {
                        array_stride: std::mem::size_of::<InstanceRaw>() as u64,
                        step_mode: wgpu::VertexStepMode::Instance,
                        attributes: &instance_attrs,
                    }),
                ],
            },
            primitive: wgpu::PrimitiveState {
                topology: wgpu::PrimitiveTopology::TriangleList,
                front_face: wgpu::FrontFace::Ccw,
                cull_mode: Some(wgpu::Face::Back),
                ..Default::default()
            },
            depth_stencil: Some(wgpu::DepthStencilState {
                format: DEPTH_FORMAT,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: Default::default(),
                bias: Default::default(),
            }),
            multisample,
            fragment: Some(wgpu::FragmentState {
                module: &scene_shader,
                entry_point: Some("fs_main"),
                compilation_options: Default::default(),
                targets: &[Some(wgpu::ColorTargetState {
                    format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })],
            }),
            multiview_mask: None,
            cache: None,
        });
        let overlay_pipeline = make_overlay_pipeline(device, &layout, &overlay_shader, format, multisample, false);
        let background_pipeline = make_overlay_pipeline(device, &layout, &overlay_shader, format, multisample, true);

        let meshes = MeshSet::build();
        let mesh_vertices = create_init(
            device,
            "crowntwin mesh vertices",
            bytemuck::cast_slice(&meshes.vertices),
            wgpu::BufferUsages::VERTEX,
        );
        let mesh_indices = create_init(
            device,
            "crowntwin mesh indices",
            bytemuck::cast_slice(&meshes.indices),
            wgpu::BufferUsages::INDEX,
        );
        let instance_capacity = 512;
        let overlay_capacity = 16 * 1024;
        let instances = create_buffer(
            device,
            "crowntwin instances",
            instance_capacity * std::mem::size_of::<InstanceRaw>() as u64,
            wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        );
        let overlay = create_buffer(
            device,
            "crowntwin overlay",
            overlay_capacity * std::mem::size_of::<OverlayVertex>() as u64,
            wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
        );
        Self {
            format,
            sample_count,
            options: RenderOptions::default(),
            scene_pipeline,
            overlay_pipeline,
            background_pipeline,
            globals,
            bind_group,
            mesh_vertices,
            mesh_indices,
            mesh_ranges: meshes.ranges,
            instances,
            instance_capacity,
            overlay,
            overlay_capacity,
            draws: Vec::new(),
            background_range: 0..0,
            hud_range: 0..0,
            attachments: None,
            prepared_size: (1, 1),
        }
    }

    /// The largest of `desired`, 4 or 1 samples per pixel that the adapter supports for both
    /// `format` and [`DEPTH_FORMAT`].
    pub fn pick_sample_count(adapter: &wgpu::Adapter, format: wgpu::TextureFormat, desired: u32) -> u32 {
        let ok = |n: u32| {
            adapter
                .get_texture_format_features(format)
                .flags
                .sample_count_supported(n)
                && adapter
                    .get_texture_format_features(DEPTH_FORMAT)
                    .flags
                    .sample_count_supported(n)
        };
        [desired, 4, 1]
            .into_iter()
            .find(|&n| n <= desired.max(1) && ok(n))
            .unwrap_or(1)
    }

    /// Target colour format the pipelines were made for.
    pub fn format(&self) -> wgpu::TextureFormat {
        self.format
    }

    /// Samples per pixel.
    pub fn sample_count(&self) -> u32 {
        self.sample_count
    }

    /// What is drawn besides the rig.
    pub fn options(&self) -> RenderOptions {
        self.options
    }

    /// Changes what is drawn besides the rig (takes effect at the next [`Self::prepare`]).
    pub fn set_options(&mut self, options: RenderOptions) {
        self.options = options;
    }

    /// Uploads one frame: the rig geometry for `view`, the camera and the overlay for a
    /// `width × height` viewport. Follow with [`Self::encode`] (own render pass) or
    /// [`Self::draw`] (a pass the caller began, e.g. an egui-wgpu paint callback).
    pub fn prepare(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        view: &RigView,
        camera: &OrbitCamera,
        width: u32,
        height: u32,
    ) {
        let (width, height) = (width.max(1), height.max(1));
        self.prepared_size = (width, height);

        // Scene instances grouped by mesh kind (one draw call per kind).
        let mut parts = rig::build_scene(view);
        if !self.options.show_forces {
            parts.retain(|p| {
                !matches!(
                    p.role,
                    Role::LiftArrow | Role::FrictionArrow | Role::RackArrow | Role::HookArrow
                )
            });
        }
        parts.sort_by_key(|p| p.mesh);
        let raw: Vec<InstanceRaw> = parts.iter().map(InstanceRaw::from_part).collect();
        self.draws.clear();
        let mut start = 0usize;
        while start < parts.len() {
            let kind = parts[start].mesh;
            let end = start + parts[start..].iter().take_while(|p| p.mesh == kind).count();
            self.draws.push((kind, start as u32..end as u32));
            start = end;
        }
        if raw.len() as u64 > self.instance_capacity {
            self.instance_capacity = (raw.len() as u64).next_power_of_two();
            self.instances = create_buffer(
                device,
                "crowntwin instances",
                self.instance_capacity * std::mem::size_of::<InstanceRaw>() as u64,
                wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            );
        }
        if !raw.is_empty() {
            queue.write_buffer(&self.instances, 0, bytemuck::cast_slice(&raw));
        }

        // Overlay: background (drawn behind the scene) then HUD (on top).
        let mut overlay = Vec::new();
        if self.options.show_background {
            overlay.extend(hud::background(width, height));
        }
        let bg_end = overlay.len() as u32;
        if self.options.show_hud {
            overlay.extend(hud::build_hud(view, width, height));
        }
        self.background_range = 0..bg_end;
        self.hud_range = bg_end..overlay.len() as u32;
        if overlay.len() as u64 > self.overlay_capacity {
            self.overlay_capacity = (overlay.len() as u64).next_power_of_two();
            self.overlay = create_buffer(
                device,
                "crowntwin overlay",
                self.overlay_capacity * std::mem::size_of::<OverlayVertex>() as u64,
                wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            );
        }
        if self.format.is_srgb() {
            // The overlay shader passes colours through; the hardware encodes to sRGB.
            for v in &mut overlay {
                let lin = rig::palette::srgb_to_linear(Vec3::new(v.color[0], v.color[1], v.color[2]));
                v.color = [lin.x, lin.y, lin.z, v.color[3]];
            }
        }
        if !overlay.is_empty() {
            queue.write_buffer(&self.overlay, 0, bytemuck::cast_slice(&overlay));
        }

        let light = Vec3::new(-0.45, -0.75, 0.9).normalize();
        let globals = Globals {
            view_proj: camera.view_proj(width as f32 / height as f32).to_cols_array_2d(),
            eye: camera.eye().extend(1.0).into(),
            light_dir: light.extend(0.0).into(),
            light_color: [1.55, 1.5, 1.42, 0.0],
            sky: [0.30, 0.34, 0.40, 0.0],
            ground: [0.10, 0.095, 0.09, 0.0],
            fog: [0.020, 0.030, 0.041, 0.045],
            viewport: [
                width as f32,
                height as f32,
                if self.format.is_srgb() { 0.0 } else { 1.0 },
                0.0,
            ],
        };
        queue.write_buffer(&self.globals, 0, bytemuck::bytes_of(&globals));
    }

    fn ensure_attachments(&mut self, device: &wgpu::Device, width: u32, height: u32) {
        if self
            .attachments
            .as_ref()
            .is_some_and(|a| a.width == width && a.height == height)
        {
            return;
        }
        let size = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let depth = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("crowntwin depth"),
            size,
            mip_level_count: 1,
            sample_count: self.sample_count,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let msaa = (self.sample_count > 1).then(|| {
            device
                .create_texture(&wgpu::TextureDescriptor {
                    label: Some("crowntwin msaa colour"),
                    size,
                    mip_level_count: 1,
                    sample_count: self.sample_count,
                    dimension: wgpu::TextureDimension::D2,
                    format: self.format,
                    usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
                    view_formats: &[],
                })
                .create_view(&Default::default())
        });
        self.attachments = Some(Attachments {
            width,
            height,
            depth: depth.create_view(&Default::default()),
            msaa,
        });
    }

    /// Records the frame prepared by [`Self::prepare`] into `encoder` as one render pass that
    /// clears and draws into `target` (a single-sampled view of the format given to
    /// [`Self::new`], of the size given to `prepare`). Creates the depth (and MSAA) attachments
    /// when the size changes.
    pub fn encode(&mut self, device: &wgpu::Device, encoder: &mut wgpu::CommandEncoder, target: &wgpu::TextureView) {
        let (width, height) = self.prepared_size;
        self.ensure_attachments(device, width, height);
        let Some(att) = &self.attachments else {
            return;
        };
        let (view, resolve_target) = match &att.msaa {
            Some(msaa) => (msaa, Some(target)),
            None => (target, None),
        };
        let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
            label: Some("crowntwin rig"),
            color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                view,
                depth_slice: None,
                resolve_target,
                ops: wgpu::Operations {
                    load: wgpu::LoadOp::Clear(CLEAR),
                    store: if resolve_target.is_some() {
                        wgpu::StoreOp::Discard
                    } else {
                        wgpu::StoreOp::Store
                    },
                },
            })],
            depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                view: &att.depth,
                depth_ops: Some(wgpu::Operations {
                    load: wgpu::LoadOp::Clear(1.0),
                    store: wgpu::StoreOp::Discard,
                }),
                stencil_ops: None,
            }),
            timestamp_writes: None,
            occlusion_query_set: None,
            multiview_mask: None,
        });
        self.draw(&mut pass);
    }

    /// Draws the prepared frame into a render pass the caller began, whose colour attachment has
    /// the format and sample count of this renderer and whose depth attachment is
    /// [`DEPTH_FORMAT`] cleared to 1.
    pub fn draw(&self, pass: &mut wgpu::RenderPass<'_>) {
        pass.set_bind_group(0, &self.bind_group, &[]);
        pass.set_pipeline(&self.scene_pipeline);
        pass.set_vertex_buffer(0, self.mesh_vertices.slice(..));
        pass.set_vertex_buffer(1, self.instances.slice(..));
        pass.set_index_buffer(self.mesh_indices.slice(..), wgpu::IndexFormat::Uint32);
        for (kind, instances) in &self.draws {
            pass.draw_indexed(self.mesh_ranges[kind.index()].clone(), 0, instances.clone());
        }
        // Background after the opaque scene: the depth test leaves only the empty pixels.
        if !self.background_range.is_empty() {
            pass.set_pipeline(&self.background_pipeline);
            pass.set_vertex_buffer(0, self.overlay.slice(..));
            pass.draw(self.background_range.clone(), 0..1);
        }
        if !self.hud_range.is_empty() {
            pass.set_pipeline(&self.overlay_pipeline);
            pass.set_vertex_buffer(0, self.overlay.slice(..));
            pass.draw(self.hud_range.clone(), 0..1);
        }
    }

    /// Prepares, records and submits one frame into `target` (`width × height`, the format given
    /// to [`Self::new`]). This is the whole per-frame path of both the window and headless.
    #[allow(clippy::too_many_arguments)]
    pub fn render(
        &mut self,
        device: &wgpu::Device,
        queue: &wgpu::Queue,
        target: &wgpu::TextureView,
        width: u32,
        height: u32,
        view: &RigView,
        camera: &OrbitCamera,
    ) -> wgpu::SubmissionIndex {
        self.prepare(device, queue, view, camera, width, height);
        let mut encoder = device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("crowntwin frame"),
        });
        self.encode(device, &mut encoder, target);
        queue.submit(Some(encoder.finish()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// egui-wgpu keeps callback resources in a type map that needs `Send + Sync + 'static`.
    #[test]
    fn renderer_can_live_in_egui_callback_resources() {
        fn assert_send_sync<T: Send + Sync + 'static>() {}
        assert_send_sync::<RigRenderer>();
    }

    /// The uniform and instance layouts must match `shaders/scene.wgsl` (std140-like: 16-byte
    /// aligned vec4 fields only).
    #[test]
    fn gpu_struct_sizes() {
        assert_eq!(std::mem::size_of::<Globals>(), 64 + 7 * 16);
        assert_eq!(std::mem::size_of::<InstanceRaw>(), 9 * 16);
        assert_eq!(std::mem::size_of::<OverlayVertex>(), 24);
    }
}
