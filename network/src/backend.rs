//! Picking the compute device at start-up: burn-wgpu when compiled in and a hardware adapter exists, else the
//! flex CPU backend, with one log line saying which and why.

use burn::tensor::Device;

/// Which device the user asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DeviceChoice {
    /// GPU if available, else CPU.
    #[default]
    Auto,
    /// The flex CPU backend.
    Cpu,
    /// burn-wgpu; an error if it is not compiled in or no adapter exists.
    Gpu,
}

impl DeviceChoice {
    /// The canonical name (`auto`, `cpu`, `gpu`), which parses back.
    pub fn name(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Cpu => "cpu",
            Self::Gpu => "gpu",
        }
    }
}

impl std::str::FromStr for DeviceChoice {
    type Err = BackendError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "auto" => Ok(Self::Auto),
            "cpu" | "flex" => Ok(Self::Cpu),
            "gpu" | "wgpu" => Ok(Self::Gpu),
            other => Err(BackendError::UnknownDevice(other.to_string())),
        }
    }
}

/// Errors while choosing a device.
#[derive(Debug, thiserror::Error)]
pub enum BackendError {
    /// The name is not one of auto, cpu, gpu.
    #[error("unknown device '{0}': use auto, cpu or gpu")]
    UnknownDevice(String),
    /// GPU asked for, but this build has no GPU backend.
    #[error("this build has no GPU backend: rebuild with `--features gpu`, or use --device cpu")]
    GpuNotCompiled,
    /// GPU asked for, but wgpu found no usable adapter.
    #[error("no GPU adapter: {0}")]
    NoAdapter(String),
}

/// The chosen device and a human-readable description of it.
#[derive(Debug, Clone)]
pub struct Selected {
    /// The burn device.
    pub device: Device,
    /// e.g. "cpu (burn-flex, 2 threads)" or "gpu (wgpu/Vulkan, NVIDIA H100 80GB HBM3)".
    pub description: String,
    gpu: bool,
}

impl Selected {
    /// Whether this is the wgpu backend.
    pub fn is_gpu(&self) -> bool {
        self.gpu
    }
}

/// Resolves a [`DeviceChoice`] to a device, logging the result. `Auto` takes a wgpu adapter only when it is
/// hardware: a software Vulkan (lavapipe, llvmpipe) is many times slower than the CPU backend, so `auto`
/// leaves it to an explicit `gpu`. The wgpu runtime is initialised once per process and shared by later calls.
pub fn select(choice: DeviceChoice) -> Result<Selected, BackendError> {
    let selected = match choice {
        DeviceChoice::Cpu => cpu(),
        DeviceChoice::Gpu => gpu()?.selected,
        // Adapters are listed on an instance of our own first, dropped at once: the runtime of a device it
        // would not use (a software Vulkan) is never started, and nothing of it stays behind in the process.
        DeviceChoice::Auto if hardware_adapter() == Some(false) => {
            tracing::info!("GPU not used: no hardware adapter (use --device gpu for a software one); the CPU backend");
            cpu()
        }
        DeviceChoice::Auto => match gpu() {
            Ok(gpu) if !gpu.software => gpu.selected,
            Ok(gpu) => {
                tracing::info!(
                    adapter = %gpu.selected.description,
                    "GPU not used: the only adapter is a software implementation (use --device gpu to force it); \
                     falling back to the CPU backend"
                );
                cpu()
            }
            Err(e) => {
                tracing::info!("GPU not used ({e}); falling back to the CPU backend");
                cpu()
            }
        },
    };
    tracing::info!(device = %selected.description, "compute device selected");
    Ok(selected)
}

fn cpu() -> Selected {
    let threads = rayon::current_num_threads();
    Selected { device: Device::flex(), description: format!("cpu (burn-flex, {threads} threads)"), gpu: false }
}

/// A wgpu adapter and whether it is a software implementation.
#[derive(Debug, Clone)]
#[cfg_attr(not(feature = "gpu"), allow(dead_code))]
struct Gpu {
    selected: Selected,
    software: bool,
}

