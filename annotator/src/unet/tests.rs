use super::*;
use crate::text::tokenize;

fn tiny() -> UNetConfig {
    UNetConfig { depths: vec![1, 1, 1], heads: vec![1, 2, 4], ..UNetConfig::unit_test() }
}

fn ids(s: &str, b: i64) -> Tensor {
    Tensor::from_slice(&tokenize(s, 8)).view([1, -1]).repeat([b, 1])
}

#[test]
fn maps_have_the_input_size_and_lie_in_0_1() {
    for (pixel, smooth, stem, pos) in [(0, 0.0, 0, 0), (4, 0.0, 0, 0), (0, 1.5, 0, 0), (0, 0.0, 8, 0), (4, 0.0, 8, 0), (4, 0.0, 0, 2), (4, 0.0, 8, 2)] {
        tch::manual_seed(0);
        let cfg = UNetConfig { pixel, smooth, stem, pos, ..tiny() };
        let m = Model::new(&cfg, Device::Cpu);
        // A stem reads the frame at twice the map's side.
        let side = if stem > 0 { 64 } else { 32 };
        assert_eq!(cfg.image_side(), side);
        let x = Tensor::randint(255, [3, 3, side, side], (Kind::Uint8, Device::Cpu));
        let y = m.predict(&x, &ids("Cut a tree.", 3));
        assert_eq!(y.size(), [3, 32, 32], "pixel path {pixel}, smooth {smooth}, pos {pos}");
        assert!(y.min().double_value(&[]) > 0.0 && y.max().double_value(&[]) < 1.0, "pixel path {pixel}, smooth {smooth}");
    }
}

#[test]
fn the_exploration_head_gives_maps_of_the_input_size_and_starts_dark() {
    tch::manual_seed(0);
    let explore = Some(explore::ExploreHeadConfig::new(&common::config::AnnotatorConfig::default(), 128, 80));
    let cfg = UNetConfig { explore, ..tiny() };
    let m = Model::new(&cfg, Device::Cpu);
    let x = Tensor::randint(255, [3, 3, 32, 32], (Kind::Uint8, Device::Cpu));
    let y = m.predict(&x, &ids("Cut a tree.", 3));
    assert_eq!(y.size(), [3, 32, 32]);
    // A fresh network's target share is ≈ 0.0025 on average: a dark map, as most annotations are.
    let (lo, hi, mean) = (y.min().double_value(&[]), y.max().double_value(&[]), y.mean(Kind::Float).double_value(&[]));
    assert!(lo > 0.0 && hi < 1.0 && mean < 0.1, "range {lo}..{hi}, mean {mean}");
    // The head's geometry travels in the checkpoint's description.
    let back: UNetConfig = serde_json::from_str(&serde_json::to_string(&cfg).unwrap()).unwrap();
    assert_eq!(back, cfg);
}

#[test]
fn the_share_logits_are_what_the_exploration_head_turns_into_the_map() {
    tch::manual_seed(0);
    let explore = Some(explore::ExploreHeadConfig::new(&common::config::AnnotatorConfig::default(), 128, 80));
    let cfg = UNetConfig { explore: explore.clone(), ..tiny() };
    let m = Model::new(&cfg, Device::Cpu);
    let x = Tensor::randint(255, [2, 3, 32, 32], (Kind::Uint8, Device::Cpu));
    let f = tch::no_grad(|| m.net.forward_all(&x, &ids("Mine iron ore.", 2)));
    let (share, map) = (f.share.expect("the head's input"), f.map);
    let head = explore::ExploreHead::new(explore.as_ref().unwrap(), 32, Device::Cpu);
    let want = head.from_share(&share.view([2, -1])).view([2, 32, 32]);
    assert!(map.allclose(&want, 1e-5, 1e-5, false));
    // Without the head there is nothing to supervise.
    let plain = Model::new(&tiny(), Device::Cpu);
    assert!(tch::no_grad(|| plain.net.forward_all(&x, &ids("Mine iron ore.", 2))).share.is_none());
}

#[test]
fn the_detector_reads_every_frame_pixel_and_its_cell_means_are_the_heads_input() {
    tch::manual_seed(0);
    let explore = Some(explore::ExploreHeadConfig::new(&common::config::AnnotatorConfig::default(), 128, 80));
    let cfg = UNetConfig { explore, detector: 8, ..tiny() };
    assert_eq!(cfg.image_size(), (80, 128), "the frame at the head's size, not the U-Net's square");
    let m = Model::new(&cfg, Device::Cpu);
    let x = Tensor::randint(255, [2, 3, 80, 128], (Kind::Uint8, Device::Cpu));
    assert_eq!(m.predict(&x, &ids("Mine iron ore.", 2)).size(), [2, 32, 32]);
    let f = tch::no_grad(|| m.net.forward_all(&x, &ids("Mine iron ore.", 2)));
    let (q, pixels) = (f.share.unwrap(), f.pixels.unwrap());
    assert_eq!(pixels.size(), [2, 80, 128]);
    // 80 rows onto 32 cells: 2 or 3 rows each (y·32/80); 128 columns: 4 each.
    let rows: Vec<i64> = (0..80).filter(|y| y * 32 / 80 == 5).collect();
    let cell = pixels.sigmoid().index_select(1, &Tensor::from_slice(&rows)).narrow(2, 7 * 4, 4);
    let want = cell.mean_dim([1i64, 2].as_slice(), false, Kind::Float);
    let got = q.select(2, 7).select(1, 5);
    assert!(got.allclose(&want, 1e-5, 1e-6, false), "{got:?} against {want:?}");
    // The map is the head's arithmetic over q.
    let head = explore::ExploreHead::new(cfg.explore.as_ref().unwrap(), 32, Device::Cpu);
    assert!(f.map.allclose(&head.map_logits(&q), 1e-5, 1e-5, false));
}

