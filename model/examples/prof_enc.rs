use burn::prelude::*;
use ::cofinet::geometry::{Pyramid, PyramidSettings};
use cofinet_model::{inputs, CoFiNet, ModelConfig};
fn main() {
    let npz = "/work/shared/reference/cofinet/parity_3dmatch.npz";
    let src = ::cofinet::io::read_npz_array(npz, "input_src_points").unwrap().to_points().unwrap();
    let tgt = ::cofinet::io::read_npz_array(npz, "input_tgt_points").unwrap().to_points().unwrap();
    let p = Pyramid::build(&src, &tgt, &PyramidSettings::default());
    let dev = Device::flex();
    let m = CoFiNet::new(&ModelConfig::default(), 0, &dev);
    let pt = inputs::PyramidTensors::upload(&p, &dev);
    for _ in 0..2 {
        let n0 = pt.points[0].dims()[0];
        let mut x = Tensor::<2>::ones([n0, 1], &dev);
        for (i, b) in m.encoder.encoder_blocks.iter().enumerate() {
            let t = std::time::Instant::now();
            x = b.forward(x, &pt);
            let _ = x.clone().into_data();
            println!("block {i}: {:?}", t.elapsed());
        }
    }
}
