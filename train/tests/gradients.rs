//! Finite differences against autodiff: through the coarse Sinkhorn + L_c, the fine Sinkhorn + L_f (input
//! scores), and through the whole network for one parameter of each stage.

mod common;

use burn::module::Param;
use burn::prelude::*;
use cofinet_network::CoFiNet;
use cofinet_network::sinkhorn::{coarse_log_ot, fine_log_ot};
use cofinet_train::augment::prepare_pair;
use cofinet_train::loss::{coarse_loss, fine_loss, scalar};
use cofinet_train::overlap::CoarseWeights;
use cofinet_train::step::{build_inputs, forward_loss};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

/// Relative agreement of a finite difference and an analytic derivative.
fn close(fd: f32, ad: f32, rel: f32) -> bool {
    (fd - ad).abs() <= rel * fd.abs().max(ad.abs()).max(1e-3)
}

/// d loss / d x_e by central differences, x perturbed in f32 on a plain device.
fn central(f: &dyn Fn(&[f32]) -> f32, x: &[f32], e: usize, eps: f32) -> f32 {
    let (mut a, mut b) = (x.to_vec(), x.to_vec());
    a[e] += eps;
    b[e] -= eps;
    (f(&a) - f(&b)) / (2.0 * eps)
}

#[test]
fn coarse_and_fine_sinkhorn_losses_match_finite_differences() {
    let dev = Device::flex();
    let ad = Device::flex().autodiff();
    // Coarse: (3, 4) scores, soft W' with slack entries.
    let (n, m) = (3, 4);
    let x: Vec<f32> = (0..n * m).map(|i| ((i * 7 % 11) as f32 - 5.0) * 0.3).collect();
    let w = CoarseWeights {
        n,
        m,
        w: (0..(n + 1) * (m + 1))
            .map(|i| if i == (n + 1) * (m + 1) - 1 { 0.0 } else { ((i * 5 % 7) as f32) / 7.0 })
            .collect(),
    };
    let coarse = |x: &[f32], d: &Device| {
        let s = Tensor::<2>::from_data(TensorData::new(x.to_vec(), [n, m]), d);
        (coarse_loss(coarse_log_ot(s.clone(), Tensor::from_data([0.5f32], d), 100), &w).expect("w"), s)
    };
    let (loss, s) = {
        let s = Tensor::<2>::from_data(TensorData::new(x.clone(), [n, m]), &ad).require_grad();
        (coarse_loss(coarse_log_ot(s.clone(), Tensor::from_data([0.5f32], &ad), 100), &w).expect("w"), s)
    };
    let grads = loss.backward();
    let g: Vec<f32> = s.grad(&grads).expect("grad").into_data().try_into_vec_as::<f32>().expect("vec");
    let f = |x: &[f32]| scalar(&coarse(x, &dev).0);
    for e in [0, 5, 11] {
        let fd = central(&f, &x, e, 1e-2);
        assert!(close(fd, g[e], 0.05), "coarse entry {e}: fd {fd} autodiff {}", g[e]);
    }
    // Fine: (2, 3, 3) scores with one muted entry, B~ with slack.
    let (kk, k) = (2, 3);
    let y: Vec<f32> = (0..kk * k * k).map(|i| if i == 2 { -1e6 } else { ((i * 3 % 8) as f32 - 4.0) * 0.4 }).collect();
    let b: Vec<f32> = (0..kk * (k + 1) * (k + 1)).map(|i| if i % 5 == 0 && i % 16 != 15 { 1.0 } else { 0.0 }).collect();
    let fine = |y: &[f32], d: &Device| {
        fine_loss(fine_log_ot(Tensor::<3>::from_data(TensorData::new(y.to_vec(), [kk, k, k]), d), 100), &b).expect("b")
    };
    let t = Tensor::<3>::from_data(TensorData::new(y.clone(), [kk, k, k]), &ad).require_grad();
    let grads = fine_loss(fine_log_ot(t.clone(), 100), &b).expect("b").backward();
    let g: Vec<f32> = t.grad(&grads).expect("grad").into_data().try_into_vec_as::<f32>().expect("vec");
    let f = |y: &[f32]| scalar(&fine(y, &dev));
    for e in [0, 7, 10, 17] {
        let fd = central(&f, &y, e, 1e-2);
        assert!(close(fd, g[e], 0.05), "fine entry {e}: fd {fd} autodiff {}", g[e]);
    }
}

#[test]
fn network_parameters_match_finite_differences() {
    let cfg = common::tiny_config();
    let pair = common::tiny_pair(3);
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let inputs = build_inputs(&prepare_pair(&pair, &cfg, &mut rng), &cfg, &mut rng).expect("inputs");
    let ad = Device::flex().autodiff();
    let model = CoFiNet::new(&cfg.model_config(), 5, &ad);
    // Autodiff gradients of the total loss.
    let l = forward_loss(&model, &inputs, &cfg, &ad).expect("loss");
    assert!(l.fine.is_some(), "the fixture must exercise the fine loss");
    let grads = l.total.backward();
    let g_bin = scalar(&model.bin_score.val().grad(&grads).expect("bin_score grad"));
    let g_bias = model
        .l_final_proj
        .bias
        .val()
        .grad(&grads)
        .expect("bias grad")
        .into_data()
        .try_into_vec_as::<f32>()
        .expect("vec")[0];
    // Finite differences on inference copies.
    let dev = Device::flex();
    let base = model.valid();
    let with = |bin: f32, bias0: f32| {
        let mut m = base.clone();
        m.bin_score = Param::from_tensor(Tensor::from_data([bin], &dev));
        let mut b: Vec<f32> = m.l_final_proj.bias.val().into_data().try_into_vec_as::<f32>().expect("vec");
        b[0] = bias0;
        let len = b.len();
        m.l_final_proj.bias = Param::from_tensor(Tensor::from_data(TensorData::new(b, [len]), &dev));
        scalar(&forward_loss(&m, &inputs, &cfg, &dev).expect("loss").total)
    };
    let bin0 = scalar(&base.bin_score.val());
    let bias0 = base.l_final_proj.bias.val().into_data().try_into_vec_as::<f32>().expect("vec")[0];
    let eps = 5e-2;
    let fd_bin = (with(bin0 + eps, bias0) - with(bin0 - eps, bias0)) / (2.0 * eps);
    let fd_bias = (with(bin0, bias0 + eps) - with(bin0, bias0 - eps)) / (2.0 * eps);
    assert!(close(fd_bin, g_bin, 0.05), "bin_score: fd {fd_bin} autodiff {g_bin}");
    assert!(close(fd_bias, g_bias, 0.1), "l_final_proj.bias[0]: fd {fd_bias} autodiff {g_bias}");
}
