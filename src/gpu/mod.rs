//! The Vulkan compute engine. Everything Vulkan lives in this module tree; no `ash` type
//! leaves it.
//!
//! - [`context`]: instance, device choice, compute queue, `submit_and_wait`; the device that
//!   every object holds and that goes with the last of them.
//! - `buffer`: storage buffers (mapped on unified memory, staged on discrete GPUs).
//! - `rows`: the BVH nodes, triangles, texels and sRGB table as 2D storage images of 16-byte
//!   texels ("row images").
//! - [`shader`]: WGSL → SPIR-V with naga; the binding table reflected from the WGSL.
//! - `spirv`: the one edit to naga's SPIR-V (the walk's stack is not zero-initialised).
//! - `kernel`: a kernel variant's descriptor set and pipelines.
//! - `upload`: limit checks and the upload of a packed scene.
//! - [`dispatch`]: one timed submission; the tiling and row order of a render.
//! - `readback`: the output buffers, read in place.
//! - [`engine`]: `GpuEngine`, which puts these together.
//!
//! Every Vulkan object frees itself in `Drop` and holds the device, so none outlives it.
//!
//! The Vulkan library is loaded at run time, so the binary starts (and the CPU engine works)
//! on machines without Vulkan.

mod buffer;
pub mod context;
pub mod dispatch;
pub mod engine;
mod fold;
mod kernel;
mod readback;
mod rows;
pub mod shader;
mod spirv;
mod upload;

pub use context::{list_devices, DeviceInfo, DeviceSelector};
pub use engine::{GpuEngine, GpuOptions, GpuRender};
pub use upload::UploadStats;

#[cfg(test)]
mod tests {
    #[test]
    fn row_step_permutes_the_rows_and_spreads_them() {
        for rows in 1..=400u32 {
            let step = super::dispatch::row_step(rows);
            let mut seen = vec![false; rows as usize];
            for r in 0..rows {
                seen[((r as u64 * step as u64) % rows as u64) as usize] = true;
            }
            assert!(seen.iter().all(|&s| s), "{rows} rows, step {step}");
            if rows >= 16 {
                // The first half of the dispatch draws from both halves of the image.
                let top = (0..rows / 2)
                    .filter(|&r| (r * step) % rows < rows / 2)
                    .count();
                let half = (rows / 2) as usize;
                assert!(
                    top > half / 3 && top < half - half / 3,
                    "{rows} rows: {top} of {half}"
                );
            }
        }
        assert_eq!(super::dispatch::row_step(70_000), 1);
    }

    #[test]
    fn kernel_compiles() {
        use super::shader::{compile, Entry, Specialization, Variant};
        for textured in [false, true] {
            for (float64, robust_images) in [(false, false), (true, false), (true, true)] {
                let v = Variant {
                    textured,
                    float64,
                    robust_images,
                };
                for use_bvh in [false, true] {
                    for (cutouts, emission, mipmaps) in [
                        (false, false, false),
                        (false, true, true),
                        (true, false, true),
                        (true, true, false),
                    ] {
                        let spec = Specialization {
                            use_bvh,
                            cutouts,
                            emission,
                            mipmaps,
                        };
                        let (spirv, b) = compile(spec, v, Entry::Image, 8).unwrap();
                        assert!(spirv.len() > 100);
                        // Scene arrays (nodes, triangles, corners, normals, materials,
                        // lights) + radiance and hit ids (+ the 4 texture arrays), for every
                        // specialization (a kernel has one descriptor set layout).
                        assert_eq!(b.len(), if textured { 12 } else { 8 }, "{v:?} {spec:?}");
                        assert!(!b.contains_key("rays"));
                        // Ray lists need no shading data: nodes, triangles, materials, rays,
                        // hits (+ corners, UVs, images and texels for the alpha test, which
                        // reads alpha alone: no normals, no sRGB table).
                        let (_, b) = compile(spec, v, Entry::Rays, 8).unwrap();
                        assert_eq!(b.len(), if textured { 9 } else { 5 }, "{v:?} {spec:?}");
                        assert!(!b.contains_key("normal_rows"));
                        assert!(!b.contains_key("srgb_rows"));
                        assert!(b.contains_key("rays") && !b.contains_key("radiance"));
                    }
                }
            }
        }
    }
}
