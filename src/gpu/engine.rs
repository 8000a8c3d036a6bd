//! The compute engine: uploads a [`SceneGeometry`] and renders it with the WGSL kernel.

use std::collections::BTreeMap;
use std::time::Instant;

use ash::vk;
use bytemuck::{Pod, Zeroable};
use glam::Vec3;

use super::buffer::Buffer;
use super::context::{vk_err, Context, DeviceInfo, DeviceSelector};
use super::rows::{self, RowImage};
use super::shader;
use crate::accel::SceneGeometry;
use crate::camera::Camera;
use crate::error::{Error, Result};
use crate::image::RadianceImage;
use crate::settings::{Accel, RenderSettings};

/// Default workgroup edge of the image kernel (`WORKGROUP_SIDE` in `shaders/raycast.wgsl`);
/// 8×8 measured best on lavapipe (docs/design.md). `EYERAYS_GPU_WORKGROUP` or
/// [`GpuOptions::workgroup`] choose another.
pub const WORKGROUP: u32 = 8;

/// Ray–triangle tests one array-loop submission may do; larger images are tiled so that no
/// submission runs long enough to trip a desktop GPU's watchdog.
pub const ARRAY_TESTS_PER_SUBMISSION: u64 = 1 << 28;

/// Pixels per BVH submission.
pub const BVH_PIXELS_PER_SUBMISSION: u64 = 1 << 20;

/// The kernel's push constants (112 bytes); twin of `Params` in `shaders/common.wgsl`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
pub struct Params {
    pub eye: [f32; 3],
    pub width: u32,
    pub forward: [f32; 3],
    pub height: u32,
    pub right: [f32; 3],
    pub tan_half: f32,
    pub true_up: [f32; 3],
    pub aspect: f32,
    pub background: [f32; 3],
    pub tri_count: u32,
    pub tile_x: u32,
    pub tile_y: u32,
    pub tile_w: u32,
    pub tile_h: u32,
    pub light_count: u32,
    /// k for k² stratified samples per pixel.
    pub spp_side: u32,
    /// The image kernel draws workgroup row `(r · row_step) mod rows` as dispatch row r
    /// ([`row_step`]).
    pub row_step: u32,
    /// The stratum this dispatch traces, 0..k² (row-major); the image kernel traces one
    /// sample per dispatch and accumulates the samples in the radiance buffer.
    pub sample: u32,
}
const _: () = assert!(std::mem::size_of::<Params>() == 112);

/// How to open the engine.
#[derive(Clone, Debug, Default)]
pub struct GpuOptions {
    /// Which device (default: discrete GPUs first).
    pub device: Option<DeviceSelector>,
    /// Enable VK_LAYER_KHRONOS_validation (also `EYERAYS_VALIDATION=1`).
    pub validation: bool,
    /// Treat the device's maxStorageBufferRange as at most this many bytes (tests use it to
    /// exercise the limit without a huge scene).
    pub storage_buffer_limit: Option<u64>,
    /// Treat the device's maxImageDimension2D as at most this (tests use it to exercise the
    /// limit on the BVH node and triangle images).
    pub image_dimension_limit: Option<u32>,
    /// Edge of the image kernel's square workgroups (default [`WORKGROUP`]).
    pub workgroup: Option<u32>,
}

/// Timings of one upload.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UploadStats {
    pub upload_seconds: f64,
    pub bytes: u64,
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

