//! One variant of the kernel (untextured or textured, one entry point): its bindings as
//! reflected from its WGSL, its descriptor set, and its pipelines (array or BVH, with or
//! without the alpha test). A pipeline is compiled when first used (llvmpipe takes a few tenths
//! of a second for one), so a BVH render never waits for the array one. Frees itself on drop.

use std::collections::BTreeMap;
use std::sync::Arc;

use ash::vk;

use super::buffer::Buffer;
use super::context::{vk_err, Context, Device};
use super::rows::RowImage;
use super::shader;
use crate::error::Result;
use crate::layout::Params;

pub(crate) struct Kernel {
    variant: shader::Variant,
    entry: shader::Entry,
    workgroup: u32,
    pub bindings: BTreeMap<String, shader::BindingInfo>,
    set_layout: vk::DescriptorSetLayout,
    pub pipeline_layout: vk::PipelineLayout,
    /// The pipelines [`Kernel::pipeline`] has created so far.
    pipelines: Vec<(shader::Specialization, vk::Pipeline)>,
    descriptor_pool: vk::DescriptorPool,
    pub set: vk::DescriptorSet,
    device: Arc<Device>,
}

fn descriptor_type(b: &shader::BindingInfo) -> vk::DescriptorType {
    if b.image {
        vk::DescriptorType::STORAGE_IMAGE
    } else {
        vk::DescriptorType::STORAGE_BUFFER
    }
}

impl Kernel {
    pub fn new(
        ctx: &Context,
        variant: shader::Variant,
        entry: shader::Entry,
        workgroup: u32,
    ) -> Result<Kernel> {
        let spec = shader::Specialization {
            use_bvh: true,
            cutouts: true,
            emission: true,
            mipmaps: true,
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
            device: ctx.device.clone(),
        };
        // On failure `k`'s drop releases what was created (null handles are no-ops).
        k.create()?;
        Ok(k)
    }

    fn create(&mut self) -> Result<()> {
        let d = &self.device;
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
        // SAFETY: valid device and create infos; each handle is stored in `self` as soon as it
        // exists, for `Drop`.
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

    pub fn find_pipeline(&self, spec: shader::Specialization) -> Option<vk::Pipeline> {
        self.pipelines
            .iter()
            .find(|(s, _)| *s == spec)
            .map(|(_, p)| *p)
    }

    /// Compiles the pipeline of `spec` unless it exists: the seconds it took, or 0.
    pub fn compile_timed(&mut self, spec: shader::Specialization) -> Result<f64> {
        if self.find_pipeline(spec).is_some() {
            return Ok(0.0);
        }
        let start = std::time::Instant::now();
        self.pipeline(spec)?;
        Ok(start.elapsed().as_secs_f64())
    }

    /// The pipeline of `spec`, compiled now if this is its first use.
    pub fn pipeline(&mut self, spec: shader::Specialization) -> Result<vk::Pipeline> {
        if let Some(p) = self.find_pipeline(spec) {
            return Ok(p);
        }
        let (spirv, bindings) = shader::compile(spec, self.variant, self.entry, self.workgroup)?;
        // Bindings a specialization leaves unused would be missing from its layout.
        assert_eq!(
            bindings, self.bindings,
            "every pipeline of a kernel binds alike"
        );
        let d = &self.device;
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

    /// Points every binding at the scene's row image or the buffer of `buffers` of that name.
    pub fn write_descriptors(&self, images: &[(&str, RowImage)], buffers: &[(&str, &Buffer)]) {
        let buffers: Vec<(&str, &Buffer)> = buffers
            .iter()
            .copied()
            .filter(|(n, _)| self.bindings.contains_key(*n))
            .collect();
        let buffer_infos: Vec<[vk::DescriptorBufferInfo; 1]> = buffers
            .iter()
            .map(|(_, b)| {
                [vk::DescriptorBufferInfo::default()
                    .buffer(b.buffer)
                    .offset(0)
                    .range(b.size)]
            })
            .collect();
        let image_infos: Vec<(&str, [vk::DescriptorImageInfo; 1])> = images
            .iter()
            .filter(|(n, _)| self.bindings.contains_key(*n))
            .map(|(n, img)| {
                let info = vk::DescriptorImageInfo::default()
                    .image_view(img.view)
                    .image_layout(vk::ImageLayout::GENERAL);
                (*n, [info])
            })
            .collect();
        let write = |name: &str, ty| {
            vk::WriteDescriptorSet::default()
                .dst_set(self.set)
                .dst_binding(self.bindings[name].binding)
                .descriptor_type(ty)
        };
        let writes: Vec<vk::WriteDescriptorSet> = buffers
            .iter()
            .zip(&buffer_infos)
            .map(|((name, _), info)| {
                write(name, vk::DescriptorType::STORAGE_BUFFER).buffer_info(info)
            })
            .chain(image_infos.iter().map(|(name, info)| {
                write(name, vk::DescriptorType::STORAGE_IMAGE).image_info(info)
            }))
            .collect();
        assert_eq!(
            writes.len(),
            self.bindings.len(),
            "every kernel binding is written"
        );
        // SAFETY: the set is not in use (every submission is waited for) and every write names
        // a live buffer or image view of this device.
        unsafe { self.device.update_descriptor_sets(&writes, &[]) };
    }
}

impl Drop for Kernel {
    fn drop(&mut self) {
        // SAFETY: created on `self.device` and not in use (every submission is waited for);
        // null handles of a failed creation are no-ops.
        unsafe {
            self.device
                .destroy_descriptor_pool(self.descriptor_pool, None);
            for (_, p) in self.pipelines.iter().rev() {
                self.device.destroy_pipeline(*p, None);
            }
            self.device
                .destroy_pipeline_layout(self.pipeline_layout, None);
            self.device
                .destroy_descriptor_set_layout(self.set_layout, None);
        }
    }
}
