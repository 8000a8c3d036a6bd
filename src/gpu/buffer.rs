//! Storage buffers: device-local where possible, filled by mapping (unified memory) or through
//! a staging copy (discrete GPUs); or host-visible for readback. Each frees itself on drop.

use std::sync::Arc;

use ash::vk;

use super::context::{vk_err, Context, Device};
use crate::error::{Error, Result};

/// Where a buffer's memory lives.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Residence {
    /// Device-local, host-visible if the device allows (unified memory): the kernel reads it.
    GpuOnly,
    /// Host-visible, preferably cached: the host reads what the kernel wrote, or fills a copy.
    HostVisible,
}

/// A buffer and its memory. Dropping it destroys both: every submission is waited for, so no
/// work that uses it is in flight by then.
pub(crate) struct Buffer {
    pub buffer: vk::Buffer,
    pub memory: vk::DeviceMemory,
    pub size: u64,
    host_visible: bool,
    device: Arc<Device>,
}

impl Buffer {
    /// A buffer of `size` bytes the kernel reads (device-local where possible).
    pub fn new_gpu_only(ctx: &Context, size: u64, usage: vk::BufferUsageFlags) -> Result<Buffer> {
        Buffer::new(ctx, size, usage, Residence::GpuOnly)
    }

    /// A buffer of `size` bytes the kernel writes and the host reads in place.
    pub fn new_readback(ctx: &Context, size: u64, usage: vk::BufferUsageFlags) -> Result<Buffer> {
        Buffer::new(ctx, size, usage, Residence::HostVisible)
    }

    /// A host-visible transfer source holding `bytes`.
    pub fn new_staging(ctx: &Context, bytes: &[u8]) -> Result<Buffer> {
        let b = Buffer::new(
            ctx,
            bytes.len() as u64,
            vk::BufferUsageFlags::TRANSFER_SRC,
            Residence::HostVisible,
        )?;
        b.upload(ctx, bytes)?;
        Ok(b)
    }

    /// A host-visible source of a transfer, `len` bytes that `fill` writes in place in the
    /// mapped memory (no intermediate copy); `fill` must write every byte.
    pub fn new_staging_filled(
        ctx: &Context,
        len: usize,
        fill: impl FnOnce(&mut [u8]),
    ) -> Result<Buffer> {
        let b = Buffer::new(
            ctx,
            len as u64,
            vk::BufferUsageFlags::TRANSFER_SRC,
            Residence::HostVisible,
        )?;
        if len == 0 {
            return Ok(b);
        }
        // SAFETY: host-visible coherent memory of `len` bytes that nothing else uses; the slice
        // lives only while it is mapped.
        unsafe {
            let p = ctx
                .device
                .map_memory(b.memory, 0, len as u64, vk::MemoryMapFlags::empty())
                .map_err(vk_err("vkMapMemory"))?;
            fill(std::slice::from_raw_parts_mut(p as *mut u8, len));
            ctx.device.unmap_memory(b.memory);
        }
        Ok(b)
    }

