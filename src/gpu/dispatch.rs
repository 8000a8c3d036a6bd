//! One submission of the kernel (bind, push constants, dispatch, barrier, wait), timed with
//! timestamp queries where the device has them; the order in which an image's workgroup rows
//! are drawn; and how a render is cut into submissions.

use std::sync::Arc;

use ash::vk;

use super::context::{vk_err, Context, Device};
use crate::error::Result;
use crate::layout::Params;

/// Ray–triangle tests one array-loop submission may do; larger images are tiled so that no
/// submission runs long enough to trip a desktop GPU's watchdog.
pub const ARRAY_TESTS_PER_SUBMISSION: u64 = 1 << 28;

/// Pixels per BVH submission.
pub const BVH_PIXELS_PER_SUBMISSION: u64 = 1 << 20;

/// Two timestamp queries around each dispatch. Frees itself on drop.
pub(crate) struct Timestamps {
    pool: vk::QueryPool,
    period_ns: f64,
    device: Arc<Device>,
}

impl Timestamps {
    /// `None` where the queue has no timestamps.
    pub fn new(ctx: &Context) -> Result<Option<Timestamps>> {
        if !ctx.timestamps {
            return Ok(None);
        }
        // SAFETY: valid device and create info; destroyed in Drop.
        let pool = unsafe {
            ctx.device.create_query_pool(
                &vk::QueryPoolCreateInfo::default()
                    .query_type(vk::QueryType::TIMESTAMP)
                    .query_count(2),
                None,
            )
        }
        .map_err(vk_err("vkCreateQueryPool"))?;
        Ok(Some(Timestamps {
            pool,
            period_ns: ctx.info.timestamp_period_ns as f64,
            device: ctx.device.clone(),
        }))
    }
}

impl Drop for Timestamps {
    fn drop(&mut self) {
        // SAFETY: created on `self.device`; no submission using it is in flight.
        unsafe { self.device.destroy_query_pool(self.pool, None) };
    }
}

/// A compute pipeline with what it is bound with.
#[derive(Clone, Copy)]
pub(crate) struct Bound {
    pub pipeline: vk::Pipeline,
    pub layout: vk::PipelineLayout,
    pub set: vk::DescriptorSet,
}

/// One submission: bind, push `params`, dispatch `groups`, make the writes visible to the
/// host, wait. Returns the GPU time in ns from timestamps (0 without them).
pub(crate) fn dispatch(
    ctx: &Context,
    timestamps: Option<&Timestamps>,
    bound: Bound,
    params: &Params,
    groups: (u32, u32),
) -> Result<f64> {
    let qp = timestamps.map(|t| t.pool);
    // SAFETY: `cmd` is recording; pipeline, layout, set and query pool are live objects of this
    // device, and the submission is waited for before anything they use can be dropped.
    ctx.submit_and_wait(|d, cmd| unsafe {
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
        d.cmd_bind_pipeline(cmd, vk::PipelineBindPoint::COMPUTE, bound.pipeline);
        d.cmd_bind_descriptor_sets(
            cmd,
            vk::PipelineBindPoint::COMPUTE,
            bound.layout,
            0,
            &[bound.set],
            &[],
        );
        d.cmd_push_constants(
            cmd,
            bound.layout,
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
    let Some(t) = timestamps else {
        return Ok(0.0);
    };
    let mut ts = [0u64; 2];
    // SAFETY: both queries were written by the submission just waited for.
    unsafe {
        ctx.device
            .get_query_pool_results(
                t.pool,
                0,
                &mut ts,
                vk::QueryResultFlags::TYPE_64 | vk::QueryResultFlags::WAIT,
            )
            .map_err(vk_err("vkGetQueryPoolResults"))?;
    }
    Ok(ts[1].wrapping_sub(ts[0]) as f64 * t.period_ns)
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
    // SAFETY: the caller guarantees `cmd` is recording on `d`.
    unsafe {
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

/// The tile size of an image render: whole workgroup blocks of `block` pixels, about
/// `tile_pixels` in all, at most 4096 pixels a side.
pub(crate) fn tile_size(tile_pixels: u64, block: (u32, u32)) -> (u32, u32) {
    let side = (tile_pixels as f64).sqrt() as u32;
    let fit = |b: u32| (side / b * b).clamp(b, 4096 / b * b);
    (fit(block.0), fit(block.1))
}
