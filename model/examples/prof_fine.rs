use burn::prelude::*;
fn main() {
    let dev = Device::flex();
    let s = Tensor::<3>::random([203, 64, 64], burn::tensor::Distribution::Normal(0.0, 3.0), &dev);
    let a = Tensor::<3>::random([203, 64, 32], burn::tensor::Distribution::Normal(0.0, 1.0), &dev);
    for _ in 0..2 {
        let t = std::time::Instant::now();
        let o = cofinet_model::sinkhorn::fine_log_ot(s.clone(), 100);
        let _ = o.into_data();
        println!("fine sinkhorn {:?}", t.elapsed());
        let t = std::time::Instant::now();
        let m = cofinet_model::CoFiNet::new(&cofinet_model::ModelConfig::default(), 0, &dev);
        let t1 = t.elapsed();
        let o = cofinet_model::attention::self_cross_self(&m.l_sattn1, &m.l_cattn, &m.l_sattn2, &m.l_final_proj, a.clone(), a.clone());
        let _ = o.src[3].clone().into_data();
        println!("local attention {:?}", t.elapsed() - t1);
    }
}
