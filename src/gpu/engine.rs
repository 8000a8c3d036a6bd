//! The compute engine: uploads a [`PackedScene`] (`upload.rs`) and renders it with the WGSL
//! kernel (`kernel.rs`), in tiled submissions (`dispatch.rs`), read back in place
//! (`readback.rs`).

use bytemuck::Zeroable;

use super::buffer::Buffer;
use super::context::{Context, DeviceInfo, DeviceSelector};
use super::dispatch::{
    self, dispatch, tile_size, Bound, Timestamps, ARRAY_TESTS_PER_SUBMISSION,
    BVH_PIXELS_PER_SUBMISSION,
};
use super::kernel::Kernel;
use super::readback::Outputs;
use super::shader;
use super::upload::{Limits, SceneFlags, SceneImages, UploadStats};
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::image::RadianceImage;
use crate::layout::{GpuRay, Params};
use crate::packed::PackedScene;
use crate::settings::{Accel, RenderSettings};

/// Default workgroup edge of the image kernel (`WORKGROUP_SIDE` in `shaders/raycast.wgsl`);
/// 8×8 measured best on lavapipe (docs/design.md). [`GpuOptions::workgroup`] chooses another.
pub const WORKGROUP: u32 = 8;

/// llvmpipe stops every loop of an invocation after this many iterations together (then exits
/// them silently); the kernel reports what it cut short (`CUT_SHORT`). Errors spell it 65 535.
const LLVMPIPE_LOOP_LIMIT: u64 = 65_535;

/// How to open the engine.
#[derive(Clone, Debug, Default)]
pub struct GpuOptions {
    /// Which device (default: discrete GPUs first).
    pub device: Option<DeviceSelector>,
    /// Enable VK_LAYER_KHRONOS_validation.
    pub validation: bool,
    /// The Vulkan loader library to use instead of the system's.
    pub vulkan_library: Option<std::path::PathBuf>,
    /// Treat the device's maxStorageBufferRange as at most this many bytes (tests use it to
    /// exercise the limit without a huge scene).
    pub storage_buffer_limit: Option<u64>,
    /// Treat the device's maxImageDimension2D as at most this (tests use it to exercise the
    /// limit on the BVH node and triangle images).
    pub image_dimension_limit: Option<u32>,
    /// Edge of the image kernel's square workgroups (default [`WORKGROUP`]).
    pub workgroup: Option<u32>,
    /// Compile the kernels as for a device without `shaderFloat64` (the f32 edge-function
    /// fallback that many real GPUs take), even where the device has it; tests run lavapipe so.
    pub no_float64: bool,
}

/// The result of one render.
#[derive(Clone, Debug)]
pub struct GpuRender {
    pub image: RadianceImage,
    /// Scene triangle index hit by each pixel, `u32::MAX` for a miss.
    pub hit_ids: Vec<u32>,
    /// Sum of the dispatches' GPU time from timestamp queries (None if unsupported).
    pub gpu_seconds: Option<f64>,
    pub submissions: u32,
}

/// The Vulkan engine: the device context and everything created on it. Every object frees
/// itself on drop and holds the device, which goes with the last of them.
pub struct GpuEngine {
    /// Kernels by (textured, entry point), created when first needed.
    kernels: Vec<((bool, shader::Entry), Kernel)>,
    timestamps: Option<Timestamps>,
    scene: Option<SceneImages>,
    output: Option<Outputs>,
    limits: Limits,
    workgroup: u32,
    float64: bool,
    ctx: Context,
}