/// The uploaded scene: every read-only array is a row image (rows.rs).
struct SceneImages {
    images: Vec<(&'static str, RowImage)>,
    tri_count: u32,
    light_count: u32,
    background: Vec3,
    textured: bool,
    /// [`SceneGeometry::may_cut_out`]: which pipelines its renders use.
    cutouts: bool,
}

/// One variant of the kernel (untextured or textured): its bindings as reflected from its
/// WGSL, descriptor set and its pipelines (array or BVH, with or without the alpha test). A
/// pipeline is compiled when first used (llvmpipe takes up to a second for one), so a BVH render
/// never waits for the array one.
struct Kernel {
    variant: shader::Variant,
    entry: shader::Entry,
    workgroup: u32,
    bindings: BTreeMap<String, shader::BindingInfo>,
    set_layout: vk::DescriptorSetLayout,
    pipeline_layout: vk::PipelineLayout,
    /// The pipelines [`Kernel::pipeline`] has created so far.
    pipelines: Vec<(shader::Specialization, vk::Pipeline)>,
    descriptor_pool: vk::DescriptorPool,
    set: vk::DescriptorSet,
}

impl Kernel {
    fn new(
        ctx: &Context,
        variant: shader::Variant,
        entry: shader::Entry,
        workgroup: u32,
    ) -> Result<Kernel> {
        let spec = shader::Specialization {
            use_bvh: true,
            cutouts: true,
        };
        let (_, bindings) = shader::compile(spec, variant, entry, workgroup)?;
        let mut k = Kernel {
            variant,
            entry,
            workgroup,
            bindings,
            set_layout: vk::DescriptorSetLayout::null(),
            pipeline_layout: vk::PipelineLayout::null(),
            pipelines: Vec::new(),
            descriptor_pool: vk::DescriptorPool::null(),
            set: vk::DescriptorSet::null(),
        };
        // SAFETY: on failure `destroy` releases what was created (null handles are no-ops).
        match unsafe { k.create(ctx) } {
            Ok(()) => Ok(k),
            Err(e) => {
                unsafe { k.destroy(&ctx.device) };
                Err(e)
            }
        }
    }

    unsafe fn create(&mut self, ctx: &Context) -> Result<()> {
        let d = &ctx.device;
        let layout_bindings: Vec<vk::DescriptorSetLayoutBinding> = self
            .bindings
            .values()
            .map(|b| {
                vk::DescriptorSetLayoutBinding::default()
                    .binding(b.binding)
                    .descriptor_type(descriptor_type(b))
                    .descriptor_count(1)
                    .stage_flags(vk::ShaderStageFlags::COMPUTE)
            })
            .collect();
        unsafe {
            self.set_layout = d
                .create_descriptor_set_layout(
                    &vk::DescriptorSetLayoutCreateInfo::default().bindings(&layout_bindings),
                    None,
                )
                .map_err(vk_err("vkCreateDescriptorSetLayout"))?;
            let ranges = [vk::PushConstantRange::default()
                .stage_flags(vk::ShaderStageFlags::COMPUTE)
                .size(std::mem::size_of::<Params>() as u32)];
            let set_layouts = [self.set_layout];
            self.pipeline_layout = d
                .create_pipeline_layout(
                    &vk::PipelineLayoutCreateInfo::default()
                        .set_layouts(&set_layouts)
                        .push_constant_ranges(&ranges),
                    None,
                )
                .map_err(vk_err("vkCreatePipelineLayout"))?;
            let sizes: Vec<vk::DescriptorPoolSize> = [
                vk::DescriptorType::STORAGE_BUFFER,
                vk::DescriptorType::STORAGE_IMAGE,
            ]
            .into_iter()
            .map(|ty| {
                let n = self.bindings.values().filter(|b| descriptor_type(b) == ty);
                vk::DescriptorPoolSize::default()
                    .ty(ty)
                    .descriptor_count(n.count() as u32)
            })
            .filter(|s| s.descriptor_count > 0)
            .collect();
            self.descriptor_pool = d
                .create_descriptor_pool(
                    &vk::DescriptorPoolCreateInfo::default()
                        .max_sets(1)
                        .pool_sizes(&sizes),
                    None,
                )
                .map_err(vk_err("vkCreateDescriptorPool"))?;
            self.set = d
                .allocate_descriptor_sets(
                    &vk::DescriptorSetAllocateInfo::default()
                        .descriptor_pool(self.descriptor_pool)
                        .set_layouts(&set_layouts),
                )
                .map_err(vk_err("vkAllocateDescriptorSets"))?[0];
        }
        Ok(())
    }

    fn find_pipeline(&self, spec: shader::Specialization) -> Option<vk::Pipeline> {
        self.pipelines
            .iter()
            .find(|(s, _)| *s == spec)
            .map(|(_, p)| *p)
    }

