//! The device: adapter, queue and every compute pipeline, created once. wgpu reports most
//! failures asynchronously (uncaptured errors, device loss); they are collected here and turned
//! into a [`GpuError`] at the next check instead of the default panic.

use std::borrow::Cow;
use std::sync::{Arc, Mutex};
use wgpu::util::DeviceExt;

#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum GpuError {
    #[error("no GPU adapter found (backends {0}); set WGPU_BACKEND or install a Vulkan driver")]
    NoAdapter(String),
    #[error("GPU {adapter}: could not open the device: {why}")]
    Device { adapter: String, why: String },
    #[error("GPU device lost: {0}")]
    Lost(String),
    #[error("GPU error: {0}")]
    Failed(String),
    #[error("the GPU path does not support this: {0}")]
    Unsupported(String),
}

/// The kernels, one compute pipeline each.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kernel {
    Input,
    Conv,
    Pointwise,
    Depthwise,
    MaxPool2,
    PoolInto,
    CopyInto,
    UpsampleInto,
    Standardise,
    Head,
    Pixels,
}

const KERNELS: [(Kernel, &str, &str); 11] = [
    (Kernel::Input, include_str!("shaders/input.wgsl"), "main"),
    (Kernel::Conv, include_str!("shaders/conv.wgsl"), "main"),
    (Kernel::Pointwise, include_str!("shaders/pointwise.wgsl"), "main"),
    (Kernel::Depthwise, include_str!("shaders/depthwise.wgsl"), "main"),
    (Kernel::MaxPool2, include_str!("shaders/maxpool2.wgsl"), "main"),
    (Kernel::PoolInto, include_str!("shaders/hypercolumn.wgsl"), "pool_into"),
    (Kernel::CopyInto, include_str!("shaders/hypercolumn.wgsl"), "copy_into"),
    (Kernel::UpsampleInto, include_str!("shaders/hypercolumn.wgsl"), "upsample_into"),
    (Kernel::Standardise, include_str!("shaders/standardise.wgsl"), "main"),
    (Kernel::Head, include_str!("shaders/head.wgsl"), "main"),
    (Kernel::Pixels, include_str!("shaders/pixels.wgsl"), "main"),
];

/// Threads per workgroup of every kernel (all one-dimensional).
pub const GROUP: u32 = 64;

/// One recorded dispatch: its pipeline, its bindings (uniform parameters included) and size.
pub struct Step {
    pub kernel: Kernel,
    pub bind: wgpu::BindGroup,
    pub groups: (u32, u32),
}

pub struct Gpu {
    pub(crate) device: wgpu::Device,
    pub(crate) queue: wgpu::Queue,
    info: wgpu::AdapterInfo,
    pipelines: Vec<wgpu::ComputePipeline>,
    /// Errors wgpu raised outside any scope, and the reason the device was lost, if it was.
    errors: Arc<Mutex<Vec<String>>>,
    lost: Arc<Mutex<Option<String>>>,
}

/// Whether an adapter is a real GPU, not a software rasteriser (lavapipe / llvmpipe, WARP).
pub fn is_hardware(info: &wgpu::AdapterInfo) -> bool {
    info.device_type != wgpu::DeviceType::Cpu
}

