//! Off-screen rendering: a device of its own, the shared [`RigRenderer`], readback to RGBA and
//! PNG. Works on Mesa's software rasterizers (llvmpipe via GL, lavapipe via Vulkan); the
//! backend follows `WGPU_BACKEND` (`gl`, `vulkan`, ...), otherwise wgpu chooses.

use super::renderer::{RenderOptions, RigRenderer};
use super::{OrbitCamera, RenderError, RigView};
use std::sync::{Arc, Mutex};
use std::time::Instant;

/// Colour format of the off-screen target (sRGB, so PNG bytes are display-ready).
pub const OFFSCREEN_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;

/// An 8-bit RGBA image, rows top to bottom, no padding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RgbaImage {
    /// Width, px.
    pub width: u32,
    /// Height, px.
    pub height: u32,
    /// `width × height × 4` bytes, sRGB, row-major from the top-left.
    pub pixels: Vec<u8>,
}

impl RgbaImage {
    /// The pixel at column `x`, row `y` (row 0 at the top), or `None` outside the image.
    pub fn pixel(&self, x: u32, y: u32) -> Option<[u8; 4]> {
        if x >= self.width || y >= self.height {
            return None;
        }
        let i = ((y * self.width + x) * 4) as usize;
        self.pixels.get(i..i + 4).and_then(|p| p.try_into().ok())
    }

    /// Encodes the image as an RGB PNG (alpha is always opaque and dropped).
    pub fn to_png(&self) -> Result<Vec<u8>, RenderError> {
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, self.width, self.height);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let rgb: Vec<u8> = self.pixels.chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]).collect();
        let mut writer = enc.write_header()?;
        writer.write_image_data(&rgb)?;
        writer.finish()?;
        Ok(out)
    }
}

struct Target {
    width: u32,
    height: u32,
    padded_bytes_per_row: u32,
    texture: wgpu::Texture,
    view: wgpu::TextureView,
    readback: wgpu::Buffer,
}

/// Keeps a device, the pipelines and the target between frames, so frame sequences render fast.
pub struct OffscreenRenderer {
    device: wgpu::Device,
    queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    renderer: RigRenderer,
    target: Option<Target>,
    errors: Arc<Mutex<Vec<String>>>,
}

impl std::fmt::Debug for OffscreenRenderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OffscreenRenderer")
            .field("adapter", &self.info.name)
            .field("backend", &self.info.backend)
            .field("sample_count", &self.renderer.sample_count())
            .finish_non_exhaustive()
    }
}

impl OffscreenRenderer {
    /// Creates a device on the adapter wgpu picks (honouring `WGPU_BACKEND`,
    /// `WGPU_POWER_PREF`, `WGPU_ADAPTER_NAME`) with 4× MSAA where supported.
    pub fn new() -> Result<Self, RenderError> {
        Self::with_sample_count(4)
    }

    /// As [`Self::new`] with at most `sample_count` samples per pixel (1 = no MSAA).
    pub fn with_sample_count(sample_count: u32) -> Result<Self, RenderError> {
        let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let backend_env = std::env::var("WGPU_BACKEND").ok();
        let adapter = pollster::block_on(pick_adapter(&instance)).map_err(|reason| RenderError::NoAdapter {
            backend_env: backend_env.clone(),
            reason,
        })?;
        let info = adapter.get_info();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("crowntwin offscreen"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_webgl2_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::NoDevice {
            adapter: format!("{} ({:?})", info.name, info.backend),
            reason: e.to_string(),
        })?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        let sink = errors.clone();
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            sink.lock().unwrap_or_else(|p| p.into_inner()).push(e.to_string());
        }));
        let samples = RigRenderer::pick_sample_count(&adapter, OFFSCREEN_FORMAT, sample_count);
        let renderer = RigRenderer::new(&device, OFFSCREEN_FORMAT, samples);
        let this = Self {
            device,
            queue,
            info,
            renderer,
            target: None,
            errors,
        };
        this.take_errors()?;
        Ok(this)
    }

    /// The adapter in use (name, backend, device type).
    pub fn adapter_info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// Samples per pixel in use.
    pub fn sample_count(&self) -> u32 {
        self.renderer.sample_count()
    }

    /// What is drawn besides the rig.
    pub fn options(&self) -> RenderOptions {
        self.renderer.options()
    }

    /// Changes what is drawn besides the rig.
    pub fn set_options(&mut self, options: RenderOptions) {
        self.renderer.set_options(options);
    }

    /// The device (to share with other GPU work).
    pub fn device(&self) -> &wgpu::Device {
        &self.device
    }

    /// The queue.
    pub fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    fn take_errors(&self) -> Result<(), RenderError> {
        let mut errs = self.errors.lock().unwrap_or_else(|p| p.into_inner());
        if errs.is_empty() {
            Ok(())
        } else {
            let msg = errs.join("; ");
            errs.clear();
            Err(RenderError::Gpu(msg))
        }
    }

    fn ensure_target(&mut self, width: u32, height: u32) -> Result<(), RenderError> {
        let max = self.device.limits().max_texture_dimension_2d;
        if width == 0 || height == 0 || width > max || height > max {
            return Err(RenderError::BadSize { width, height, max });
        }
        if self
            .target
            .as_ref()
            .is_some_and(|t| t.width == width && t.height == height)
        {
            return Ok(());
        }
        let texture = self.device.create_texture(&wgpu::TextureDescriptor {
            label: Some("crowntwin offscreen target"),
            size: wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: OFFSCREEN_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        // Rows of a texture-to-buffer copy must be padded to 256 bytes.
        let padded_bytes_per_row =
            (width * 4).div_ceil(wgpu::COPY_BYTES_PER_ROW_ALIGNMENT) * wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let readback = self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("crowntwin readback"),
            size: padded_bytes_per_row as u64 * height as u64,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        self.target = Some(Target {
            width,
            height,
            padded_bytes_per_row,
            texture,
            view,
            readback,
        });
        Ok(())
    }

    /// Renders one frame and reads it back.
    pub fn render_rgba(
        &mut self,
        view: &RigView,
        camera: &OrbitCamera,
        width: u32,
        height: u32,
    ) -> Result<RgbaImage, RenderError> {
        self.ensure_target(width, height)?;
        let Some(t) = &self.target else {
            return Err(RenderError::Readback("no target".into()));
        };
        // The same path the window uses: prepare + encode into a texture view.
        self.renderer
            .prepare(&self.device, &self.queue, view, camera, width, height);
        let mut encoder = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("crowntwin offscreen"),
        });
        self.renderer.encode(&self.device, &mut encoder, &t.view);
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &t.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &t.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(t.padded_bytes_per_row),
                    rows_per_image: Some(height),
                },
            },
            wgpu::Extent3d {
                width,
                height,
                depth_or_array_layers: 1,
            },
        );
        self.queue.submit(Some(encoder.finish()));
        self.take_errors()?;

        let (tx, rx) = std::sync::mpsc::channel();
        t.readback.map_async(wgpu::MapMode::Read, .., move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        rx.recv()
            .map_err(|e| RenderError::Readback(e.to_string()))?
            .map_err(|e| RenderError::Readback(e.to_string()))?;
        let mut pixels = Vec::with_capacity((width * height * 4) as usize);
        {
            let data = t
                .readback
                .get_mapped_range(..)
                .map_err(|e| RenderError::Readback(e.to_string()))?;
            for row in data.chunks_exact(t.padded_bytes_per_row as usize).take(height as usize) {
                pixels.extend_from_slice(&row[..(width * 4) as usize]);
            }
        }
        t.readback.unmap();
        self.take_errors()?;
        Ok(RgbaImage { width, height, pixels })
    }

    /// Renders one frame and encodes it as PNG.
    pub fn render_png(
        &mut self,
        view: &RigView,
        camera: &OrbitCamera,
        width: u32,
        height: u32,
    ) -> Result<Vec<u8>, RenderError> {
        self.render_rgba(view, camera, width, height)?.to_png()
    }
}