    /// The pipeline of `spec`, compiled now if this is its first use.
    fn pipeline(&mut self, ctx: &Context, spec: shader::Specialization) -> Result<vk::Pipeline> {
        if let Some(p) = self.find_pipeline(spec) {
            return Ok(p);
        }
        let (spirv, bindings) = shader::compile(spec, self.variant, self.entry, self.workgroup)?;
        // Bindings a specialization leaves unused would be missing from its layout.
        assert_eq!(
            bindings, self.bindings,
            "every pipeline of a kernel binds alike"
        );
        let d = &ctx.device;
        let name = std::ffi::CString::new(self.entry.name()).expect("no NUL in entry names");
        // SAFETY: valid device and layout; the module is destroyed once the pipeline exists.
        unsafe {
            let sm = d
                .create_shader_module(&vk::ShaderModuleCreateInfo::default().code(&spirv), None)
                .map_err(vk_err("vkCreateShaderModule"))?;
            let stage = vk::PipelineShaderStageCreateInfo::default()
                .stage(vk::ShaderStageFlags::COMPUTE)
                .module(sm)
                .name(&name);
            let info = [vk::ComputePipelineCreateInfo::default()
                .stage(stage)
                .layout(self.pipeline_layout)];
            let p = d.create_compute_pipelines(vk::PipelineCache::null(), &info, None);
            d.destroy_shader_module(sm, None);
            let p = p.map_err(|(_, e)| vk_err("vkCreateComputePipelines")(e))?[0];
            self.pipelines.push((spec, p));
            Ok(p)
        }
    }

    /// # Safety
    /// The kernel must not be in use by the device.
    unsafe fn destroy(&self, d: &ash::Device) {
        unsafe {
            d.destroy_descriptor_pool(self.descriptor_pool, None);
            for (_, p) in self.pipelines.iter().rev() {
                d.destroy_pipeline(*p, None);
            }
            d.destroy_pipeline_layout(self.pipeline_layout, None);
            d.destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}

/// A step that visits `rows` workgroup rows in a well-spread order: coprime with `rows` (so
/// `r · step mod rows` is a permutation) and near `rows / φ`, so that any contiguous range of
/// dispatch rows samples the whole image evenly (the golden-ratio sequence). llvmpipe hands each
/// of its threads one contiguous range of workgroups; in image order the two halves of a frame
/// differ in cost by a third, in this order they do not. 1 where `r · step` could overflow.
pub fn row_step(rows: u32) -> u32 {
    if !(3..=65_535).contains(&rows) {
        return 1;
    }
    let gcd = |mut a: u32, mut b: u32| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    };
    let start = (rows as f64 / 1.618_033_988_75).round() as u32;
    (start..rows).find(|&s| gcd(s, rows) == 1).unwrap_or(1)
}

/// A row image's name, its records as words and the rows per record (the layouts are whole
/// 16-byte rows: src/accel/layout.rs).
fn row_array<'a, T: bytemuck::Pod>(
    name: &'static str,
    records: &'a [T],
) -> (&'static str, &'a [u32], u32) {
    let size = std::mem::size_of::<T>();
    assert!(size % 16 == 0, "records are whole 16-byte rows");
    (name, bytemuck::cast_slice(records), (size / 16) as u32)
}

fn descriptor_type(b: &shader::BindingInfo) -> vk::DescriptorType {
    if b.image {
        vk::DescriptorType::STORAGE_IMAGE
    } else {
        vk::DescriptorType::STORAGE_BUFFER
    }
}

/// # Safety
/// None of them may be in use by the device.
unsafe fn destroy_images(d: &ash::Device, images: &[(&str, RowImage)]) {
    unsafe {
        for (_, img) in images.iter().rev() {
            img.destroy(d);
        }
    }
}

/// The Vulkan engine: the device context and everything created on it.
pub struct GpuEngine {
    /// Kernels by (textured, entry point), created when first needed.
    kernels: Vec<((bool, shader::Entry), Kernel)>,
    query_pool: Option<vk::QueryPool>,
    scene: Option<SceneImages>,
    output: Option<(Buffer, Buffer, u64)>,
    storage_limit: u64,
    image_limit: u32,
    workgroup: u32,
    // Declared last: dropped after `Drop::drop` has destroyed everything above.
    ctx: Context,
}

impl GpuEngine {
    pub fn new(options: &GpuOptions) -> Result<GpuEngine> {
        let validation = options.validation
            || std::env::var("EYERAYS_VALIDATION")
                .map(|v| v == "1")
                .unwrap_or(false);
        let ctx = Context::new(options.device.as_ref(), validation)?;
        // A forced limit (tests) can only lower the device's.
        let storage_limit = options
            .storage_buffer_limit
            .unwrap_or(u64::MAX)
            .min(ctx.info.max_storage_buffer_range);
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
        let workgroup = match options.workgroup {
            Some(w) => w,
            None => match std::env::var("EYERAYS_GPU_WORKGROUP") {
                Ok(v) => v.parse().map_err(|_| {
                    Error::Gpu(format!("EYERAYS_GPU_WORKGROUP '{v}' is not a number"))
                })?,
                Err(_) => WORKGROUP,
            },
        };
        let limit = ctx.info.max_compute_work_group_invocations;
        if workgroup == 0 || workgroup * workgroup > limit {
            return Err(Error::Gpu(format!(
                "{}: a {workgroup}×{workgroup} workgroup exceeds maxComputeWorkGroupInvocations {limit}",
                ctx.info.name
            )));
        }
        let mut engine = GpuEngine {
            kernels: Vec::new(),
            query_pool: None,
            scene: None,
            output: None,
            storage_limit,
            image_limit: options
                .image_dimension_limit
                .unwrap_or(u32::MAX)
                .min(ctx.info.max_image_dimension_2d),
            workgroup,
            ctx,
        };
        if engine.ctx.timestamps {
            // SAFETY: valid device; destroyed in Drop.
            engine.query_pool = Some(
                unsafe {
                    engine.ctx.device.create_query_pool(
                        &vk::QueryPoolCreateInfo::default()
                            .query_type(vk::QueryType::TIMESTAMP)
                            .query_count(2),
                        None,
                    )
                }
                .map_err(vk_err("vkCreateQueryPool"))?,
            );
        }
        Ok(engine)
    }

