//! Writes tests/fixtures/green_scorer.pt, the TorchScript video-text model the `torchscript`
//! scorer is tested with (Python torch cannot run here, so it is traced from Rust, once):
//! score = 18 + 12 · (mean over clip frames 8..15 of the RGB, weighted by the instruction's word
//! rows of a table that puts every word on the green channel). Run:
//! `cargo run -p annotator --example make_scorer_fixture`.

use tch::{CModule, Kind, Tensor};

fn main() -> anyhow::Result<()> {
    let vocab = annotator::text::VOCAB;
    let table = Tensor::zeros([vocab, 3], (Kind::Float, tch::Device::Cpu));
    let _ = table.narrow(0, 1, vocab - 1).narrow(1, 1, 1).fill_(1.0);
    let frames = Tensor::rand([2, 16, 3, 10, 16], (Kind::Float, tch::Device::Cpu));
    let tokens = Tensor::from_slice(&[5i64, 9, 0, 0, 7, 0, 0, 0]).view([2, 4]);
    // Only shape-free ops, so the traced graph accepts any N, H, W and T.
    let mut f = |x: &[Tensor]| {
        let w = Tensor::embedding(&table, &x[1], -1, false, false).sum_dim_intlist([1i64].as_slice(), false, Kind::Float);
        let n = x[1].ne(0).sum_dim_intlist([1i64].as_slice(), true, Kind::Float).clamp_min(1.0);
        let later = x[0].narrow(1, 8, 8).mean_dim([1i64, 3, 4].as_slice(), false, Kind::Float);
        vec![(later * (w / n)).sum_dim_intlist([1i64].as_slice(), false, Kind::Float) * 12.0 + 18.0]
    };
    let m = CModule::create_by_tracing("GreenScorer", "forward", &[frames, tokens], &mut f)?;
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/green_scorer.pt");
    m.save(path)?;
    println!("wrote {path}");
    Ok(())
}
