//! The Vulkan device context: instance, physical device, one compute queue, command pool,
//! optional validation. One owner; `Drop` waits idle and destroys in reverse order.

use std::ffi::{c_void, CStr};
use std::sync::{Arc, Mutex};

use ash::vk;

use crate::error::{Error, Result};

/// What the engine reports about a physical device (also `eyerays devices`).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct DeviceInfo {
    pub index: usize,
    pub name: String,
    pub device_type: String,
    pub driver: String,
    /// The driver's `VkDriverId` (e.g. 13: Mesa llvmpipe); device quirks are chosen by it,
    /// never by the device name.
    pub driver_id: i32,
    pub api_version: String,
    pub max_storage_buffer_range: u64,
    pub max_image_dimension_2d: u32,
    pub max_push_constants_size: u32,
    pub max_compute_work_group_count: [u32; 3],
    pub max_compute_work_group_invocations: u32,
    pub subgroup_size: u32,
    pub shader_float64: bool,
    /// `R32G32B32A32_UINT` works as a storage image (the row images, `rows.rs`). Vulkan
    /// requires it, the engine still checks.
    pub row_image_storage: bool,
    /// `robustImageAccess` of VK_EXT_image_robustness: out-of-bounds image loads return a value
    /// instead of being undefined. The engine enables it when present and then leaves its own
    /// clamp of image coordinates out of the kernel (`shader.rs`).
    pub robust_image_access: bool,
    pub timestamp_period_ns: f32,
    pub has_compute_queue: bool,
}

/// The extension of `robustImageAccess` (the instance asks for Vulkan 1.1, so not the 1.3 core
/// feature).
const IMAGE_ROBUSTNESS: &CStr = c"VK_EXT_image_robustness";

/// How to pick a device: by index in the enumeration, or by a case-insensitive substring of
/// its name.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum DeviceSelector {
    Index(usize),
    Name(String),
}

impl DeviceInfo {
    /// Mesa's llvmpipe (lavapipe), whose loop-iteration limit the engine works around.
    pub fn is_llvmpipe(&self) -> bool {
        self.driver_id == vk::DriverId::MESA_LLVMPIPE.as_raw()
    }
}

impl std::str::FromStr for DeviceSelector {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Ok(match s.parse::<usize>() {
            Ok(i) => DeviceSelector::Index(i),
            Err(_) => DeviceSelector::Name(s.to_string()),
        })
    }
}

pub(crate) fn vk_err(what: &str) -> impl Fn(vk::Result) -> Error + '_ {
    move |e| match e {
        vk::Result::ERROR_OUT_OF_DEVICE_MEMORY => {
            Error::Gpu(format!("{what}: out of device memory"))
        }
        vk::Result::ERROR_OUT_OF_HOST_MEMORY => Error::Gpu(format!("{what}: out of host memory")),
        vk::Result::ERROR_DEVICE_LOST => Error::Gpu(format!("{what}: device lost")),
        e => Error::Gpu(format!("{what}: {e}")),
    }
}

/// Loads the Vulkan loader: `library` (a path), or the system's.
fn load_entry(library: Option<&std::path::Path>) -> Result<ash::Entry> {
    let entry = match library {
        // SAFETY: loading a Vulkan loader runs its initialisation, which has no preconditions;
        // the library must be a Vulkan loader, which the caller names.
        Some(lib) => unsafe { ash::Entry::load_from(lib) },
        // SAFETY: as above, for the system's loader.
        None => unsafe { ash::Entry::load() },
    };
    entry.map_err(|e| {
        Error::Gpu(format!(
            "no Vulkan library could be loaded ({e}); install a Vulkan loader and driver \
             (Debian/Ubuntu: apt-get install libvulkan1 mesa-vulkan-drivers)"
        ))
    })
}

const VALIDATION_LAYER: &CStr = c"VK_LAYER_KHRONOS_validation";

/// Messages the validation layer reported as errors or warnings.
pub type ValidationLog = Arc<Mutex<Vec<String>>>;