#[cfg(feature = "gpu")]
fn gpu() -> Result<Gpu, BackendError> {
    use burn::tensor::wgpu::wgpu::DeviceType;
    use std::sync::OnceLock;
    // wgpu refuses a second initialisation of the same adapter: keep the first outcome for the process.
    static GPU: OnceLock<Result<Gpu, String>> = OnceLock::new();
    let outcome = GPU.get_or_init(|| {
        let (device, setup) = Device::wgpu_options().init_with_setup().map_err(|e| e.to_string())?;
        let info = setup.adapter.get_info();
        let software = info.device_type == DeviceType::Cpu;
        let kind = if software { ", software" } else { "" };
        let description = format!("gpu (wgpu/{:?}, {}{kind})", info.backend, info.name);
        Ok(Gpu { selected: Selected { device, description, gpu: true }, software })
    });
    outcome.clone().map_err(BackendError::NoAdapter)
}

/// Whether wgpu lists a hardware adapter, from an instance that is dropped before this returns; `None`
/// when the answer did not come at once (the full initialisation then decides).
#[cfg(feature = "gpu")]
fn hardware_adapter() -> Option<bool> {
    use burn::tensor::wgpu::wgpu;
    use std::future::Future;
    let instance = wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle());
    let mut listing = std::pin::pin!(instance.enumerate_adapters(wgpu::Backends::all()));
    let mut cx = std::task::Context::from_waker(std::task::Waker::noop());
    match listing.as_mut().poll(&mut cx) {
        std::task::Poll::Ready(adapters) => {
            Some(adapters.iter().any(|a| a.get_info().device_type != wgpu::DeviceType::Cpu))
        }
        std::task::Poll::Pending => None,
    }
}

#[cfg(not(feature = "gpu"))]
fn hardware_adapter() -> Option<bool> {
    None
}

#[cfg(not(feature = "gpu"))]
fn gpu() -> Result<Gpu, BackendError> {
    Err(BackendError::GpuNotCompiled)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_choices() {
        assert_eq!("CPU".parse::<DeviceChoice>().ok(), Some(DeviceChoice::Cpu));
        assert!("tpu".parse::<DeviceChoice>().is_err());
    }

    /// The CPU choice gives a device that computes; in a build without the GPU backend, asking for the GPU
    /// is an error that says how to get it, and auto falls back to the CPU.
    #[test]
    fn cpu_computes_and_without_the_gpu_feature_auto_falls_back() {
        use burn::tensor::Tensor;
        let cpu = select(DeviceChoice::Cpu).expect("the CPU backend is always there");
        assert!(cpu.description.starts_with("cpu (burn-flex"), "{}", cpu.description);
        let x = Tensor::<1>::from_floats([1.0, 2.0, 3.0], &cpu.device);
        assert_eq!(x.sum().into_data().try_into_vec_as::<f32>().expect("f32"), vec![6.0]);
        if cfg!(not(feature = "gpu")) {
            let e = select(DeviceChoice::Gpu).expect_err("no GPU backend in this build");
            assert!(matches!(e, BackendError::GpuNotCompiled) && e.to_string().contains("--features gpu"), "{e}");
            let auto = select(DeviceChoice::Auto).expect("auto falls back");
            assert!(auto.description.starts_with("cpu"), "{}", auto.description);
        }
    }

    /// `gpu` takes whatever wgpu adapter exists and computes on it; `auto` takes it only when it is hardware.
    #[test]
    #[cfg(feature = "gpu")]
    #[ignore = "needs a GPU adapter: .ci/run runs it on lavapipe (cargo test --workspace --features gpu -- --ignored gpu_)"]
    fn gpu_takes_any_adapter_and_auto_only_a_hardware_one() {
        use burn::tensor::Tensor;
        let gpu = select(DeviceChoice::Gpu).expect("a GPU adapter");
        assert!(gpu.is_gpu() && gpu.description.starts_with("gpu (wgpu/"), "{}", gpu.description);
        let x = Tensor::<1>::from_floats([1.0, 2.0, 3.0], &gpu.device);
        assert_eq!(x.sum().into_data().try_into_vec_as::<f32>().expect("f32"), vec![6.0]);
        let auto = select(DeviceChoice::Auto).expect("auto always selects");
        let software = gpu.description.ends_with(", software)");
        assert_eq!(auto.is_gpu(), !software, "auto on {}: {}", gpu.description, auto.description);
    }
}