/// The reference's TIA, for contrast: one text query broadcast to every token; keys and values are
/// the image tokens; no residual.
fn reference_tia(x: &Tensor, text: &Tensor) -> Tensor {
    let (b, h, w, c) = x.size4().unwrap();
    let kv = x.view([b, h * w, c]);
    let q = text.view([b, 1, c]).expand([b, h * w, c], false);
    let a = (q.matmul(&kv.transpose(1, 2)) / (c as f64).sqrt()).softmax(-1, Kind::Float);
    a.matmul(&kv).view([b, h, w, c])
}

#[test]
fn fusion_output_depends_on_where_things_are_unlike_the_reference_tia() {
    tch::manual_seed(1);
    let vs = nn::VarStore::new(Device::Cpu);
    let text = crate::text::TextEncoder::new(vs.root() / "t", 16, 8);
    let fuse = TextFusion::new(vs.root() / "f", 16, 16, 2);
    // FiLM starts at identity; give it weights as training would.
    tch::no_grad(|| {
        for (name, mut t) in vs.variables() {
            if name.contains("film") {
                t.copy_(&(Tensor::randn(t.size(), (Kind::Float, Device::Cpu)) * 0.5));
            }
        }
    });
    let x = Tensor::randn([1, 8, 8, 16], (Kind::Float, Device::Cpu));
    let (ta, tb) = (text.forward(&ids("Cut a tree.", 1)), text.forward(&ids("Obtain water.", 1)));
    // What the instruction changes, per position: spatially varying for our fusion...
    let d = fuse.forward(&x, &ta) - fuse.forward(&x, &tb);
    let spatial_std = d.std_dim([1i64, 2].as_slice(), true, false).mean(Kind::Float).double_value(&[]);
    let magnitude = d.abs().mean(Kind::Float).double_value(&[]);
    assert!(spatial_std > 0.3 * magnitude, "instruction effect is spatially flat: std {spatial_std} vs {magnitude}");
    // ...and at a position it depends on that position's own features.
    let x2 = x.copy();
    let _ = x2.narrow(1, 3, 1).narrow(2, 5, 1).fill_(2.0);
    let d2 = fuse.forward(&x2, &ta) - fuse.forward(&x2, &tb);
    let changed = (&d2 - &d).abs().sum_dim_intlist([3i64].as_slice(), false, Kind::Float);
    assert!(changed.double_value(&[0, 3, 5]) > 1e-3);
    assert!(changed.double_value(&[0, 0, 0]) < 1e-5, "one token's features leaked to another");
    // The reference's TIA output is one vector for the whole image.
    let r = reference_tia(&x, &ta.pooled);
    assert!(r.std_dim([1i64, 2].as_slice(), true, false).max().double_value(&[]) < 1e-5);
}

#[test]
fn the_paper_preset_builds_at_224() {
    let mut c = common::config::Config::load(Some("paper"), None, &[]).unwrap();
    c.annotator.unet_embed = 12; // keep the test light; the shapes are those of the paper's model
    c.annotator.unet_heads = vec![1, 2, 4, 8];
    c.annotator.text_dim = 16;
    let m = Model::new(&UNetConfig::new(&c), Device::Cpu);
    let y = m.predict(&Tensor::zeros([1, 3, 224, 224], (Kind::Uint8, Device::Cpu)), &ids("Mine iron ore.", 1));
    assert_eq!(y.size(), [1, 224, 224]);
}

#[test]
fn the_position_maps_share_of_conv1_computed_once_equals_conv1_over_the_map_beside_each_frame() {
    tch::manual_seed(3);
    let vs = nn::VarStore::new(Device::Cpu);
    let p = PixelPath::new(vs.root(), 5, 6, 4, 3, 16);
    let (images, x) = (Tensor::randn([4, 5, 16, 16], (Kind::Float, Device::Cpu)), Tensor::randn([4, 16, 16, 4], (Kind::Float, Device::Cpu)));
    let got = p.forward(&images, &x);
    // The layout the checkpoints were trained with: the map concatenated to every frame's channels.
    let input = Tensor::cat(&[&images, &p.pos.as_ref().unwrap().expand([4, -1, -1, -1], false)], 1);
    let f = p.conv2.forward(&p.conv1.forward(&input).gelu("none")).gelu("none").permute([0, 2, 3, 1]);
    let want = p.join.forward(&Tensor::cat(&[&x, &f], 3)).gelu("none");
    assert_eq!(got.size(), [4, 16, 16, 4]);
    let err = (&got - &want).abs().max().double_value(&[]);
    assert!(err < 1e-5, "max difference {err}");
}