unsafe extern "system" fn debug_callback(
    severity: vk::DebugUtilsMessageSeverityFlagsEXT,
    _types: vk::DebugUtilsMessageTypeFlagsEXT,
    data: *const vk::DebugUtilsMessengerCallbackDataEXT<'_>,
    user: *mut c_void,
) -> vk::Bool32 {
    if severity.intersects(
        vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
            | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
    ) {
        // SAFETY: the layer passes valid callback data; `user` is the Mutex we registered.
        let msg = unsafe { CStr::from_ptr((*data).p_message) }
            .to_string_lossy()
            .into_owned();
        // SAFETY: `user` is the `Arc<Mutex<..>>` registered with the messenger, kept alive by
        // the instance owner until the messenger is destroyed.
        let log = unsafe { &*(user as *const Mutex<Vec<String>>) };
        if let Ok(mut l) = log.lock() {
            l.push(msg);
        }
    }
    vk::FALSE
}

fn create_instance(entry: &ash::Entry, validation: bool) -> Result<ash::Instance> {
    let app = vk::ApplicationInfo::default()
        .application_name(c"eyerays")
        .engine_name(c"eyerays")
        .api_version(vk::API_VERSION_1_1);
    let layers = [VALIDATION_LAYER.as_ptr()];
    let exts = [ash::ext::debug_utils::NAME.as_ptr()];
    let mut info = vk::InstanceCreateInfo::default().application_info(&app);
    if validation {
        info = info
            .enabled_layer_names(&layers)
            .enabled_extension_names(&exts);
    }
    // SAFETY: the create info and everything it points to outlive the call.
    unsafe { entry.create_instance(&info, None) }.map_err(vk_err("vkCreateInstance"))
}

fn validation_available(entry: &ash::Entry) -> bool {
    // SAFETY: plain enumeration.
    unsafe { entry.enumerate_instance_layer_properties() }
        .map(|layers| {
            layers
                .iter()
                .any(|l| l.layer_name_as_c_str().ok() == Some(VALIDATION_LAYER))
        })
        .unwrap_or(false)
}

fn describe(instance: &ash::Instance, index: usize, pd: vk::PhysicalDevice) -> DeviceInfo {
    // SAFETY: `pd` comes from this instance's enumeration.
    unsafe {
        let mut driver = vk::PhysicalDeviceDriverProperties::default();
        let mut subgroup = vk::PhysicalDeviceSubgroupProperties::default();
        let mut props2 = vk::PhysicalDeviceProperties2::default()
            .push_next(&mut driver)
            .push_next(&mut subgroup);
        instance.get_physical_device_properties2(pd, &mut props2);
        let p = props2.properties;
        let features = instance.get_physical_device_features(pd);
        let row_format =
            instance.get_physical_device_format_properties(pd, vk::Format::R32G32B32A32_UINT);
        let queues = instance.get_physical_device_queue_family_properties(pd);
        let has_image_robustness = instance
            .enumerate_device_extension_properties(pd)
            .unwrap_or_default()
            .iter()
            .any(|e| e.extension_name_as_c_str() == Ok(IMAGE_ROBUSTNESS));
        let mut robustness = vk::PhysicalDeviceImageRobustnessFeatures::default();
        if has_image_robustness {
            let mut f2 = vk::PhysicalDeviceFeatures2::default().push_next(&mut robustness);
            instance.get_physical_device_features2(pd, &mut f2);
        }
        let v = p.api_version;
        let driver_name = driver
            .driver_name_as_c_str()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let driver_info = driver
            .driver_info_as_c_str()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        DeviceInfo {
            index,
            name: p
                .device_name_as_c_str()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default(),
            device_type: format!("{:?}", p.device_type),
            driver: format!("{driver_name} {driver_info}").trim().to_string(),
            driver_id: driver.driver_id.as_raw(),
            api_version: format!(
                "{}.{}.{}",
                vk::api_version_major(v),
                vk::api_version_minor(v),
                vk::api_version_patch(v)
            ),
            max_storage_buffer_range: p.limits.max_storage_buffer_range as u64,
            max_image_dimension_2d: p.limits.max_image_dimension2_d,
            max_push_constants_size: p.limits.max_push_constants_size,
            max_compute_work_group_count: p.limits.max_compute_work_group_count,
            max_compute_work_group_invocations: p.limits.max_compute_work_group_invocations,
            subgroup_size: subgroup.subgroup_size,
            shader_float64: features.shader_float64 == vk::TRUE,
            row_image_storage: row_format
                .optimal_tiling_features
                .contains(vk::FormatFeatureFlags::STORAGE_IMAGE),
            robust_image_access: robustness.robust_image_access == vk::TRUE,
            timestamp_period_ns: p.limits.timestamp_period,
            has_compute_queue: queues
                .iter()
                .any(|q| q.queue_flags.contains(vk::QueueFlags::COMPUTE)),
        }
    }
}