    fn new(
        ctx: &Context,
        size: u64,
        usage: vk::BufferUsageFlags,
        residence: Residence,
    ) -> Result<Buffer> {
        let d = &ctx.device;
        let info = vk::BufferCreateInfo::default()
            .size(size.max(16))
            .usage(usage | vk::BufferUsageFlags::TRANSFER_DST | vk::BufferUsageFlags::TRANSFER_SRC)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: valid device and create info.
        let buffer = unsafe { d.create_buffer(&info, None) }.map_err(vk_err("vkCreateBuffer"))?;
        // From here on `b` owns the buffer (and later the memory) and frees them on early return.
        let mut b = Buffer {
            buffer,
            memory: vk::DeviceMemory::null(),
            size: size.max(16),
            host_visible: false,
            device: ctx.device.clone(),
        };
        // SAFETY: the buffer was just created on this device.
        let req = unsafe { d.get_buffer_memory_requirements(buffer) };
        let host = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let ty = match residence {
            Residence::HostVisible => ctx.memory_type(
                req.memory_type_bits,
                host,
                vk::MemoryPropertyFlags::HOST_CACHED,
            ),
            Residence::GpuOnly => ctx
                .memory_type(
                    req.memory_type_bits,
                    vk::MemoryPropertyFlags::DEVICE_LOCAL,
                    host,
                )
                .or_else(|| {
                    ctx.memory_type(req.memory_type_bits, host, vk::MemoryPropertyFlags::empty())
                }),
        };
        let ty =
            ty.ok_or_else(|| Error::Gpu("no suitable memory type for a storage buffer".into()))?;
        b.host_visible = ctx.memory.memory_types[ty as usize]
            .property_flags
            .contains(host);
        let alloc = vk::MemoryAllocateInfo::default()
            .allocation_size(req.size)
            .memory_type_index(ty);
        // SAFETY: a memory type of this device that the buffer accepts.
        b.memory = unsafe { d.allocate_memory(&alloc, None) }
            .map_err(vk_err(&format!("allocating {} bytes", req.size)))?;
        // SAFETY: fresh buffer and memory of the size it requires.
        unsafe { d.bind_buffer_memory(buffer, b.memory, 0) }
            .map_err(vk_err("vkBindBufferMemory"))?;
        Ok(b)
    }

    /// Copies `bytes` into the start of the buffer.
    pub fn upload(&self, ctx: &Context, bytes: &[u8]) -> Result<()> {
        assert!(
            bytes.len() as u64 <= self.size,
            "upload larger than its buffer"
        );
        if bytes.is_empty() {
            return Ok(());
        }
        if self.host_visible {
            // SAFETY: host-visible coherent memory of at least `bytes.len()` bytes, not in use
            // by the device (every submission is waited for); unmapped before returning.
            unsafe {
                let p = ctx
                    .device
                    .map_memory(
                        self.memory,
                        0,
                        bytes.len() as u64,
                        vk::MemoryMapFlags::empty(),
                    )
                    .map_err(vk_err("vkMapMemory"))?;
                std::ptr::copy_nonoverlapping(bytes.as_ptr(), p as *mut u8, bytes.len());
                ctx.device.unmap_memory(self.memory);
            }
            return Ok(());
        }
        let staging = Buffer::new_staging(ctx, bytes)?;
        // SAFETY: both buffers are live, large enough, and idle; the copy is waited for.
        ctx.submit_and_wait(|d, cmd| unsafe {
            let region = [vk::BufferCopy::default().size(bytes.len() as u64)];
            d.cmd_copy_buffer(cmd, staging.buffer, self.buffer, &region);
        })
    }

    /// Calls `f` with the first `count` records of a readback buffer, read in place from the
    /// mapped memory (no staging copy: a frame's radiance is read once, straight into its image).
    pub fn with_mapped<T: bytemuck::Pod, R>(
        &self,
        ctx: &Context,
        count: usize,
        f: impl FnOnce(&[T]) -> R,
    ) -> Result<R> {
        let len = count * std::mem::size_of::<T>();
        assert!(self.host_visible && len as u64 <= self.size);
        if len == 0 {
            return Ok(f(&[]));
        }
        // SAFETY: host-visible coherent memory that the GPU finished writing (fence + barrier);
        // the slice lives only while the memory is mapped, and vkMapMemory's pointer is aligned
        // to minMemoryMapAlignment (at least 64 bytes), enough for any T here.
        unsafe {
            let p = ctx
                .device
                .map_memory(self.memory, 0, len as u64, vk::MemoryMapFlags::empty())
                .map_err(vk_err("vkMapMemory"))?;
            let out = f(bytemuck::cast_slice(std::slice::from_raw_parts(
                p as *const u8,
                len,
            )));
            ctx.device.unmap_memory(self.memory);
            Ok(out)
        }
    }
}

impl Drop for Buffer {
    fn drop(&mut self) {
        // SAFETY: created on `self.device`, not in use (every submission is waited for); a null
        // memory handle (allocation failed) is a no-op to free.
        unsafe {
            self.device.destroy_buffer(self.buffer, None);
            self.device.free_memory(self.memory, None);
        }
    }
}