    fn kernel(&mut self, textured: bool, entry: shader::Entry) -> Result<&Kernel> {
        let key = (textured, entry);
        if !self.kernels.iter().any(|(k, _)| *k == key) {
            let v = shader::Variant {
                textured,
                float64: self.ctx.info.shader_float64,
                robust_images: self.ctx.info.robust_image_access,
            };
            let k = Kernel::new(&self.ctx, v, entry, self.workgroup)?;
            self.kernels.push((key, k));
        }
        Ok(self.find_kernel(textured, entry))
    }

    /// The uploaded scene's kernel variant and the specialization `accel` needs for it.
    fn scene_spec(&self, accel: Accel) -> Result<(bool, shader::Specialization)> {
        let s = self.uploaded()?;
        let spec = shader::Specialization {
            use_bvh: accel == Accel::Bvh,
            cutouts: s.cutouts,
        };
        Ok((s.textured, spec))
    }

    /// The pipeline of `entry` for the uploaded scene and `accel`, compiled on first use.
    fn pipeline(&mut self, entry: shader::Entry, accel: Accel) -> Result<vk::Pipeline> {
        let (textured, spec) = self.scene_spec(accel)?;
        self.kernel(textured, entry)?;
        let (_, k) = self
            .kernels
            .iter_mut()
            .find(|(k, _)| *k == (textured, entry))
            .expect("kernel created above");
        k.pipeline(&self.ctx, spec)
    }

    /// Compiles the image pipeline for the uploaded scene and `accel` now, so that the first
    /// render does not include it; returns the seconds it took (0 if it was compiled already).
    pub fn prepare(&mut self, accel: Accel) -> Result<f64> {
        let (textured, spec) = self.scene_spec(accel)?;
        if self
            .kernel(textured, shader::Entry::Image)?
            .find_pipeline(spec)
            .is_some()
        {
            return Ok(0.0);
        }
        let start = Instant::now();
        self.pipeline(shader::Entry::Image, accel)?;
        Ok(start.elapsed().as_secs_f64())
    }

    fn uploaded(&self) -> Result<&SceneImages> {
        self.scene
            .as_ref()
            .ok_or_else(|| Error::Invalid("no scene uploaded to the Vulkan engine".into()))
    }

    fn find_kernel(&self, textured: bool, entry: shader::Entry) -> &Kernel {
        self.kernels
            .iter()
            .find(|(k, _)| *k == (textured, entry))
            .map(|(_, k)| k)
            .expect("kernel created before use")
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
        self.storage_limit
    }

    fn check_size(&self, what: &str, bytes: u64) -> Result<()> {
        if bytes > self.storage_limit {
            return Err(Error::Gpu(format!(
                "{}: the scene's {what} buffer needs {bytes} bytes ({:.1} MiB) but maxStorageBufferRange is {} bytes ({:.1} MiB); render this scene with --engine cpu",
                self.ctx.info.name,
                bytes as f64 / (1 << 20) as f64,
                self.storage_limit,
                self.storage_limit as f64 / (1 << 20) as f64
            )));
        }
        Ok(())
    }