/// The Vulkan devices of the loader `library` (`None`: the system's).
pub fn list_devices(library: Option<&std::path::Path>) -> Result<Vec<DeviceInfo>> {
    let entry = load_entry(library)?;
    let instance = create_instance(&entry, false)?;
    // SAFETY: the instance is valid and destroyed right after.
    let result = unsafe { instance.enumerate_physical_devices() }
        .map_err(vk_err("vkEnumeratePhysicalDevices"))
        .map(|pds| {
            pds.iter()
                .enumerate()
                .map(|(i, &pd)| describe(&instance, i, pd))
                .collect()
        });
    // SAFETY: nothing made from the instance is left.
    unsafe { instance.destroy_instance(None) };
    result
}

/// The loader, the instance and its validation messenger: destroyed (messenger, then instance)
/// when dropped.
struct InstanceOwner {
    _entry: ash::Entry,
    instance: ash::Instance,
    debug: Option<(
        ash::ext::debug_utils::Instance,
        vk::DebugUtilsMessengerEXT,
        ValidationLog,
    )>,
}

impl Drop for InstanceOwner {
    fn drop(&mut self) {
        // SAFETY: the device made from this instance is gone (`Device` drops it first) and
        // nothing else uses the instance or the messenger.
        unsafe {
            if let Some((du, m, _)) = self.debug.take() {
                du.destroy_debug_utils_messenger(m, None);
            }
            self.instance.destroy_instance(None);
        }
    }
}

/// The logical device, with the instance it came from. Every Vulkan object of the engine
/// (buffers, row images, kernels, query pools) holds an `Arc` of it and destroys itself in its
/// own `Drop`, so the device outlives them all: when the last holder lets go, the device is
/// waited idle and destroyed, then the instance. Dereferences to `ash::Device`.
pub(crate) struct Device {
    raw: ash::Device,
    // Dropped after `Drop::drop` has destroyed `raw`.
    instance: InstanceOwner,
}

impl std::ops::Deref for Device {
    type Target = ash::Device;
    fn deref(&self) -> &ash::Device {
        &self.raw
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: no object created on the device is left (each holds an Arc of it); the wait
        // makes sure no work is in flight.
        unsafe {
            let _ = self.raw.device_wait_idle();
            self.raw.destroy_device(None);
        }
    }
}

/// The device, its compute queue, and the one command buffer and fence every submission uses.
pub struct Context {
    pub(crate) device: Arc<Device>,
    pub(crate) queue: vk::Queue,
    pub(crate) pool: vk::CommandPool,
    pub(crate) cmd: vk::CommandBuffer,
    pub(crate) fence: vk::Fence,
    pub(crate) memory: vk::PhysicalDeviceMemoryProperties,
    pub info: DeviceInfo,
    pub(crate) timestamps: bool,
}

