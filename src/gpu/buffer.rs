//! Storage buffers: device-local where possible, filled by mapping (unified memory) or through
//! a staging copy (discrete GPUs). The engine owns them and destroys them before the device.

use ash::vk;

use super::context::{vk_err, Context};
use crate::error::{Error, Result};

pub(crate) struct Buffer {
    pub buffer: vk::Buffer,
    pub memory: vk::DeviceMemory,
    pub size: u64,
    host_visible: bool,
}

impl Buffer {
    /// A buffer of `size` bytes; `readback` asks for host-visible (preferably cached) memory.
    pub fn new(
        ctx: &Context,
        size: u64,
        usage: vk::BufferUsageFlags,
        readback: bool,
    ) -> Result<Buffer> {
        let d = &ctx.device;
        let info = vk::BufferCreateInfo::default()
            .size(size.max(16))
            .usage(usage | vk::BufferUsageFlags::TRANSFER_DST | vk::BufferUsageFlags::TRANSFER_SRC)
            .sharing_mode(vk::SharingMode::EXCLUSIVE);
        // SAFETY: valid device and create info; on failure below the buffer is destroyed.
        let buffer = unsafe { d.create_buffer(&info, None) }.map_err(vk_err("vkCreateBuffer"))?;
        let req = unsafe { d.get_buffer_memory_requirements(buffer) };
        let host = vk::MemoryPropertyFlags::HOST_VISIBLE | vk::MemoryPropertyFlags::HOST_COHERENT;
        let ty = if readback {
            ctx.memory_type(
                req.memory_type_bits,
                host,
                vk::MemoryPropertyFlags::HOST_CACHED,
            )
        } else {
            ctx.memory_type(
                req.memory_type_bits,
                vk::MemoryPropertyFlags::DEVICE_LOCAL,
                host,
            )
            .or_else(|| {
                ctx.memory_type(req.memory_type_bits, host, vk::MemoryPropertyFlags::empty())
            })
        };
        let Some(ty) = ty else {
            unsafe { d.destroy_buffer(buffer, None) };
            return Err(Error::Gpu(
                "no suitable memory type for a storage buffer".into(),
            ));
        };
        let flags = ctx.memory.memory_types[ty as usize].property_flags;
        let alloc = vk::MemoryAllocateInfo::default()
            .allocation_size(req.size)
            .memory_type_index(ty);
        let memory = match unsafe { d.allocate_memory(&alloc, None) } {
            Ok(m) => m,
            Err(e) => {
                unsafe { d.destroy_buffer(buffer, None) };
                return Err(vk_err(&format!("allocating {} bytes", req.size))(e));
            }
        };
        if let Err(e) = unsafe { d.bind_buffer_memory(buffer, memory, 0) } {
            unsafe {
                d.destroy_buffer(buffer, None);
                d.free_memory(memory, None);
            }
            return Err(vk_err("vkBindBufferMemory")(e));
        }
        Ok(Buffer {
            buffer,
            memory,
            size: size.max(16),
            host_visible: flags.contains(host),
        })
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
            // SAFETY: host-visible coherent memory of at least `bytes.len()` bytes, not in use.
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
        let staging = Buffer::staging(ctx, bytes)?;
        let result = ctx.submit_and_wait(|d, cmd| unsafe {
            let region = [vk::BufferCopy::default().size(bytes.len() as u64)];
            d.cmd_copy_buffer(cmd, staging.buffer, self.buffer, &region);
        });
        unsafe { staging.destroy(&ctx.device) };
        result
    }

    /// A host-visible transfer source holding `bytes`; the caller destroys it after the copy.
    pub fn staging(ctx: &Context, bytes: &[u8]) -> Result<Buffer> {
        let b = Buffer::new(
            ctx,
            bytes.len() as u64,
            vk::BufferUsageFlags::TRANSFER_SRC,
            true,
        )?;
        if let Err(e) = b.upload(ctx, bytes) {
            unsafe { b.destroy(&ctx.device) };
            return Err(e);
        }
        Ok(b)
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

    /// # Safety
    /// The buffer must not be in use by the device.
    pub unsafe fn destroy(&self, device: &ash::Device) {
        unsafe {
            device.destroy_buffer(self.buffer, None);
            device.free_memory(self.memory, None);
        }
    }
}