    /// Uploads the prepared scene (triangles in BVH leaf order, shading, nodes, materials,
    /// lights) after checking its indices and every byte length against the device limits.
    pub fn set_scene(&mut self, geom: &SceneGeometry) -> Result<UploadStats> {
        geom.validate()
            .map_err(|e| Error::Gpu(format!("scene data failed validation: {e}")))?;
        // Hit ids at and above CUT_SHORT are reserved (shaders/common.wgsl).
        if geom.triangles.len() as u64 >= shader::cut_short() as u64 {
            return Err(Error::Gpu(format!(
                "{} triangles: the Vulkan engine takes at most {}",
                geom.triangles.len(),
                shader::cut_short() - 1
            )));
        }
        let start = Instant::now();
        let textured = geom.textured();
        self.kernel(textured, shader::Entry::Image)?;
        let mut rows = vec![
            row_array("node_rows", &geom.nodes),
            row_array("triangle_rows", &geom.triangles),
            row_array("shading_rows", &geom.shading),
            row_array("material_rows", &geom.materials),
            row_array("light_rows", &geom.lights),
        ];
        if textured {
            rows.extend([
                row_array("uv_rows", &geom.uvs),
                row_array("image_rows", &geom.images),
                // Four packed texels or table entries to a 16-byte row.
                ("texel_rows", bytemuck::cast_slice(&geom.texels), 1),
                ("srgb_rows", bytemuck::cast_slice(&geom.srgb_lut), 1),
            ]);
        }
        let width = shader::row_image_width();
        for (name, words, k) in &rows {
            let height = rows::image_height(rows::records(words.len(), *k), *k, width);
            rows::check_dimensions(&self.ctx.info.name, name, width, height, self.image_limit)?;
        }
        self.drop_scene();
        let mut images: Vec<(&'static str, RowImage)> = Vec::new();
        let mut total = 0;
        for (name, words, k) in rows {
            match RowImage::new(&self.ctx, words, k, width) {
                Ok(img) => images.push((name, img)),
                Err(e) => {
                    unsafe { destroy_images(&self.ctx.device, &images) };
                    return Err(e);
                }
            }
            total += std::mem::size_of_val(words) as u64;
        }
        self.scene = Some(SceneImages {
            images,
            tri_count: geom.triangles.len() as u32,
            light_count: geom.lights.len() as u32,
            background: geom.background,
            textured,
            cutouts: geom.may_cut_out(),
        });
        Ok(UploadStats {
            upload_seconds: start.elapsed().as_secs_f64(),
            bytes: total,
        })
    }

    fn drop_scene(&mut self) {
        if let Some(s) = self.scene.take() {
            unsafe {
                let _ = self.ctx.device.device_wait_idle();
                destroy_images(&self.ctx.device, &s.images);
            }
        }
    }

    fn ensure_output(&mut self, pixels: u64) -> Result<()> {
        self.check_size("radiance", pixels * 16)?;
        if matches!(&self.output, Some((_, _, cap)) if *cap >= pixels) {
            return Ok(());
        }
        if let Some((r, h, _)) = self.output.take() {
            unsafe {
                let _ = self.ctx.device.device_wait_idle();
                r.destroy(&self.ctx.device);
                h.destroy(&self.ctx.device);
            }
        }
        let r = Buffer::new(
            &self.ctx,
            pixels * 16,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            true,
        )?;
        let h = match Buffer::new(
            &self.ctx,
            pixels * 4,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            true,
        ) {
            Ok(h) => h,
            Err(e) => {
                unsafe { r.destroy(&self.ctx.device) };
                return Err(e);
            }
        };
        self.output = Some((r, h, pixels));
        Ok(())
    }

    /// Points every binding of `kernel` at the scene's row image or the buffer of `extra` of
    /// that name.
    fn write_descriptors(&self, kernel: &Kernel, extra: &[(&str, &Buffer)]) {
        let scene = self.scene.as_ref().expect("scene set");
        let all: Vec<(&str, &Buffer)> = extra
            .iter()
            .copied()
            .filter(|(n, _)| kernel.bindings.contains_key(*n))
            .collect();
        let infos: Vec<[vk::DescriptorBufferInfo; 1]> = all
            .iter()
            .map(|(_, b)| {
                [vk::DescriptorBufferInfo::default()
                    .buffer(b.buffer)
                    .offset(0)
                    .range(b.size)]
            })
            .collect();
        let images: Vec<(&str, [vk::DescriptorImageInfo; 1])> = scene
            .images
            .iter()
            .filter(|(n, _)| kernel.bindings.contains_key(*n))
            .map(|(n, img)| {
                let info = vk::DescriptorImageInfo::default()
                    .image_view(img.view)
                    .image_layout(vk::ImageLayout::GENERAL);
                (*n, [info])
            })
            .collect();
        let writes: Vec<vk::WriteDescriptorSet> = all
            .iter()
            .zip(&infos)
            .map(|((name, _), info)| {
                vk::WriteDescriptorSet::default()
                    .dst_set(kernel.set)
                    .dst_binding(kernel.bindings[*name].binding)
                    .descriptor_type(vk::DescriptorType::STORAGE_BUFFER)
                    .buffer_info(info)
            })
            .chain(images.iter().map(|(name, info)| {
                vk::WriteDescriptorSet::default()
                    .dst_set(kernel.set)
                    .dst_binding(kernel.bindings[*name].binding)
                    .descriptor_type(vk::DescriptorType::STORAGE_IMAGE)
                    .image_info(info)
            }))
            .collect();
        assert_eq!(
            writes.len(),
            kernel.bindings.len(),
            "every kernel binding is written"
        );
        // SAFETY: the set is not in use (every submission is waited for).
        unsafe { self.ctx.device.update_descriptor_sets(&writes, &[]) };
    }

    /// One submission: bind, push `params`, dispatch `groups`, make the writes visible to the
    /// host, wait. Returns the GPU time in ns from timestamps (0 without timestamps).
    fn dispatch(
        &self,
        pipeline: vk::Pipeline,
        layout: vk::PipelineLayout,
        set: vk::DescriptorSet,
        params: &Params,
        groups: (u32, u32),
    ) -> Result<f64> {
        let qp = self.query_pool;
        self.ctx.submit_and_wait(|d, cmd| unsafe {
            if let Some(q) = qp {
                d.cmd_reset_query_pool(cmd, q, 0, 2);
                d.cmd_write_timestamp(cmd, vk::PipelineStageFlags::TOP_OF_PIPE, q, 0);
            }
            // The samples of a pixel accumulate across submissions: make earlier shader writes
            // visible to this dispatch.
            memory_barrier(
                d,
                cmd,
                vk::PipelineStageFlags::COMPUTE_SHADER,
                vk::AccessFlags::SHADER_READ | vk::AccessFlags::SHADER_WRITE,
            );
            d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, pipeline);
            d.cmd_bind_descriptor_sets(cmd, vk::PipelineBindPoint::COMPUTE, layout, 0, &[set], &[]);
            d.cmd_push_constants(
                cmd,
                layout,
                vk::ShaderStageFlags::COMPUTE,
                0,
                bytemuck::bytes_of(params),
            );
            d.cmd_dispatch(cmd, groups.0, groups.1, 1);
            if let Some(q) = qp {
                d.cmd_write_timestamp(cmd, vk::PipelineStageFlags::BOTTOM_OF_PIPE, q, 1);
            }
            memory_barrier(
                d,
                cmd,
                vk::PipelineStageFlags::HOST,
                vk::AccessFlags::HOST_READ,
            );
        })?;
        let Some(q) = self.query_pool else {
            return Ok(0.0);
        };
        let mut ts = [0u64; 2];
        // SAFETY: both queries were written by the submission just waited for.
        unsafe {
            self.ctx
                .device
                .get_query_pool_results(
                    q,
                    0,
                    &mut ts,
                    vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
                )
                .map_err(vk_err("vkGetQueryPoolResults"))?;
        }
        Ok(ts[1].wrapping_sub(ts[0]) as f64 * self.ctx.info.timestamp_period_ns as f64)
    }