impl GpuEngine {
    pub fn new(options: &GpuOptions) -> Result<GpuEngine> {
        let ctx = Context::new(
            options.vulkan_library.as_deref(),
            options.device.as_ref(),
            options.validation,
        )?;
        if ctx.info.max_push_constants_size < std::mem::size_of::<Params>() as u32 {
            return Err(Error::Gpu(format!(
                "{}: maxPushConstantsSize {} is below the kernel's {} bytes",
                ctx.info.name,
                ctx.info.max_push_constants_size,
                std::mem::size_of::<Params>()
            )));
        }
        if !ctx.info.row_image_storage {
            return Err(Error::Gpu(format!(
                "{}: R32G32B32A32_UINT has no STORAGE_IMAGE support with optimal tiling (Vulkan requires it; the scene's arrays are read from such images)",
                ctx.info.name
            )));
        }
        let workgroup = options.workgroup.unwrap_or(WORKGROUP);
        let limit = ctx.info.max_compute_work_group_invocations;
        if workgroup == 0 || workgroup * workgroup > limit {
            return Err(Error::Gpu(format!(
                "{}: a {workgroup}×{workgroup} workgroup exceeds maxComputeWorkGroupInvocations {limit}",
                ctx.info.name
            )));
        }
        // A forced limit (tests) can only lower the device's.
        let limits = Limits {
            storage_buffer: options
                .storage_buffer_limit
                .unwrap_or(u64::MAX)
                .min(ctx.info.max_storage_buffer_range),
            image_dimension: options
                .image_dimension_limit
                .unwrap_or(u32::MAX)
                .min(ctx.info.max_image_dimension_2d),
        };
        Ok(GpuEngine {
            kernels: Vec::new(),
            timestamps: Timestamps::new(&ctx)?,
            scene: None,
            output: None,
            limits,
            workgroup,
            float64: ctx.info.shader_float64 && !options.no_float64,
            ctx,
        })
    }

    /// The kernel variant for a scene with or without textures on this device.
    fn variant(&self, textured: bool) -> shader::Variant {
        shader::Variant {
            textured,
            float64: self.float64,
            robust_images: self.ctx.info.robust_image_access,
        }
    }

    fn kernel(&mut self, textured: bool, entry: shader::Entry) -> Result<&mut Kernel> {
        let i = self.kernel_index(textured, entry)?;
        Ok(&mut self.kernels[i].1)
    }

    /// Where the kernel variant for `textured` and `entry` is in `kernels`, made if need be.
    fn kernel_index(&mut self, textured: bool, entry: shader::Entry) -> Result<usize> {
        let key = (textured, entry);
        Ok(match self.kernels.iter().position(|(k, _)| *k == key) {
            Some(i) => i,
            None => {
                let v = self.variant(textured);
                let k = Kernel::new(&self.ctx, v, entry, self.workgroup)?;
                self.kernels.push((key, k));
                self.kernels.len() - 1
            }
        })
    }

    /// The uploaded scene's kernel variant and the specialization `accel` needs for it.
    fn scene_spec(&self, accel: Accel) -> Result<(bool, shader::Specialization)> {
        let flags = self.uploaded()?.flags;
        Ok((flags.textured, flags.spec(accel)))
    }

    /// The kernel of `entry` for the uploaded scene, its pipeline for `accel` compiled if need
    /// be, with its descriptors written for the scene and `buffers`.
    fn bind(
        &mut self,
        entry: shader::Entry,
        accel: Accel,
        buffers: &[(&str, &Buffer)],
    ) -> Result<Bound> {
        let (textured, spec) = self.scene_spec(accel)?;
        let scene = self.scene.take().expect("checked by scene_spec");
        let bound = (|| {
            let k = self.kernel(textured, entry)?;
            let pipeline = k.pipeline(spec)?;
            k.write_descriptors(&scene.images, buffers);
            Ok(Bound {
                pipeline,
                layout: k.pipeline_layout,
                set: k.set,
            })
        })();
        self.scene = Some(scene);
        bound
    }

    /// Compiles the image pipeline for the uploaded scene and `accel` now, so that the first
    /// render does not include it; returns the seconds it took (0 if it was compiled already).
    pub fn prepare(&mut self, accel: Accel) -> Result<f64> {
        let (textured, spec) = self.scene_spec(accel)?;
        self.kernel(textured, shader::Entry::Image)?
            .compile_timed(spec)
    }

    fn uploaded(&self) -> Result<&SceneImages> {
        self.scene
            .as_ref()
            .ok_or_else(|| Error::Invalid("no scene uploaded to the Vulkan engine".into()))
    }

