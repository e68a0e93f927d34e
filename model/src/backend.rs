//! Picking the compute device at start-up: burn-wgpu when compiled in and an adapter exists, else the flex
//! CPU backend, with one log line saying which.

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
    /// e.g. "cpu (burn-flex, 2 threads)" or "gpu (burn-wgpu)".
    pub description: String,
}

/// Resolves a [`DeviceChoice`] to a device, logging the result. Call once per process: wgpu refuses a second
/// initialisation, so clone the returned device instead.
pub fn select(choice: DeviceChoice) -> Result<Selected, BackendError> {
    let selected = match choice {
        DeviceChoice::Cpu => cpu(),
        DeviceChoice::Gpu => gpu()?,
        DeviceChoice::Auto => match gpu() {
            Ok(s) => s,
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
    Selected { device: Device::flex(), description: format!("cpu (burn-flex, {threads} threads)") }
}

#[cfg(feature = "gpu")]
fn gpu() -> Result<Selected, BackendError> {
    let device = Device::wgpu_options().init().map_err(|e| BackendError::NoAdapter(e.to_string()))?;
    Ok(Selected { device, description: "gpu (burn-wgpu)".to_string() })
}

#[cfg(not(feature = "gpu"))]
fn gpu() -> Result<Selected, BackendError> {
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
}