    /// Closest hits of arbitrary rays (origin, direction; the direction need not be unit):
    /// `Some((scene triangle, t))` or `None` per ray, in the units of each direction's length.
    pub fn trace_rays(
        &mut self,
        rays: &[crate::camera::Ray],
        accel: Accel,
    ) -> Result<Vec<Option<(u32, f32)>>> {
        let (tri_count, textured) = {
            let s = self.uploaded()?;
            (s.tri_count, s.textured)
        };
        if rays.is_empty() {
            return Ok(vec![]);
        }
        let data: Vec<crate::accel::layout::GpuRay> = rays
            .iter()
            .map(|r| crate::accel::layout::GpuRay {
                origin: r.origin.into(),
                _pad0: 0,
                dir: r.dir.into(),
                _pad1: 0,
            })
            .collect();
        let bytes: &[u8] = bytemuck::cast_slice(&data);
        self.check_size("rays", bytes.len() as u64)?;
        self.kernel(textured, shader::Entry::Rays)?;
        let input = Buffer::new(
            &self.ctx,
            bytes.len() as u64,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            false,
        )?;
        let output = match Buffer::new(
            &self.ctx,
            rays.len() as u64 * 8,
            vk::BufferUsageFlags::STORAGE_BUFFER,
            true,
        ) {
            Ok(b) => b,
            Err(e) => {
                unsafe { input.destroy(&self.ctx.device) };
                return Err(e);
            }
        };
        let result = (|| {
            input.upload(&self.ctx, bytes)?;
            let pipeline = self.pipeline(shader::Entry::Rays, accel)?;
            let kernel = self.find_kernel(textured, shader::Entry::Rays);
            self.write_descriptors(kernel, &[("rays", &input), ("ray_hits", &output)]);
            // Rays per submission: bounded by the work budget and the workgroup-count limit.
            let per_ray = match accel {
                Accel::Array => tri_count as u64,
                Accel::Bvh => 64,
            };
            let max_groups = self.ctx.info.max_compute_work_group_count[0] as u64;
            let chunk = (ARRAY_TESTS_PER_SUBMISSION / per_ray.max(1)).clamp(256, max_groups * 256);
            let mut first = 0u64;
            while first < rays.len() as u64 {
                let n = chunk.min(rays.len() as u64 - first);
                let p = Params {
                    tri_count,
                    tile_x: first as u32,
                    tile_w: n as u32,
                    ..Params::zeroed()
                };
                self.dispatch(
                    pipeline,
                    kernel.pipeline_layout,
                    kernel.set,
                    &p,
                    // 64 invocations a workgroup, a packet of four rays each (rays.wgsl).
                    (n.div_ceil(256) as u32, 1),
                )?;
                first += n;
            }
            output.with_mapped(&self.ctx, rays.len(), |hits: &[[u32; 2]]| hits.to_vec())
        })();
        unsafe {
            input.destroy(&self.ctx.device);
            output.destroy(&self.ctx.device);
        }
        let hits = result?;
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

    /// Renders the uploaded scene.
    pub fn render(&mut self, settings: &RenderSettings, camera: &Camera) -> Result<GpuRender> {
        settings.validate()?;
        camera.validate().map_err(Error::Invalid)?;
        let (tri_count, light_count, background, textured) = {
            let s = self.uploaded()?;
            (s.tri_count, s.light_count, s.background, s.textured)
        };
        // See packet_hits_array in shaders/packet.wgsl: llvmpipe stops any loop after
        // 65 535 iterations, and the array loop tests 8 triangles per iteration.
        if settings.accel == Accel::Array
            && self.ctx.info.name.contains("llvmpipe")
            && tri_count as u64 > 8 * 65_535
        {
            return Err(Error::Gpu(format!(
                "{}: the array loop over {tri_count} triangles exceeds llvmpipe's loop limit (524280 triangles); use --accel bvh",
                self.ctx.info.name
            )));
        }
        let (w, h) = (settings.width, settings.height);
        let pixels = w as u64 * h as u64;
        self.ensure_output(pixels)?;
        {
            let (r, h, _) = self.output.as_ref().expect("allocated");
            let kernel = self.find_kernel(textured, shader::Entry::Image);
            self.write_descriptors(kernel, &[("radiance", r), ("hit_ids", h)]);
        }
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
            tile_x: 0,
            tile_y: 0,
            tile_w: 0,
            tile_h: 0,
            light_count,
            spp_side: settings.spp_side(),
            row_step: 1,
            sample: 0,
        };
        // One submission per tile and sample: each invocation traces one sample of a packet.
        // llvmpipe counts the iterations of all loops of an invocation against one budget
        // (65 535, then it exits the loops silently), so k² samples in one invocation ran it
        // out (Crytek Sponza at 64 spp, textured) where one sample stays far below it.
        let tile_pixels = match settings.accel {
            Accel::Array => (ARRAY_TESTS_PER_SUBMISSION / (tri_count as u64).max(1)).max(64),
            Accel::Bvh => BVH_PIXELS_PER_SUBMISSION,
        };
        // One workgroup covers block_w × block_h pixels: workgroup² invocations, each drawing a
        // packet of pixels (shaders/packet.wgsl).
        let (pw, ph) = shader::packet_shape();
        let (block_w, block_h) = (self.workgroup * pw, self.workgroup * ph);
        let side = (tile_pixels as f64).sqrt() as u32;
        let side_w = (side / block_w * block_w).clamp(block_w, 4096 / block_w * block_w);
        let side_h = (side / block_h * block_h).clamp(block_h, 4096 / block_h * block_h);
        let pipeline = self.pipeline(shader::Entry::Image, settings.accel)?;
        let kernel = self.find_kernel(textured, shader::Entry::Image);
        let (pipeline_layout, set) = (kernel.pipeline_layout, kernel.set);
        let mut gpu_ns = 0f64;
        let mut submissions = 0;
        for ty in (0..h).step_by(side_h as usize) {
            for tx in (0..w).step_by(side_w as usize) {
                let p = Params {
                    tile_x: tx,
                    tile_y: ty,
                    tile_w: side_w.min(w - tx),
                    tile_h: side_h.min(h - ty),
                    ..base
                };
                let groups = (p.tile_w.div_ceil(block_w), p.tile_h.div_ceil(block_h));
                for sample in 0..settings.spp {
                    let p = Params {
                        row_step: row_step(groups.1),
                        sample,
                        ..p
                    };
                    gpu_ns += self.dispatch(pipeline, pipeline_layout, set, &p, groups)?;
                    submissions += 1;
                }
            }
        }
        let (rbuf, hbuf, _) = self.output.as_ref().expect("allocated");
        let ids: Vec<u32> = hbuf.with_mapped(&self.ctx, pixels as usize, |ids| ids.to_vec())?;
        if let Some(i) = ids.iter().position(|&id| id == shader::cut_short()) {
            let (x, y) = (i as u32 % w, i as u32 / w);
            return Err(self.cut_short_error(&format!("pixel ({x}, {y})")));
        }
        let pixels = rbuf.with_mapped(&self.ctx, pixels as usize, |rad: &[[f32; 4]]| {
            rad.iter().map(|p| Vec3::new(p[0], p[1], p[2])).collect()
        })?;
        let image = RadianceImage {
            width: w,
            height: h,
            pixels,
        };
        Ok(GpuRender {
            image,
            hit_ids: ids,
            gpu_seconds: self.query_pool.map(|_| gpu_ns * 1e-9),
            submissions,
        })
    }
}

/// Makes compute-shader writes recorded before it in `cmd` visible to `dst_access` at `dst_stage`.
///
/// # Safety
/// `cmd` must be a command buffer of `d` in the recording state.
unsafe fn memory_barrier(
    d: &ash::Device,
    cmd: vk::CommandBuffer,
    dst_stage: vk::PipelineStageFlags,
    dst_access: vk::AccessFlags,
) {
    let barrier = [vk::MemoryBarrier::default()
        .src_access_mask(vk::AccessFlags::SHADER_WRITE)
        .dst_access_mask(dst_access)];
    d.cmd_pipeline_barrier(
        cmd,
        vk::PipelineStageFlags::COMPUTE_SHADER,
        dst_stage,
        vk::DependencyFlags::empty(),
        &barrier,
        &[],
        &[],
    );
}

impl Drop for GpuEngine {
    fn drop(&mut self) {
        // SAFETY: wait idle, then destroy in reverse order of creation; `ctx` drops after this.
        unsafe {
            let d = &self.ctx.device;
            let _ = d.device_wait_idle();
            if let Some((r, h, _)) = self.output.take() {
                h.destroy(d);
                r.destroy(d);
            }
            if let Some(s) = self.scene.take() {
                destroy_images(d, &s.images);
            }
            if let Some(q) = self.query_pool.take() {
                d.destroy_query_pool(q, None);
            }
            for (_, k) in self.kernels.drain(..).rev() {
                k.destroy(d);
            }
        }
    }
}