impl Context {
    /// Opens the selected device (default: the first with a compute queue, discrete GPUs first).
    pub fn new(
        library: Option<&std::path::Path>,
        selector: Option<&DeviceSelector>,
        validation: bool,
    ) -> Result<Context> {
        let entry = load_entry(library)?;
        let validation = validation && {
            let ok = validation_available(&entry);
            if !ok {
                return Err(Error::Gpu(
                    "validation requested but VK_LAYER_KHRONOS_validation is not installed \
                     (Debian/Ubuntu: apt-get install vulkan-validationlayers)"
                        .into(),
                ));
            }
            ok
        };
        let instance = create_instance(&entry, validation)?;
        // From here on, the instance is destroyed by `owner`'s drop on early return.
        let mut owner = InstanceOwner {
            _entry: entry,
            instance,
            debug: None,
        };
        let entry = &owner._entry;
        let instance = &owner.instance;
        if validation {
            let log: ValidationLog = Arc::new(Mutex::new(Vec::new()));
            let du = ash::ext::debug_utils::Instance::new(entry, instance);
            let info = vk::DebugUtilsMessengerCreateInfoEXT::default()
                .message_severity(
                    vk::DebugUtilsMessageSeverityFlagsEXT::ERROR
                        | vk::DebugUtilsMessageSeverityFlagsEXT::WARNING,
                )
                .message_type(
                    vk::DebugUtilsMessageTypeFlagsEXT::GENERAL
                        | vk::DebugUtilsMessageTypeFlagsEXT::VALIDATION
                        | vk::DebugUtilsMessageTypeFlagsEXT::PERFORMANCE,
                )
                .pfn_user_callback(Some(debug_callback))
                .user_data(Arc::as_ptr(&log) as *mut c_void);
            // SAFETY: `log` is kept alive in `debug` until the messenger is destroyed.
            let m = unsafe { du.create_debug_utils_messenger(&info, None) }
                .map_err(vk_err("vkCreateDebugUtilsMessengerEXT"))?;
            owner.debug = Some((du, m, log));
        }
        let instance = &owner.instance;
        // SAFETY: enumeration on a valid instance.
        let pds = unsafe { instance.enumerate_physical_devices() }
            .map_err(vk_err("vkEnumeratePhysicalDevices"))?;
        if pds.is_empty() {
            return Err(Error::Gpu(
                "no Vulkan device found (for software Vulkan install mesa-vulkan-drivers)".into(),
            ));
        }
        let infos: Vec<DeviceInfo> = pds
            .iter()
            .enumerate()
            .map(|(i, &pd)| describe(instance, i, pd))
            .collect();
        let chosen = match selector {
            Some(DeviceSelector::Index(i)) => infos.get(*i).cloned().ok_or_else(|| {
                Error::Gpu(format!(
                    "device {i} does not exist ({} device(s): {})",
                    infos.len(),
                    names(&infos)
                ))
            })?,
            Some(DeviceSelector::Name(n)) => infos
                .iter()
                .find(|d| d.name.to_lowercase().contains(&n.to_lowercase()))
                .cloned()
                .ok_or_else(|| {
                    Error::Gpu(format!(
                        "no device named like '{n}' (devices: {})",
                        names(&infos)
                    ))
                })?,
            None => {
                let mut order: Vec<&DeviceInfo> =
                    infos.iter().filter(|d| d.has_compute_queue).collect();
                order.sort_by_key(|d| match d.device_type.as_str() {
                    "DISCRETE_GPU" => 0,
                    "INTEGRATED_GPU" => 1,
                    _ => 2,
                });
                order
                    .first()
                    .map(|d| (*d).clone())
                    .ok_or_else(|| Error::Gpu("no Vulkan device has a compute queue".into()))?
            }
        };
        let physical = pds[chosen.index];
        // SAFETY: queries on a valid physical device.
        let (families, memory) = unsafe {
            (
                instance.get_physical_device_queue_family_properties(physical),
                instance.get_physical_device_memory_properties(physical),
            )
        };
        let queue_family = families
            .iter()
            .position(|q| q.queue_flags.contains(vk::QueueFlags::COMPUTE))
            .ok_or_else(|| Error::Gpu(format!("{}: no compute queue", chosen.name)))?
            as u32;
        let timestamps = families[queue_family as usize].timestamp_valid_bits > 0
            && chosen.timestamp_period_ns > 0.0;
        let priorities = [1.0f32];
        let queue_info = [vk::DeviceQueueCreateInfo::default()
            .queue_family_index(queue_family)
            .queue_priorities(&priorities)];
        let features = vk::PhysicalDeviceFeatures::default().shader_float64(chosen.shader_float64);
        let mut robustness = vk::PhysicalDeviceImageRobustnessFeatures::default()
            .robust_image_access(chosen.robust_image_access);
        let extensions = [IMAGE_ROBUSTNESS.as_ptr()];
        let mut dinfo = vk::DeviceCreateInfo::default()
            .queue_create_infos(&queue_info)
            .enabled_features(&features);
        if chosen.robust_image_access {
            dinfo = dinfo
                .enabled_extension_names(&extensions)
                .push_next(&mut robustness);
        }
        // SAFETY: valid physical device and create info.
        let raw = unsafe { instance.create_device(physical, &dinfo, None) }
            .map_err(vk_err(&format!("{}: vkCreateDevice", chosen.name)))?;
        // From here on, the device (then the instance) is destroyed when `device` drops.
        let device = Arc::new(Device {
            raw,
            instance: owner,
        });
        // SAFETY: the queue family was requested above.
        let queue = unsafe { device.get_device_queue(queue_family, 0) };
        // SAFETY: a live device and valid create infos; what a failing step leaves is freed
        // before the error returns (the device itself by `device`'s drop).
        let setup = (|| unsafe {
            let pool = device
                .create_command_pool(
                    &vk::CommandPoolCreateInfo::default()
                        .queue_family_index(queue_family)
                        .flags(vk::CommandPoolCreateFlags::RESET_COMMAND_BUFFER),
                    None,
                )
                .map_err(vk_err("vkCreateCommandPool"))?;
            let cmd = match device.allocate_command_buffers(
                &vk::CommandBufferAllocateInfo::default()
                    .command_pool(pool)
                    .level(vk::CommandBufferLevel::PRIMARY)
                    .command_buffer_count(1),
            ) {
                Ok(c) => c[0],
                Err(e) => {
                    device.destroy_command_pool(pool, None);
                    return Err(vk_err("vkAllocateCommandBuffers")(e));
                }
            };
            match device.create_fence(&vk::FenceCreateInfo::default(), None) {
                Ok(f) => Ok((pool, cmd, f)),
                Err(e) => {
                    device.destroy_command_pool(pool, None);
                    Err(vk_err("vkCreateFence")(e))
                }
            }
        })();
        let (pool, cmd, fence) = setup?;
        Ok(Context {
            device,
            queue,
            pool,
            cmd,
            fence,
            memory,
            info: chosen,
            timestamps,
        })
    }

