//! Read-only scene arrays stored as 2D `R32G32B32A32_UINT` storage images ("row images") and
//! read with `textureLoad` of a `texture_storage_2d<rgba32uint, read>`.
//!
//! Why: llvmpipe (lavapipe) loads from a storage buffer at a per-lane address one lane and one
//! 32-bit component at a time, with a branch for each, while an image load of a 128-bit format
//! is one vector load per lane and a transpose, branch-free. And a storage image rather than a
//! sampled one: llvmpipe compiles a storage-image load inline, while a sampled image's
//! `textureLoad` calls a separate texel-fetch function each time (a third of the kernel's time
//! on the Crytek Sponza went to those calls). The BVH nodes and triangles are read on every
//! step of the walk, and texels and the sRGB table at every alpha test, so they are uploaded
//! this way (texels and the table four 32-bit words to a texel). Each
//! 16-byte row of a record is one texel; an image row holds only whole records (`width / rows`
//! of them, the rest zero), so a record never straddles two image rows (the shader's
//! `row_texel` addresses them the same way).

use ash::vk;

use std::sync::Arc;

use super::buffer::Buffer;
use super::context::{vk_err, Context, Device};
use crate::error::{Error, Result};

/// A read-only storage image of 16-byte texels holding one array of the scene. Dropping it
/// destroys the view, the image and its memory (no submission is in flight by then).
pub(crate) struct RowImage {
    pub image: vk::Image,
    pub memory: vk::DeviceMemory,
    pub view: vk::ImageView,
    pub width: u32,
    pub height: u32,
    device: Arc<Device>,
}

/// Image rows needed for `records` records of `rows` texels in an image `width` texels wide
/// (at least one, so an empty array still binds a valid image).
pub fn image_height(records: u64, rows: u32, width: u32) -> u64 {
    assert!(rows > 0 && rows <= width);
    records.max(1).div_ceil((width / rows) as u64)
}

/// Records of `rows` texels that `words` 32-bit words fill (the last one perhaps in part).
pub fn records(words: usize, rows: u32) -> u64 {
    words.div_ceil(rows as usize * 4) as u64
}

/// Refuses an image over `max` texels on a side, naming the array, the size and the limit.
pub fn check_dimensions(device: &str, what: &str, width: u32, height: u64, max: u32) -> Result<()> {
    if width > max || height > max as u64 {
        return Err(Error::Gpu(format!(
            "{device}: the scene's {what} need a {width}×{height} image but maxImageDimension2D is {max}; render this scene with --engine cpu"
        )));
    }
    Ok(())
}

impl RowImage {
    /// An image `width` texels wide holding `words` as records of `rows` texels (16 bytes, four
    /// words, each): as many whole records per image row as fit (`width / rows`), the rest of
    /// each row zero, and so is the rest of a last record that `words` does not fill. The caller
    /// has checked the size with [`check_dimensions`] for [`records`] records.
    pub fn new(ctx: &Context, words: &[u32], rows: u32, width: u32) -> Result<RowImage> {
        let height = image_height(records(words.len(), rows), rows, width) as u32;
        let per_line = (width / rows) as usize;
        let mut out = RowImage {
            image: vk::Image::null(),
            memory: vk::DeviceMemory::null(),
            view: vk::ImageView::null(),
            width,
            height,
            device: ctx.device.clone(),
        };
        // Words per image row that records fill, and bytes per image row.
        let line = per_line * rows as usize * 4;
        let row_bytes = width as usize * 16;
        // Written straight into the staging memory, each image row its records then zeros.
        let staging = Buffer::new_staging_filled(ctx, row_bytes * height as usize, |dst| {
            let mut src = words.chunks(line);
            for dst in dst.chunks_mut(row_bytes) {
                let n = match src.next() {
                    Some(s) => {
                        let bytes: &[u8] = bytemuck::cast_slice(s);
                        dst[..bytes.len()].copy_from_slice(bytes);
                        bytes.len()
                    }
                    None => 0,
                };
                dst[n..].fill(0);
            }
        })?;
        // On failure `out`'s drop releases what was created (null handles are no-ops).
        out.create(ctx, staging)?;
        Ok(out)
    }

