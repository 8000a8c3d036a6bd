//! The Vulkan compute engine. Everything Vulkan lives in this module tree; no `ash` type
//! leaves it.
//!
//! - [`context`]: instance, device choice, compute queue, `submit_and_wait`; `Drop` waits idle.
//! - [`buffer`]: storage buffers (mapped on unified memory, staged on discrete GPUs).
//! - [`shader`]: WGSL → SPIR-V with naga; the binding table reflected from the WGSL.
//! - [`engine`]: uploads a scene, dispatches the kernel in tiles, reads the image back.
//!
//! The Vulkan library is loaded at run time, so the binary starts (and the CPU engine works)
//! on machines without Vulkan.

mod buffer;
pub mod context;
pub mod engine;
pub mod shader;

pub use context::{list_devices, DeviceInfo, DeviceSelector};
pub use engine::{GpuEngine, GpuOptions, GpuRender, Params, UploadStats};

#[cfg(test)]
mod tests {
    #[test]
    fn kernel_compiles() {
        use super::shader::{bindings, compile, parse_variant, Variant};
        for textured in [false, true] {
            for float64 in [false, true] {
                let v = Variant { textured, float64 };
                let (m, _) = parse_variant(v).unwrap();
                assert_eq!(bindings(&m).len(), if textured { 11 } else { 7 });
                for bvh in [false, true] {
                    assert!(compile(bvh, v).unwrap().len() > 100);
                }
            }
        }
    }
}