    /// Validation messages so far (empty without validation).
    pub fn validation_messages(&self) -> Vec<String> {
        self.device
            .instance
            .debug
            .as_ref()
            .map(|(_, _, log)| log.lock().map(|l| l.clone()).unwrap_or_default())
            .unwrap_or_default()
    }

    pub fn validation_enabled(&self) -> bool {
        self.device.instance.debug.is_some()
    }

    /// Records commands with `record`, submits them and waits for completion.
    pub fn submit_and_wait(
        &self,
        record: impl FnOnce(&ash::Device, vk::CommandBuffer),
    ) -> Result<()> {
        let d = &self.device;
        // SAFETY: the command buffer is idle (every submission is waited for) and owned here.
        unsafe {
            d.reset_command_buffer(self.cmd, vk::CommandBufferResetFlags::empty())
                .map_err(vk_err("vkResetCommandBuffer"))?;
            d.begin_command_buffer(
                self.cmd,
                &vk::CommandBufferBeginInfo::default()
                    .flags(vk::CommandBufferUsageFlags::ONE_TIME_SUBMIT),
            )
            .map_err(vk_err("vkBeginCommandBuffer"))?;
            record(d, self.cmd);
            d.end_command_buffer(self.cmd)
                .map_err(vk_err("vkEndCommandBuffer"))?;
            let cmds = [self.cmd];
            let submit = [vk::SubmitInfo::default().command_buffers(&cmds)];
            d.reset_fences(&[self.fence])
                .map_err(vk_err("vkResetFences"))?;
            d.queue_submit(self.queue, &submit, self.fence)
                .map_err(vk_err("vkQueueSubmit"))?;
            d.wait_for_fences(&[self.fence], true, u64::MAX)
                .map_err(vk_err("vkWaitForFences"))?;
        }
        Ok(())
    }

    /// A memory type index with all of `required` (and `preferred` when possible).
    pub(crate) fn memory_type(
        &self,
        bits: u32,
        required: vk::MemoryPropertyFlags,
        preferred: vk::MemoryPropertyFlags,
    ) -> Option<u32> {
        let types = &self.memory.memory_types[..self.memory.memory_type_count as usize];
        let find = |flags: vk::MemoryPropertyFlags| {
            types
                .iter()
                .enumerate()
                .position(|(i, t)| bits & (1 << i) != 0 && t.property_flags.contains(flags))
                .map(|i| i as u32)
        };
        find(required | preferred).or_else(|| find(required))
    }
}

fn names(infos: &[DeviceInfo]) -> String {
    infos
        .iter()
        .map(|d| format!("{}: {}", d.index, d.name))
        .collect::<Vec<_>>()
        .join(", ")
}

impl Drop for Context {
    fn drop(&mut self) {
        // SAFETY: the device is idle after the wait, so the fence and the command buffer are
        // unused; the device itself goes when its last holder drops.
        unsafe {
            let _ = self.device.device_wait_idle();
            self.device.destroy_fence(self.fence, None);
            self.device.destroy_command_pool(self.pool, None);
        }
    }
}