    fn create(&mut self, ctx: &Context, staging: Buffer) -> Result<()> {
        let d = &ctx.device;
        let format = vk::Format::R32G32B32A32_UINT;
        let extent = vk::Extent3D {
            width: self.width,
            height: self.height,
            depth: 1,
        };
        // SAFETY: every call gets valid create infos and handles made just before on this
        // device; each handle is stored in `self` as soon as it exists, for `Drop`.
        unsafe {
            self.image = d
                .create_image(
                    &vk::ImageCreateInfo::default()
                        .image_type(vk::ImageType::TYPE_2D)
                        .format(format)
                        .extent(extent)
                        .mip_levels(1)
                        .array_layers(1)
                        .samples(vk::SampleCountFlags::TYPE_1)
                        .tiling(vk::ImageTiling::OPTIMAL)
                        .usage(vk::ImageUsageFlags::STORAGE | vk::ImageUsageFlags::TRANSFER_DST)
                        .sharing_mode(vk::SharingMode::EXCLUSIVE)
                        .initial_layout(vk::ImageLayout::UNDEFINED),
                    None,
                )
                .map_err(vk_err("vkCreateImage"))?;
            let req = d.get_image_memory_requirements(self.image);
            let ty = ctx
                .memory_type(
                    req.memory_type_bits,
                    vk::MemoryPropertyFlags::DEVICE_LOCAL,
                    vk::MemoryPropertyFlags::empty(),
                )
                .or_else(|| {
                    ctx.memory_type(
                        req.memory_type_bits,
                        vk::MemoryPropertyFlags::empty(),
                        vk::MemoryPropertyFlags::empty(),
                    )
                })
                .ok_or_else(|| Error::Gpu("no memory type for a row image".into()))?;
            self.memory = d
                .allocate_memory(
                    &vk::MemoryAllocateInfo::default()
                        .allocation_size(req.size)
                        .memory_type_index(ty),
                    None,
                )
                .map_err(vk_err(&format!("allocating {} bytes", req.size)))?;
            d.bind_image_memory(self.image, self.memory, 0)
                .map_err(vk_err("vkBindImageMemory"))?;
            let image = self.image;
            let range = vk::ImageSubresourceRange::default()
                .aspect_mask(vk::ImageAspectFlags::COLOR)
                .level_count(1)
                .layer_count(1);
            let result = ctx.submit_and_wait(|d, cmd| {
                transition(
                    d,
                    cmd,
                    image,
                    range,
                    (
                        vk::ImageLayout::UNDEFINED,
                        vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                    ),
                    (vk::AccessFlags::empty(), vk::AccessFlags::TRANSFER_WRITE),
                    (
                        vk::PipelineStageFlags::TOP_OF_PIPE,
                        vk::PipelineStageFlags::TRANSFER,
                    ),
                );
                let region = [vk::BufferImageCopy::default()
                    .image_subresource(
                        vk::ImageSubresourceLayers::default()
                            .aspect_mask(vk::ImageAspectFlags::COLOR)
                            .layer_count(1),
                    )
                    .image_extent(extent)];
                d.cmd_copy_buffer_to_image(
                    cmd,
                    staging.buffer,
                    image,
                    vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                    &region,
                );
                transition(
                    d,
                    cmd,
                    image,
                    range,
                    (
                        vk::ImageLayout::TRANSFER_DST_OPTIMAL,
                        vk::ImageLayout::GENERAL,
                    ),
                    (
                        vk::AccessFlags::TRANSFER_WRITE,
                        vk::AccessFlags::SHADER_READ,
                    ),
                    (
                        vk::PipelineStageFlags::TRANSFER,
                        vk::PipelineStageFlags::COMPUTE_SHADER,
                    ),
                );
            });
            drop(staging);
            result?;
            self.view = d
                .create_image_view(
                    &vk::ImageViewCreateInfo::default()
                        .image(self.image)
                        .view_type(vk::ImageViewType::TYPE_2D)
                        .format(format)
                        .subresource_range(range),
                    None,
                )
                .map_err(vk_err("vkCreateImageView"))?;
        }
        Ok(())
    }
}

impl Drop for RowImage {
    fn drop(&mut self) {
        // SAFETY: created on `self.device` and not in use (every submission is waited for);
        // null handles of a failed creation are no-ops.
        unsafe {
            self.device.destroy_image_view(self.view, None);
            self.device.destroy_image(self.image, None);
            self.device.free_memory(self.memory, None);
        }
    }
}

/// Records a layout transition of `image`; each pair is (before, after).
fn transition(
    d: &ash::Device,
    cmd: vk::CommandBuffer,
    image: vk::Image,
    range: vk::ImageSubresourceRange,
    layouts: (vk::ImageLayout, vk::ImageLayout),
    access: (vk::AccessFlags, vk::AccessFlags),
    stages: (vk::PipelineStageFlags, vk::PipelineStageFlags),
) {
    let barrier = [vk::ImageMemoryBarrier::default()
        .src_access_mask(access.0)
        .dst_access_mask(access.1)
        .old_layout(layouts.0)
        .new_layout(layouts.1)
        .src_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .dst_queue_family_index(vk::QUEUE_FAMILY_IGNORED)
        .image(image)
        .subresource_range(range)];
    // SAFETY: `cmd` is recording and `image` outlives the submission.
    unsafe {
        d.cmd_pipeline_barrier(
            cmd,
            stages.0,
            stages.1,
            vk::DependencyFlags::empty(),
            &[],
            &[],
            &barrier,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn whole_records_per_image_row() {
        // 4096 texels hold 1024 nodes (4 rows) or 1365 triangles (3 rows, one texel spare).
        assert_eq!(image_height(0, 4, 4096), 1);
        assert_eq!(image_height(1024, 4, 4096), 1);
        assert_eq!(image_height(1025, 4, 4096), 2);
        assert_eq!(image_height(1365, 3, 4096), 1);
        assert_eq!(image_height(1366, 3, 4096), 2);
        assert_eq!(image_height(262_087, 3, 4096), 193);
    }

    #[test]
    fn oversized_images_are_refused_with_the_limit_named() {
        assert!(check_dimensions("dev", "triangle_rows", 4096, 16384, 16384).is_ok());
        let e = check_dimensions("dev", "triangle_rows", 4096, 16385, 16384).unwrap_err();
        let e = e.to_string();
        assert!(
            e.contains("triangle_rows") && e.contains("4096×16385"),
            "{e}"
        );
        assert!(e.contains("maxImageDimension2D is 16384"), "{e}");
    }
}
