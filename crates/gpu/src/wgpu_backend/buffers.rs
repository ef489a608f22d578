//! Buffer helpers shared by the wgpu kernels: uploads and blocking readbacks.

use wgpu::util::DeviceExt;

use crate::context::{GpuContext, GpuError};

/// A read-only storage buffer holding `words` (f32 bits or u32); an empty slice becomes one
/// zero word, since empty bindings are invalid.
pub fn storage(context: &GpuContext, label: &str, words: &[u32]) -> Result<wgpu::Buffer, GpuError> {
    context.check_storage_size(label, (words.len() * 4) as u64)?;
    let contents: &[u32] = if words.is_empty() { &[0] } else { words };
    Ok(context
        .device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(contents),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        }))
}

/// The bits of `values`, for [`storage`].
pub fn float_words(values: &[f32]) -> Vec<u32> {
    values.iter().map(|v| v.to_bits()).collect()
}

/// A uniform buffer holding `value`, one of the [`super::uniforms`] structs.
pub fn uniform<T: bytemuck::Pod>(context: &GpuContext, label: &str, value: &T) -> wgpu::Buffer {
    context
        .device
        .create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::bytes_of(value),
            usage: wgpu::BufferUsages::UNIFORM,
        })
}

/// A zeroed read-write storage buffer of `words` 32-bit words.
pub fn output(context: &GpuContext, label: &str, words: usize) -> Result<wgpu::Buffer, GpuError> {
    context.check_storage_size(label, (words * 4) as u64)?;
    Ok(context.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: (words.max(1) * 4) as u64,
        usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
        mapped_at_creation: false,
    }))
}

/// A buffer the CPU can map to read `bytes`.
pub fn readback(context: &GpuContext, label: &str, bytes: u64) -> wgpu::Buffer {
    context.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some(label),
        size: bytes.max(4),
        usage: wgpu::BufferUsages::COPY_DST | wgpu::BufferUsages::MAP_READ,
        mapped_at_creation: false,
    })
}

/// Waits for the queue, maps `buffer` and returns `rows` rows of `row_words` 32-bit words each,
/// the rows starting `row_bytes` apart (texture copies pad rows to 256 bytes).
pub fn read_words(
    context: &GpuContext,
    buffer: &wgpu::Buffer,
    rows: usize,
    row_words: usize,
    row_bytes: usize,
) -> Result<Vec<u32>, GpuError> {
    let slice = buffer.slice(..);
    let (sender, receiver) = std::sync::mpsc::channel();
    slice.map_async(wgpu::MapMode::Read, move |result| {
        let _ = sender.send(result);
    });
    context
        .device
        .poll(wgpu::PollType::Wait {
            submission_index: None,
            timeout: None,
        })
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    receiver
        .recv()
        .map_err(|e| GpuError::Readback(e.to_string()))?
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    let data = slice
        .get_mapped_range()
        .map_err(|e| GpuError::Readback(e.to_string()))?;
    let mut out = Vec::with_capacity(rows * row_words);
    for row in 0..rows {
        let start = row * row_bytes;
        let words = data[start..start + row_words * 4].chunks_exact(4);
        out.extend(words.map(|w| u32::from_le_bytes([w[0], w[1], w[2], w[3]])));
    }
    drop(data);
    buffer.unmap();
    Ok(out)
}

/// Copies `source` to a mappable buffer, submits `encoder` and reads the words back.
pub fn fetch(
    context: &GpuContext,
    encoder: wgpu::CommandEncoder,
    source: &wgpu::Buffer,
    words: usize,
) -> Result<Vec<u32>, GpuError> {
    let [fetched] = fetch_each(context, encoder, [(source, words)])?;
    Ok(fetched)
}

/// [`fetch`] of several buffers (each with its word count) after one submission of `encoder`:
/// one wait for the queue, not one per buffer.
pub fn fetch_each<const N: usize>(
    context: &GpuContext,
    mut encoder: wgpu::CommandEncoder,
    sources: [(&wgpu::Buffer, usize); N],
) -> Result<[Vec<u32>; N], GpuError> {
    let targets = sources.map(|(source, words)| {
        let bytes = (words * 4) as u64;
        let target = readback(context, "readback", bytes);
        encoder.copy_buffer_to_buffer(source, 0, &target, 0, bytes);
        (target, words)
    });
    context.queue.submit([encoder.finish()]);
    let fetched = (targets.iter())
        .map(|(target, words)| read_words(context, target, 1, *words, words * 4))
        .collect::<Result<Vec<_>, GpuError>>()?;
    Ok(fetched.try_into().expect("one per source"))
}

