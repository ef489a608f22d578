//! The wgpu context: adapter choice, limits and a device with its queue.
//!
//! A real GPU is preferred (discrete, then integrated, then virtual); a software adapter
//! (lavapipe, llvmpipe) is taken only when nothing else exists. `WGPU_BACKEND` (e.g. `vulkan`,
//! `gl`) restricts the backends searched, as wgpu documents.

use std::fmt;

use wgpu::{DeviceType, Limits};

/// What can go wrong setting up the GPU.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error(
        "no wgpu adapter found{backends}; on a machine without a GPU install a software Vulkan \
         driver (Debian/Ubuntu: `apt-get install mesa-vulkan-drivers libvulkan1`) and set \
         XDG_RUNTIME_DIR, or use the CPU backend (--backend cpu)"
    )]
    NoAdapter { backends: String },
    #[error("the adapter {adapter} lacks what meshstyle needs: {missing}")]
    MissingCapability { adapter: String, missing: String },
    #[error("cannot open a device on {adapter}: {message}")]
    Device { adapter: String, message: String },
    /// Work past one of the adapter's limits, in the limit's `unit` (bytes, px, workgroups).
    #[error(
        "{what} needs {needed} {unit}, more than the adapter's {limit} of {available} {unit}: \
         use smaller renders, or the CPU backend (--backend cpu)"
    )]
    TooLarge {
        what: String,
        needed: u64,
        limit: &'static str,
        available: u64,
        unit: &'static str,
    },
    #[error("GPU readback failed: {0}")]
    Readback(String),
    /// Inputs that do not fit together (a caller's mistake, reported instead of a panic).
    #[error("mismatched inputs: {0}")]
    Mismatch(String),
}

/// A device and queue on the best available adapter.
pub struct GpuContext {
    pub device: wgpu::Device,
    pub queue: wgpu::Queue,
    pub info: wgpu::AdapterInfo,
    pub limits: Limits,
}

impl fmt::Debug for GpuContext {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "GpuContext({})", self.describe())
    }
}

/// Preference order of adapter types: real GPUs first, software last.
fn rank(device_type: DeviceType) -> u8 {
    match device_type {
        DeviceType::DiscreteGpu => 0,
        DeviceType::IntegratedGpu => 1,
        DeviceType::VirtualGpu => 2,
        DeviceType::Other => 3,
        DeviceType::Cpu => 4,
    }
}

impl GpuContext {
    /// Opens a device on the best adapter (honouring `WGPU_BACKEND`).
    pub fn new() -> Result<Self, GpuError> {
        let descriptor = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
        let backends = descriptor.backends;
        let instance = wgpu::Instance::new(descriptor);
        let mut adapters = pollster::block_on(instance.enumerate_adapters(backends));
        adapters.sort_by_key(|a| rank(a.get_info().device_type));
        let adapter = adapters
            .into_iter()
            .next()
            .ok_or_else(|| GpuError::NoAdapter {
                backends: match std::env::var("WGPU_BACKEND") {
                    Ok(value) => format!(" for WGPU_BACKEND={value}"),
                    Err(_) => String::new(),
                },
            })?;
        let info = adapter.get_info();
        let name = format!("{} ({:?}, {:?})", info.name, info.backend, info.device_type);
        let available = adapter.limits();
        let needed = Limits::downlevel_defaults();
        if available.max_storage_buffers_per_shader_stage
            < needed.max_storage_buffers_per_shader_stage
        {
            return Err(GpuError::MissingCapability {
                adapter: name,
                missing: format!(
                    "{} storage buffers per shader stage (has {})",
                    needed.max_storage_buffers_per_shader_stage,
                    available.max_storage_buffers_per_shader_stage
                ),
            });
        }
        // Ask for everything the adapter offers, so large meshes and images fit where they can.
        let limits = available.clone();
        // Native f32 atomics make the backward scatter-adds cheaper where the adapter has them.
        let required_features = adapter.features() & wgpu::Features::SHADER_FLOAT32_ATOMIC;
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("meshstyle"),
            required_features,
            required_limits: limits.clone(),
            ..Default::default()
        }))
        .map_err(|e| GpuError::Device {
            adapter: name,
            message: e.to_string(),
        })?;
        Ok(Self {
            device,
            queue,
            info,
            limits,
        })
    }

    /// The adapter in use, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, Cpu)".
    pub fn describe(&self) -> String {
        format!(
            "{} ({:?}, {:?})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }

    /// Whether the device has native f32 atomic add (`SHADER_FLOAT32_ATOMIC`).
    pub fn has_float_atomics(&self) -> bool {
        self.device
            .features()
            .contains(wgpu::Features::SHADER_FLOAT32_ATOMIC)
    }

    /// Whether the adapter is a software rasterizer (lavapipe, llvmpipe, WARP).
    pub fn is_software(&self) -> bool {
        self.info.device_type == DeviceType::Cpu
    }

    /// Checks that a storage buffer of `bytes` fits one binding.
    pub fn check_storage_size(&self, what: &str, bytes: u64) -> Result<(), GpuError> {
        let available = self.limits.max_storage_buffer_binding_size;
        if bytes > available {
            return Err(GpuError::TooLarge {
                what: what.to_string(),
                needed: bytes,
                limit: "max_storage_buffer_binding_size",
                available,
                unit: "bytes",
            });
        }
        Ok(())
    }
}