/// The adapter wgpu would give by default, or a clear reason why there is none.
async fn pick_adapter(instance: &wgpu::Instance) -> Result<wgpu::Adapter, String> {
    // WGPU_ADAPTER_NAME picks by name (the wgpu utility of that name panics on no match).
    if let Ok(name) = std::env::var("WGPU_ADAPTER_NAME") {
        let name = name.to_lowercase();
        for a in instance.enumerate_adapters(wgpu::Backends::all()).await {
            if a.get_info().name.to_lowercase().contains(&name) {
                return Ok(a);
            }
        }
        return Err(format!("no adapter name contains WGPU_ADAPTER_NAME={name:?}"));
    }
    instance
        .request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::from_env().unwrap_or_default(),
            force_fallback_adapter: false,
            compatible_surface: None,
            ..Default::default()
        })
        .await
        .map_err(|e| e.to_string())
}

/// One-shot: creates an [`OffscreenRenderer`], renders one frame, returns the PNG bytes. For
/// more than one frame keep an [`OffscreenRenderer`].
pub fn render_png(view: &RigView, camera: &OrbitCamera, width: u32, height: u32) -> Result<Vec<u8>, RenderError> {
    OffscreenRenderer::new()?.render_png(view, camera, width, height)
}

/// Frame time measured by [`bench()`].
#[derive(Debug, Clone, PartialEq)]
pub struct BenchResult {
    /// Frames timed (after warm-up).
    pub frames: u32,
    /// Image width, px.
    pub width: u32,
    /// Image height, px.
    pub height: u32,
    /// Mean wall time per frame including readback to CPU memory, ms.
    pub ms_per_frame: f64,
    /// Adapter name and backend.
    pub adapter: String,
    /// Samples per pixel.
    pub sample_count: u32,
}

/// Renders `frames` frames of a heaving rig at `width × height` with readback, with the
/// default [`OffscreenRenderer::new`] settings (4× MSAA where supported), and returns the mean
/// frame time (three untimed warm-up frames first).
pub fn bench(frames: u32, width: u32, height: u32) -> Result<BenchResult, RenderError> {
    bench_with_samples(frames, width, height, 4)
}

/// As [`bench()`] with at most `sample_count` samples per pixel (1 = no MSAA).
pub fn bench_with_samples(frames: u32, width: u32, height: u32, sample_count: u32) -> Result<BenchResult, RenderError> {
    let mut r = OffscreenRenderer::with_sample_count(sample_count)?;
    let cam = OrbitCamera::default();
    let frame = |i: u32| {
        let t = i as f64 * 0.02;
        RigView {
            time_s: t,
            heave_m: 0.26 * (std::f64::consts::TAU * 0.08 * t).sin(),
            stroke_m: 0.5 + 0.2 * (std::f64::consts::TAU * 0.08 * t).sin(),
            ..RigView::default()
        }
    };
    for i in 0..3 {
        r.render_rgba(&frame(i), &cam, width, height)?;
    }
    let start = Instant::now();
    let frames = frames.max(1);
    for i in 0..frames {
        r.render_rgba(&frame(i + 3), &cam, width, height)?;
    }
    let ms = start.elapsed().as_secs_f64() * 1e3 / frames as f64;
    Ok(BenchResult {
        frames,
        width,
        height,
        ms_per_frame: ms,
        adapter: format!("{} ({:?})", r.info.name, r.info.backend),
        sample_count: r.sample_count(),
    })
}
