//! Training on the wgpu backend against the CPU. Ignored in a plain `cargo test`: they need a GPU adapter.
//! `.ci/run` installs lavapipe (a Vulkan device on the CPU) and runs them with
//! `cargo test --workspace --features gpu -- --ignored gpu_`.

mod common;

use burn::prelude::*;
use cofinet_network::backend::{DeviceChoice, select};
use cofinet_network::layers::{SELECT_GRADIENT_MAX, select_rows};
use cofinet_train::data::MemorySource;
use cofinet_train::trainer::Trainer;

fn gpu() -> Device {
    let selected = select(DeviceChoice::Gpu).expect("a GPU adapter (in CI: lavapipe, mesa-vulkan-drivers)");
    eprintln!("training test on {}", selected.description);
    selected.device
}

fn trainer() -> Trainer {
    let source = Box::new(MemorySource { pairs: vec![common::tiny_pair(11)] });
    Trainer::new(common::tiny_config(), source).expect("trainer")
}

/// Three Adam steps of the tiny network on one pair give the same losses on wgpu as on the CPU backend,
/// within 1e-3 relative: the forward passes differ by float32 rounding only (different summation orders),
/// and three small updates do not amplify that beyond it.
#[test]
#[ignore = "needs a GPU adapter: .ci/run runs it on lavapipe (cargo test --workspace --features gpu -- --ignored gpu_)"]
fn gpu_training_steps_give_the_cpu_losses() {
    let mut on_cpu = trainer();
    let mut on_gpu = trainer().on_device(&gpu());
    assert!(!on_gpu.device().clone().without_autodiff().eq(&Device::flex()), "the trainer moved to wgpu");
    for step in 0..3 {
        let a = on_cpu.train_step().expect("CPU step");
        let b = on_gpu.train_step().expect("GPU step");
        eprintln!("step {step}: loss CPU {:.6} GPU {:.6}", a.loss, b.loss);
        assert!(b.loss.is_finite(), "step {step}: GPU loss {}", b.loss);
        assert!(
            (a.loss - b.loss).abs() <= 1e-3 * a.loss.abs().max(1.0),
            "step {step}: CPU {} vs GPU {}",
            a.loss,
            b.loss
        );
    }
}

/// The gradient of a gather of more than [`SELECT_GRADIENT_MAX`] rows is the CPU's on wgpu: every index
/// contributes (burn-wgpu 0.22.1's own `select` drops those beyond 65,535 from its gradient).
#[test]
#[ignore = "needs a GPU adapter: .ci/run runs it on lavapipe (cargo test --workspace --features gpu -- --ignored gpu_)"]
fn gpu_gather_gradient_counts_every_index() {
    let (n, c, m) = (1000usize, 4usize, 3 * SELECT_GRADIENT_MAX + 17);
    let x: Vec<f32> = (0..n * c).map(|i| ((i * 7 % 13) as f32 - 6.0) * 0.1).collect();
    let index: Vec<i32> = (0..m).map(|i| ((i * 7919) % n) as i32).collect();
    let weight: Vec<f32> = (0..m * c).map(|i| ((i * 31 % 17) as f32 - 8.0) * 0.01).collect();
    let gradient = |device: &Device| -> Vec<f32> {
        let xt = Tensor::<2>::from_data(TensorData::new(x.clone(), [n, c]), device).require_grad();
        let it = Tensor::<1, Int>::from_data(TensorData::new(index.clone(), [m]), device);
        let wt = Tensor::<2>::from_data(TensorData::new(weight.clone(), [m, c]), device);
        let grads = (select_rows(xt.clone(), it) * wt).sum().backward();
        xt.grad(&grads).expect("gradient").into_data().try_into_vec_as::<f32>().expect("f32")
    };
    let cpu = gradient(&Device::flex().autodiff());
    let on_gpu = gradient(&gpu().autodiff());
    let worst = cpu.iter().zip(&on_gpu).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
    assert!(worst < 1e-4, "largest gradient difference {worst}");
}
