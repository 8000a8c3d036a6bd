//! The image kernel's outputs (radiance and hit ids per pixel) in host-visible buffers, kept
//! between renders and grown when a larger image needs them, and read back in place.

use ash::vk;
use glam::Vec3;

use super::buffer::Buffer;
use super::context::Context;
use crate::error::Result;

pub(crate) struct Outputs {
    /// RGBA32F per pixel (A unused), the samples accumulated.
    pub radiance: Buffer,
    /// Scene triangle per pixel, `u32::MAX` for a miss.
    pub hit_ids: Buffer,
    /// Pixels the buffers hold.
    capacity: u64,
}

impl Outputs {
    pub const RADIANCE_BYTES: u64 = 16;
    pub const HIT_ID_BYTES: u64 = 4;

    /// `current` if it holds `pixels`, else new buffers (the old ones are freed first).
    pub fn ensure(ctx: &Context, current: Option<Outputs>, pixels: u64) -> Result<Outputs> {
        match current {
            Some(o) if o.capacity >= pixels => return Ok(o),
            // Freed before the larger ones are made.
            smaller => drop(smaller),
        }
        let usage = vk::BufferUsageFlags::STORAGE_BUFFER;
        Ok(Outputs {
            radiance: Buffer::new_readback(ctx, pixels * Self::RADIANCE_BYTES, usage)?,
            hit_ids: Buffer::new_readback(ctx, pixels * Self::HIT_ID_BYTES, usage)?,
            capacity: pixels,
        })
    }

    pub fn hit_ids(&self, ctx: &Context, pixels: usize) -> Result<Vec<u32>> {
        self.hit_ids
            .with_mapped(ctx, pixels, |ids: &[u32]| ids.to_vec())
    }

    pub fn radiance(&self, ctx: &Context, pixels: usize) -> Result<Vec<Vec3>> {
        self.radiance.with_mapped(ctx, pixels, |rad: &[[f32; 4]]| {
            rad.iter().map(|p| Vec3::new(p[0], p[1], p[2])).collect()
        })
    }
}