/// [`fetch`] as floats.
pub fn fetch_floats(
    context: &GpuContext,
    encoder: wgpu::CommandEncoder,
    source: &wgpu::Buffer,
    count: usize,
) -> Result<Vec<f32>, GpuError> {
    Ok(fetch(context, encoder, source, count)?
        .into_iter()
        .map(f32::from_bits)
        .collect())
}

/// Workgroups for `count` elements in groups of 256, as a 2-D grid (x at most 65535) and the x
/// extent the kernel needs to rebuild the linear index.
pub fn linear_groups(count: usize) -> ([u32; 3], u32) {
    let groups = count.div_ceil(256).max(1) as u32;
    let x = groups.min(65_535);
    ([x, groups.div_ceil(x), 1], x)
}

/// A compute kernel compiled from WGSL parts joined in order, with its layout derived from the
/// shader.
pub struct Kernel {
    pipeline: wgpu::ComputePipeline,
    label: String,
}

impl Kernel {
    /// Compiles `entry` of the concatenated `parts` (common.wgsl first, then the kernel's files).
    pub fn new(context: &GpuContext, label: &str, parts: &[&str], entry: &str) -> Self {
        let module = context
            .device
            .create_shader_module(wgpu::ShaderModuleDescriptor {
                label: Some(label),
                source: wgpu::ShaderSource::Wgsl(parts.join("\n").into()),
            });
        let pipeline = context
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some(label),
                layout: None,
                module: &module,
                entry_point: Some(entry),
                compilation_options: Default::default(),
                cache: None,
            });
        Self {
            pipeline,
            label: label.to_string(),
        }
    }

    /// Records one dispatch over a `size`×`size` image in 8×8 workgroups, with `(binding,
    /// buffer)` pairs of group 0 (only the bindings the entry point uses: the layout is derived
    /// from the shader).
    pub fn dispatch_image(
        &self,
        context: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        bindings: &[(u32, &wgpu::Buffer)],
        size: u32,
    ) -> Result<(), GpuError> {
        let groups = size.div_ceil(8);
        self.dispatch(context, encoder, bindings, [groups, groups, 1])
    }

    /// Records one dispatch of `groups` workgroups with `(binding, buffer)` pairs of group 0;
    /// an error where a count exceeds the adapter's `max_compute_workgroups_per_dimension`
    /// (wgpu would panic).
    pub fn dispatch(
        &self,
        context: &GpuContext,
        encoder: &mut wgpu::CommandEncoder,
        bindings: &[(u32, &wgpu::Buffer)],
        groups: [u32; 3],
    ) -> Result<(), GpuError> {
        let available = context.limits.max_compute_workgroups_per_dimension;
        if let Some(&needed) = groups.iter().find(|&&g| g > available) {
            return Err(GpuError::TooLarge {
                what: format!("the {} kernel's dispatch {groups:?}", self.label),
                needed: needed.into(),
                limit: "max_compute_workgroups_per_dimension",
                available: available.into(),
                unit: "workgroups along one axis",
            });
        }
        let layout = self.pipeline.get_bind_group_layout(0);
        let entries: Vec<wgpu::BindGroupEntry> = bindings
            .iter()
            .map(|&(binding, buffer)| wgpu::BindGroupEntry {
                binding,
                resource: buffer.as_entire_binding(),
            })
            .collect();
        let bind_group = context
            .device
            .create_bind_group(&wgpu::BindGroupDescriptor {
                label: None,
                layout: &layout,
                entries: &entries,
            });
        let mut pass = encoder.begin_compute_pass(&Default::default());
        pass.set_pipeline(&self.pipeline);
        pass.set_bind_group(0, &bind_group, &[]);
        pass.dispatch_workgroups(groups[0], groups[1], groups[2]);
        Ok(())
    }
}