    pub fn device_info(&self) -> &DeviceInfo {
        &self.ctx.info
    }

    /// Messages from the validation layer so far.
    pub fn validation_messages(&self) -> Vec<String> {
        self.ctx.validation_messages()
    }

    pub fn validation_enabled(&self) -> bool {
        self.ctx.validation_enabled()
    }

    /// The storage-buffer size limit in force (the device's, or a lower forced one).
    pub fn storage_buffer_limit(&self) -> u64 {
        self.limits.storage_buffer
    }

    /// Uploads the packed scene (triangles in BVH leaf order, shading, nodes, materials,
    /// lights, texture data) after checking its indices and every size against the device
    /// limits. On failure the previous scene is gone and nothing of the new one is kept.
    pub fn set_scene(&mut self, geom: &PackedScene) -> Result<UploadStats> {
        let flags = SceneFlags::of(geom);
        self.kernel(flags.textured, shader::Entry::Image)?;
        self.scene = None;
        let (scene, stats) = SceneImages::upload(&self.ctx, geom, self.limits)?;
        self.scene = Some(scene);
        Ok(stats)
    }

    /// [`GpuEngine::set_scene`] and [`GpuEngine::prepare`] for `accel` at once: the image
    /// pipeline compiles on a thread of its own while the scene uploads. Both are mostly one
    /// thread's work (the driver's shader compiler, the copies into device memory), so on a
    /// machine with a core to spare the first image comes one of them sooner. Returns the
    /// upload's figures and the compile's seconds (0 if it was compiled already), each timed on
    /// its own thread.
    pub fn set_scene_prepared(
        &mut self,
        geom: &PackedScene,
        accel: Accel,
    ) -> Result<(UploadStats, f64)> {
        let flags = SceneFlags::of(geom);
        let i = self.kernel_index(flags.textured, shader::Entry::Image)?;
        self.scene = None;
        let GpuEngine {
            kernels,
            ctx,
            limits,
            ..
        } = self;
        let kernel = &mut kernels[i].1;
        let spec = flags.spec(accel);
        let (uploaded, compiled) = std::thread::scope(|s| {
            let compile = s.spawn(move || kernel.compile_timed(spec));
            let uploaded = SceneImages::upload(ctx, geom, *limits);
            let compiled = compile
                .join()
                .unwrap_or_else(|p| std::panic::resume_unwind(p));
            (uploaded, compiled)
        });
        let (scene, stats) = uploaded?;
        self.scene = Some(scene);
        Ok((stats, compiled?))
    }

