//! The upload of a packed scene: its indices and every size checked against the device's
//! limits first, then each read-only array as a row image (`rows.rs`).

use std::time::Instant;

use glam::Vec3;

use super::context::Context;
use super::rows::{self, RowImage};
use super::shader;
use crate::error::{Error, Result};
use crate::packed::PackedScene;

/// The limits an upload is checked against: the device's, or lower ones forced by tests.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Limits {
    pub storage_buffer: u64,
    pub image_dimension: u32,
}

impl Limits {
    /// Refuses a storage buffer over the limit, naming the device, the buffer and the sizes.
    pub fn check_buffer(&self, device: &str, what: &str, bytes: u64) -> Result<()> {
        if bytes > self.storage_buffer {
            let mib = |b: u64| b as f64 / (1 << 20) as f64;
            return Err(Error::Gpu(format!(
                "{device}: the scene's {what} buffer needs {bytes} bytes ({:.1} MiB) but maxStorageBufferRange is {} bytes ({:.1} MiB); render this scene with --engine cpu",
                mib(bytes),
                self.storage_buffer,
                mib(self.storage_buffer),
            )));
        }
        Ok(())
    }
}

/// Timings of one upload.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct UploadStats {
    pub upload_seconds: f64,
    pub bytes: u64,
}

/// What of a scene decides the kernel that renders it: its variant and its pipelines'
/// override constants.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct SceneFlags {
    /// [`PackedScene::textured`]: the textured variant.
    pub textured: bool,
    /// [`PackedScene::may_cut_out`]: whether the alpha test is compiled in.
    pub cutouts: bool,
    /// [`PackedScene::emits`]: whether its renders add emission.
    pub emits: bool,
    /// [`PackedScene::has_mips`]: whether its textures are read at a level of detail.
    pub mipmaps: bool,
}

impl SceneFlags {
    pub fn of(geom: &PackedScene) -> SceneFlags {
        SceneFlags {
            textured: geom.textured(),
            cutouts: geom.may_cut_out(),
            emits: geom.emits(),
            mipmaps: geom.has_mips(),
        }
    }

    /// The override constants of this scene's pipeline for `accel`.
    pub fn spec(&self, accel: crate::settings::Accel) -> shader::Specialization {
        shader::Specialization {
            use_bvh: accel == crate::settings::Accel::Bvh,
            cutouts: self.cutouts,
            emission: self.emits,
            mipmaps: self.mipmaps,
        }
    }
}

/// The uploaded scene: every read-only array is a row image, by its binding's name.
pub(crate) struct SceneImages {
    pub images: Vec<(&'static str, RowImage)>,
    pub tri_count: u32,
    pub light_count: u32,
    pub background: Vec3,
    pub flags: SceneFlags,
}

/// A row image's name, its records as words and the rows per record (the layouts are whole
/// 16-byte rows: src/layout.rs).
fn row_array<'a, T: bytemuck::Pod>(
    name: &'static str,
    records: &'a [T],
) -> (&'static str, &'a [u32], u32) {
    let size = std::mem::size_of::<T>();
    assert!(size.is_multiple_of(16), "records are whole 16-byte rows");
    (name, bytemuck::cast_slice(records), (size / 16) as u32)
}

impl SceneImages {
    /// Replaces the uploaded lights by `lights` (a new row image; the rest stays).
    pub fn set_lights(&mut self, ctx: &Context, lights: &[crate::layout::GpuLight]) -> Result<()> {
        let (name, words, k) = row_array("light_rows", lights);
        let image = RowImage::new(ctx, words, k, shader::row_image_width())?;
        let slot = self
            .images
            .iter_mut()
            .find(|(n, _)| *n == name)
            .ok_or_else(|| Error::Gpu("no light rows were uploaded".into()))?;
        slot.1 = image;
        self.light_count = lights.len() as u32;
        Ok(())
    }

    /// Checks `geom` (indices, triangle count, image sizes) and uploads it. Nothing is created
    /// when a check fails; what was created is freed when a later step fails.
    pub fn upload(
        ctx: &Context,
        geom: &PackedScene,
        limits: Limits,
    ) -> Result<(SceneImages, UploadStats)> {
        let flags = SceneFlags::of(geom);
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
        let mut arrays = vec![
            row_array("node_rows", &geom.nodes),
            row_array("triangle_rows", &geom.triangles),
            row_array("corner_rows", &geom.corners),
            // Four normals to a 16-byte row.
            ("normal_rows", geom.normals.as_slice(), 1),
            row_array("material_rows", &geom.materials),
            row_array("light_rows", &geom.lights),
        ];
        if flags.textured {
            arrays.extend([
                // Two texture coordinates to a 16-byte row.
                ("uv_rows", bytemuck::cast_slice(&geom.uvs), 1),
                row_array("image_rows", &geom.textures.images),
                // Four packed texels or table entries to a 16-byte row.
                ("texel_rows", bytemuck::cast_slice(&geom.textures.texels), 1),
                (
                    "srgb_rows",
                    bytemuck::cast_slice(&geom.textures.srgb_lut),
                    1,
                ),
            ]);
        }
        let width = shader::row_image_width();
        for (name, words, k) in &arrays {
            let height = rows::image_height(rows::records(words.len(), *k), *k, width);
            rows::check_dimensions(&ctx.info.name, name, width, height, limits.image_dimension)?;
        }
        let mut images = Vec::with_capacity(arrays.len());
        let mut bytes = 0;
        for (name, words, k) in arrays {
            images.push((name, RowImage::new(ctx, words, k, width)?));
            bytes += std::mem::size_of_val(words) as u64;
        }
        let scene = SceneImages {
            images,
            tri_count: geom.triangles.len() as u32,
            light_count: geom.lights.len() as u32,
            background: geom.background,
            flags,
        };
        let stats = UploadStats {
            upload_seconds: start.elapsed().as_secs_f64(),
            bytes,
        };
        Ok((scene, stats))
    }
}
