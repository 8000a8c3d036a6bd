//! `eyerays devices`: the Vulkan devices and the limits that matter to eyerays.

use anyhow::Result;
use clap::Args;

use crate::args::GpuArgs;
use crate::report::print_json;

#[derive(Args)]
pub struct DevicesArgs {
    /// Print JSON instead of text (the fields of `eyerays::gpu::DeviceInfo`).
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    gpu: GpuArgs,
}

pub fn run(args: DevicesArgs) -> Result<()> {
    let list = eyerays::gpu::list_devices(args.gpu.vulkan_library.as_deref())?;
    if args.json {
        return print_json(&list);
    }
    if list.is_empty() {
        println!("no Vulkan devices");
    }
    for d in &list {
        println!(
            "{}: {} ({}, Vulkan {}, driver {})",
            d.index, d.name, d.device_type, d.api_version, d.driver
        );
        println!(
            "   maxStorageBufferRange {} bytes ({:.0} MiB), maxImageDimension2D {}, maxPushConstantsSize {}, maxComputeWorkGroupCount {:?}, invocations {}, subgroup {}, shaderFloat64 {}, R32G32B32A32_UINT storage images {}, robustImageAccess {}, timestamps {} ns/tick, compute queue {}",
            d.max_storage_buffer_range,
            d.max_storage_buffer_range as f64 / (1u64 << 20) as f64,
            d.max_image_dimension_2d,
            d.max_push_constants_size,
            d.max_compute_work_group_count,
            d.max_compute_work_group_invocations,
            d.subgroup_size,
            d.shader_float64,
            d.row_image_storage,
            d.robust_image_access,
            d.timestamp_period_ns,
            d.has_compute_queue
        );
    }
    Ok(())
}