    /// Closest hits of arbitrary rays (origin, direction; the direction need not be unit):
    /// `Some((scene triangle, t))` or `None` per ray, in the units of each direction's length.
    pub fn trace_rays(
        &mut self,
        rays: &[crate::camera::Ray],
        accel: Accel,
    ) -> Result<Vec<Option<(u32, f32)>>> {
        let tri_count = self.uploaded()?.tri_count;
        if rays.is_empty() {
            return Ok(vec![]);
        }
        let data: Vec<GpuRay> = rays
            .iter()
            .map(|r| GpuRay {
                origin: r.origin.into(),
                _pad0: 0,
                dir: r.dir.into(),
                _pad1: 0,
            })
            .collect();
        let bytes: &[u8] = bytemuck::cast_slice(&data);
        self.limits
            .check_buffer(&self.ctx.info.name, "rays", bytes.len() as u64)?;
        let usage = ash::vk::BufferUsageFlags::STORAGE_BUFFER;
        let input = Buffer::new_gpu_only(&self.ctx, bytes.len() as u64, usage)?;
        let output = Buffer::new_readback(&self.ctx, rays.len() as u64 * 8, usage)?;
        input.upload(&self.ctx, bytes)?;
        let bound = self.bind(
            shader::Entry::Rays,
            accel,
            &[("rays", &input), ("ray_hits", &output)],
        )?;
        // Rays per submission: bounded by the work budget and the workgroup-count limit.
        let per_ray = match accel {
            Accel::Array => tri_count as u64,
            Accel::Bvh => 64,
        };
        let max_groups = self.ctx.info.max_compute_work_group_count[0] as u64;
        let (pw, ph) = shader::PACKET_SHAPE;
        let packet_rays = (pw * ph) as u64;
        let chunk = (ARRAY_TESTS_PER_SUBMISSION / per_ray.max(1))
            .clamp(64 * packet_rays, max_groups * 64 * packet_rays);
        let mut first = 0u64;
        while first < rays.len() as u64 {
            let n = chunk.min(rays.len() as u64 - first);
            let p = Params {
                tri_count,
                tile_x: first as u32,
                tile_w: n as u32,
                ..Params::zeroed()
            };
            // 64 invocations a workgroup, a packet of rays each (rays.wgsl).
            let groups = (n.div_ceil(64 * packet_rays) as u32, 1);
            dispatch(&self.ctx, self.timestamps.as_ref(), bound, &p, groups)?;
            first += n;
        }
        let hits = output.with_mapped(&self.ctx, rays.len(), |hits: &[[u32; 2]]| hits.to_vec())?;
        if let Some(i) = hits.iter().position(|h| h[0] == shader::cut_short()) {
            return Err(self.cut_short_error(&format!("ray {i}")));
        }
        Ok(hits
            .iter()
            .map(|&[prim, t]| (prim != u32::MAX).then(|| (prim, f32::from_bits(t))))
            .collect())
    }

    /// The error for a result the kernel reported as `CUT_SHORT` (shaders/common.wgsl).
    fn cut_short_error(&self, what: &str) -> Error {
        Error::Gpu(format!(
            "{}: a loop of the kernel ended early at {what} (llvmpipe stops all loops of an invocation after 65 535 iterations together), so the result would be wrong; fewer cut-out surfaces along a ray (or fewer lights), or the CPU engine, avoid it",
            self.ctx.info.name
        ))
    }

    /// Replaces the uploaded scene's lights and background (the geometry stays on the device):
    /// a headlight that follows a moving camera, for example.
    pub fn relight(
        &mut self,
        lights: &[crate::scene::Light],
        background: glam::Vec3,
    ) -> Result<()> {
        let packed: Vec<_> = lights.iter().map(crate::lights::pack_light).collect();
        let scene = self
            .scene
            .as_mut()
            .ok_or_else(|| Error::Invalid("no scene uploaded".into()))?;
        scene.background = background;
        scene.set_lights(&self.ctx, &packed)
    }

    /// Renders the uploaded scene.
    pub fn render(&mut self, settings: &RenderSettings, camera: &Camera) -> Result<GpuRender> {
        self.render_cancellable(settings, camera, &std::sync::atomic::AtomicBool::new(false))
    }