impl Gpu {
    /// The best adapter of `backends` (a discrete GPU before an integrated one before a software
    /// one); `WGPU_BACKEND` (vulkan, metal, dx12) overrides `backends` when set.
    pub fn new(backends: wgpu::Backends) -> Result<Gpu, GpuError> {
        let backends = wgpu::Backends::from_env().unwrap_or(backends);
        let instance = wgpu::Instance::new(&wgpu::InstanceDescriptor { backends, ..Default::default() });
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::HighPerformance,
            force_fallback_adapter: false,
            compatible_surface: None,
        }))
        .map_err(|_| GpuError::NoAdapter(format!("{backends:?}")))?;
        Gpu::for_adapter(adapter)
    }

    /// The device of one particular adapter (the benchmark measures each it finds).
    pub fn for_adapter(adapter: wgpu::Adapter) -> Result<Gpu, GpuError> {
        let info = adapter.get_info();
        let limits = adapter.limits();
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("terrain_gpu"),
            required_features: wgpu::Features::empty(),
            // The adapter's own limits: activations of a 640x480 frame need storage
            // bindings of ~30 MB, and larger frames more than the 128 MB default.
            required_limits: limits,
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuError::Device { adapter: info.name.clone(), why: e.to_string() })?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        let lost = Arc::new(Mutex::new(None));
        let e = errors.clone();
        device.on_uncaptured_error(Box::new(move |err| e.lock().unwrap().push(err.to_string())));
        let l = lost.clone();
        device.set_device_lost_callback(move |reason, msg| {
            *l.lock().unwrap() = Some(if msg.is_empty() { format!("{reason:?}") } else { format!("{reason:?}: {msg}") })
        });
        let pipelines = KERNELS
            .iter()
            .map(|(k, src, entry)| {
                let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
                    label: Some(&format!("{k:?}")),
                    source: wgpu::ShaderSource::Wgsl(Cow::Borrowed(src)),
                });
                device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                    label: Some(&format!("{k:?}")),
                    layout: None,
                    module: &module,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    cache: None,
                })
            })
            .collect();
        let gpu = Gpu { device, queue, info, pipelines, errors, lost };
        gpu.check()?;
        Ok(gpu)
    }

    pub fn adapter(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// "NVIDIA GeForce RTX 3060 (DiscreteGpu, Vulkan, driver 550.54)".
    pub fn describe(&self) -> String {
        let i = &self.info;
        format!("{} ({:?}, {:?}, driver {} {})", i.name, i.device_type, i.backend, i.driver, i.driver_info)
            .replace("  ", " ")
            .replace(" )", ")")
    }

    pub(crate) fn pipeline(&self, k: Kernel) -> &wgpu::ComputePipeline {
        &self.pipelines[KERNELS.iter().position(|(kk, _, _)| *kk == k).expect("every kernel has a pipeline")]
    }

    /// The first error wgpu raised since the last check, or the loss of the device.
    pub fn check(&self) -> Result<(), GpuError> {
        if let Some(why) = self.lost.lock().unwrap().clone() {
            return Err(GpuError::Lost(why));
        }
        let mut errors = self.errors.lock().unwrap();
        if let Some(first) = errors.first().cloned() {
            let n = errors.len();
            errors.clear();
            return Err(GpuError::Failed(if n > 1 { format!("{first} (and {} more)", n - 1) } else { first }));
        }
        Ok(())
    }

    /// Destroys the device, as a driver reset or an unplugged eGPU would: later work fails with
    /// [`GpuError::Lost`] or [`GpuError::Failed`]. For testing the fallback.
    pub fn lose_device(&self) {
        self.device.destroy();
    }

    pub(crate) fn storage(&self, label: &str, bytes: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some(label),
            size: bytes.max(4).next_multiple_of(4),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    pub(crate) fn floats(&self, label: &str, data: &[f32]) -> wgpu::Buffer {
        let data: &[f32] = if data.is_empty() { &[0.0] } else { data };
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(data),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        })
    }

    pub(crate) fn words(&self, label: &str, data: &[u32]) -> wgpu::Buffer {
        let data: &[u32] = if data.is_empty() { &[0] } else { data };
        self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some(label),
            contents: bytemuck::cast_slice(data),
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
        })
    }

    pub(crate) fn staging(&self, bytes: u64) -> wgpu::Buffer {
        self.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("download"),
            size: bytes.max(4).next_multiple_of(4),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        })
    }

    /// A dispatch of `kernel` with its uniform parameters (u32 words; f32s as their bits) at
    /// binding 0 and `buffers` at bindings 1, 2, … in order, sized for `threads` invocations
    /// of a one-dimensional kernel.
    pub(crate) fn step(&self, kernel: Kernel, params: &[u32], buffers: &[&wgpu::Buffer], threads: u64) -> Step {
        let groups = threads.div_ceil(GROUP as u64).max(1);
        // Past 65 535 workgroups in x (the WebGPU limit) the rest go in y; kernels index
        // gid.x + gid.y · (workgroups in x · GROUP) and return past the end.
        let gx = groups.min(32_768);
        let groups = (gx as u32, groups.div_ceil(gx) as u32);
        let mut words = params.to_vec();
        words.resize(params.len().next_multiple_of(4), 0);
        let uniform = self.device.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("params"),
            contents: bytemuck::cast_slice(&words),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let mut entries = vec![wgpu::BindGroupEntry { binding: 0, resource: uniform.as_entire_binding() }];
        entries.extend(
            buffers
                .iter()
                .enumerate()
                .map(|(i, b)| wgpu::BindGroupEntry { binding: i as u32 + 1, resource: b.as_entire_binding() }),
        );
        let bind = self.device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some(&format!("{kernel:?}")),
            layout: &self.pipeline(kernel).get_bind_group_layout(0),
            entries: &entries,
        });
        Step { kernel, bind, groups }
    }

    /// Wall time of each of `steps` run alone (submitted one by one and waited for), summed per
    /// kernel: where a frame's time goes, for the benchmark.
    pub(crate) fn profile(&self, frame: &wgpu::Buffer, upload: &[u8], steps: &[&Step]) -> Vec<(Kernel, f64)> {
        let mut padded = upload.to_vec();
        padded.resize(upload.len().next_multiple_of(4), 0);
        self.queue.write_buffer(frame, 0, &padded);
        let _ = self.device.poll(wgpu::PollType::Wait);
        let mut out: Vec<(Kernel, f64)> = Vec::new();
        for s in steps {
            let t0 = std::time::Instant::now();
            let mut enc =
                self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("profile") });
            {
                let mut pass =
                    enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: None, timestamp_writes: None });
                pass.set_pipeline(self.pipeline(s.kernel));
                pass.set_bind_group(0, &s.bind, &[]);
                pass.dispatch_workgroups(s.groups.0, s.groups.1, 1);
            }
            self.queue.submit([enc.finish()]);
            let _ = self.device.poll(wgpu::PollType::Wait);
            let ms = t0.elapsed().as_secs_f64() * 1e3;
            match out.iter_mut().find(|(k, _)| *k == s.kernel) {
                Some((_, t)) => *t += ms,
                None => out.push((s.kernel, ms)),
            }
        }
        out
    }

    /// Uploads `upload` into `frame`, runs `steps` in one pass, copies each `(buffer, bytes)` of
    /// `results` one after another into `staging` and reads it back: one upload, one download.
    pub(crate) fn run(
        &self,
        frame: &wgpu::Buffer,
        upload: &[u8],
        steps: &[&Step],
        results: &[(&wgpu::Buffer, u64)],
        staging: &wgpu::Buffer,
    ) -> Result<Vec<f32>, GpuError> {
        self.check()?;
        self.device.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let mut padded = upload.to_vec();
        padded.resize(upload.len().next_multiple_of(4), 0);
        self.queue.write_buffer(frame, 0, &padded);
        let mut enc = self.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        {
            let mut pass =
                enc.begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("dense"), timestamp_writes: None });
            for s in steps {
                pass.set_pipeline(self.pipeline(s.kernel));
                pass.set_bind_group(0, &s.bind, &[]);
                pass.dispatch_workgroups(s.groups.0, s.groups.1, 1);
            }
        }
        let mut at = 0;
        for (buf, bytes) in results {
            enc.copy_buffer_to_buffer(buf, 0, staging, at, *bytes);
            at += bytes;
        }
        self.queue.submit([enc.finish()]);
        let slice = staging.slice(..at);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        let _ = self.device.poll(wgpu::PollType::Wait);
        let mapped = rx.recv().map_err(|_| GpuError::Lost("the download never completed".into()));
        let validation = pollster::block_on(self.device.pop_error_scope());
        let memory = pollster::block_on(self.device.pop_error_scope());
        self.check()?;
        if let Some(e) = validation.or(memory) {
            return Err(GpuError::Failed(e.to_string()));
        }
        mapped?.map_err(|e| GpuError::Failed(format!("download: {e}")))?;
        let out = bytemuck::cast_slice::<u8, f32>(&slice.get_mapped_range()).to_vec();
        staging.unmap();
        Ok(out)
    }
}