    /// As [`GpuEngine::render`], stopping with [`Error::Cancelled`] at the next submission
    /// once `cancel` is set.
    pub fn render_cancellable(
        &mut self,
        settings: &RenderSettings,
        camera: &Camera,
        cancel: &std::sync::atomic::AtomicBool,
    ) -> Result<GpuRender> {
        settings.validate()?;
        camera.validate().map_err(Error::Invalid)?;
        let (tri_count, light_count, background) = {
            let s = self.uploaded()?;
            (s.tri_count, s.light_count, s.background)
        };
        let (pw, ph) = shader::PACKET_SHAPE;
        // See packet_hits_array in shaders/packet.wgsl: the array loop tests 8 triangles per
        // iteration.
        if settings.accel == Accel::Array
            && self.ctx.info.is_llvmpipe()
            && tri_count as u64 > 8 * LLVMPIPE_LOOP_LIMIT
        {
            return Err(Error::Gpu(format!(
                "{}: the array loop over {tri_count} triangles exceeds llvmpipe's loop limit ({} triangles); use --accel bvh",
                self.ctx.info.name,
                8 * LLVMPIPE_LOOP_LIMIT
            )));
        }
        let (w, h) = (settings.width, settings.height);
        let region = settings.region();
        let pixels = region.pixel_count();
        let name = &self.ctx.info.name;
        self.limits
            .check_buffer(name, "radiance", pixels * Outputs::RADIANCE_BYTES)?;
        let output = Outputs::ensure(&self.ctx, self.output.take(), pixels)?;
        let bound = self.bind(
            shader::Entry::Image,
            settings.accel,
            &[("radiance", &output.radiance), ("hit_ids", &output.hit_ids)],
        );
        let output = self.output.insert(output);
        let bound = bound?;
        let f = camera.frame(w, h);
        let base = Params {
            eye: f.eye.into(),
            width: w,
            forward: f.forward.into(),
            height: h,
            right: f.right.into(),
            tan_half: f.tan_half,
            true_up: f.true_up.into(),
            aspect: f.aspect,
            background: background.into(),
            tri_count,
            light_count,
            spp_side: settings.spp_side(),
            row_step: 1,
            out_x: region.x0,
            out_y: region.y0,
            out_w: region.width(),
            ortho_half_height: f.ortho_half_height,
            ..Params::zeroed()
        };
        // One submission per tile and sample: each invocation traces one sample of a packet.
        // llvmpipe counts the iterations of all loops of an invocation against one budget, so
        // k² samples in one invocation ran it out (Crytek Sponza at 64 spp, textured) where
        // one sample stays far below it.
        let tile_pixels = match settings.accel {
            Accel::Array => (ARRAY_TESTS_PER_SUBMISSION / (tri_count as u64).max(1)).max(64),
            Accel::Bvh => BVH_PIXELS_PER_SUBMISSION,
        };
        // One workgroup covers block_w × block_h pixels: workgroup² invocations, each drawing a
        // packet of pixels (shaders/packet.wgsl).
        let (block_w, block_h) = (self.workgroup * pw, self.workgroup * ph);
        let (side_w, side_h) = tile_size(tile_pixels, (block_w, block_h));
        let mut gpu_ns = 0f64;
        let mut submissions = 0;
        for ty in (region.y0..region.y1).step_by(side_h as usize) {
            for tx in (region.x0..region.x1).step_by(side_w as usize) {
                let p = Params {
                    tile_x: tx,
                    tile_y: ty,
                    tile_w: side_w.min(region.x1 - tx),
                    tile_h: side_h.min(region.y1 - ty),
                    ..base
                };
                let groups = (p.tile_w.div_ceil(block_w), p.tile_h.div_ceil(block_h));
                for sample in 0..settings.spp {
                    let p = Params {
                        row_step: dispatch::row_step(groups.1),
                        sample,
                        ..p
                    };
                    if cancel.load(std::sync::atomic::Ordering::Relaxed) {
                        return Err(Error::Cancelled);
                    }
                    gpu_ns += dispatch(&self.ctx, self.timestamps.as_ref(), bound, &p, groups)?;
                    submissions += 1;
                }
            }
        }
        let ids = output.hit_ids(&self.ctx, pixels as usize)?;
        if let Some(i) = ids.iter().position(|&id| id == shader::cut_short()) {
            let (x, y) = (
                region.x0 + i as u32 % region.width(),
                region.y0 + i as u32 / region.width(),
            );
            return Err(self.cut_short_error(&format!("pixel ({x}, {y})")));
        }
        let image = RadianceImage {
            width: region.width(),
            height: region.height(),
            pixels: output.radiance(&self.ctx, pixels as usize)?,
        };
        Ok(GpuRender {
            image,
            hit_ids: ids,
            gpu_seconds: self.timestamps.as_ref().map(|_| gpu_ns * 1e-9),
            submissions,
        })
    }
}

impl Drop for GpuEngine {
    fn drop(&mut self) {
        // Nothing is in flight (every submission is waited for); the wait makes it certain
        // before the fields, each freeing its own objects, drop (`ctx` last, by declaration).
        // SAFETY: a valid device.
        unsafe {
            let _ = self.ctx.device.device_wait_idle();
        }
    }
}
