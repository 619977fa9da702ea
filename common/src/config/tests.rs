use super::*;
use std::io::Write;

fn load_text(text: &str) -> Result<Config, ConfigError> {
    let mut f = tempfile::NamedTempFile::new().unwrap();
    f.write_all(text.as_bytes()).unwrap();
    Config::load(None, Some(f.path()), &[])
}

#[test]
fn every_preset_loads_and_validates() {
    for (name, _) in PRESETS {
        let c = Config::load(Some(name), None, &[]).unwrap();
        assert_eq!(&c.preset, name);
    }
    assert_eq!(Config::load(Some("tiny"), None, &[]).unwrap().replay.batch, 4);
}

#[test]
fn layers_apply_in_order() {
    let c = Config::load(Some("tiny"), None, &["replay.batch=7".into(), "world.task=wool".into()]).unwrap();
    assert_eq!(c.replay.batch, 7);
    assert_eq!(c.world.task, "wool");
    assert_eq!(c.replay.seq_len, 8, "preset value kept");
    let c = load_text("preset = \"tiny\"\n[replay]\nseq_len = 12\n").unwrap();
    assert_eq!((c.preset.as_str(), c.replay.seq_len, c.replay.batch), ("tiny", 12, 4));
}

#[test]
fn unknown_key_is_named() {
    let e = load_text("[replay]\nbatchsize = 3\n").unwrap_err().to_string();
    assert!(e.contains("batchsize") && e.contains("replay"), "{e}");
    assert!(!e.contains('\n'), "one line: {e}");
}

#[test]
fn wrong_type_names_key_and_value() {
    let e = load_text("[replay]\nbatch = \"sixteen\"\n").unwrap_err().to_string();
    assert!(e.contains("replay.batch") && e.contains("sixteen"), "{e}");
}

/// The tiny preset with `sets` over it. Refusals are tested from it: the cpu preset (the
/// default) has the exploration head and the detector on, which other options then conflict with.
fn tiny<S: AsRef<str>>(sets: &[S]) -> Result<Config, ConfigError> {
    Config::load(Some("tiny"), None, &sets.iter().map(|s| s.as_ref().to_string()).collect::<Vec<_>>())
}

/// The one-line error for `sets` over the tiny preset.
fn refused<S: AsRef<str>>(sets: &[S]) -> String {
    tiny(sets).unwrap_err().to_string()
}

#[test]
fn impossible_values_are_refused() {
    let e = refused(&["replay.batch=0"]);
    assert!(e.contains("replay.batch = 0") && e.contains("between"), "{e}");
    let e = refused(&["world.task=\"diamonds\""]);
    assert!(e.contains("world.task") && e.contains("diamonds") && e.contains("wool"), "{e}");
    let e = Config::load(Some("huge"), None, &[]).unwrap_err().to_string();
    assert!(e.contains("huge") && e.contains("tiny"), "{e}");
    let e = refused(&["annotator.collect_face_target=1.5"]);
    assert!(e.contains("annotator.collect_face_target") && e.contains("1.5") && e.contains("[0, 1]"), "{e}");
    let e = refused(&["annotator.train_zoom=0.95"]);
    assert!(e.contains("annotator.train_zoom") && e.contains("0.95") && e.contains("[0, 0.9]"), "{e}");
    let e = refused(&["annotator.unet_smooth=-1"]);
    assert!(e.contains("annotator.unet_smooth") && e.contains("-1") && e.contains("[0, 8]"), "{e}");
    let e = refused(&["annotator.train_peak_from=1"]);
    assert!(e.contains("annotator.train_peak_from") && e.contains("[0, 0.95]"), "{e}");
    let e = refused(&["annotator.unet_stem=300"]);
    assert!(e.contains("annotator.unet_stem") && e.contains("300"), "{e}");
    let e = refused(&["annotator.unet_pixel=300"]);
    assert!(e.contains("annotator.unet_pixel") && e.contains("300"), "{e}");
    let e = refused(&["annotator.unet_pos=8"]);
    assert!(e.contains("annotator.unet_pos") && e.contains("unet_pixel"), "{e}");
    tiny(&["annotator.unet_pos=8", "annotator.unet_pixel=8"]).unwrap();
    let e = refused(&["annotator.fine_top_k=4", "annotator.fine_window_frac=0"]);
    assert!(e.contains("annotator.fine_top_k = 4") && e.contains("fine_window_frac"), "{e}");
    let e = refused(&["annotator.fine_top_k=82"]);
    assert!(e.contains("annotator.fine_top_k = 82") && e.contains("81"), "{e}");
    // The cpu preset has the exploration head, so zoom crops are refused there.
    let e = Config::load(Some("cpu"), None, &["annotator.train_zoom=0.3".into()]).unwrap_err().to_string();
    assert!(e.contains("annotator.unet_explore") && e.contains("train_zoom"), "{e}");
    let e = refused(&["annotator.unet_explore=true", "annotator.train_zoom=0.3"]);
    assert!(e.contains("annotator.unet_explore") && e.contains("train_zoom"), "{e}");
    tiny(&["annotator.unet_explore=true", "annotator.train_zoom=0"]).unwrap();
    let e = refused(&["annotator.train_share_loss=1"]);
    assert!(e.contains("annotator.train_share_loss = 1") && e.contains("unet_explore"), "{e}");
    let explore = |extra: &str| vec!["annotator.unet_explore=true".to_string(), "annotator.train_zoom=0".into(), extra.into()];
    let e = refused(&explore("annotator.train_share_loss=-1"));
    assert!(e.contains("annotator.train_share_loss = -1") && e.contains("[0, 100]"), "{e}");
    tiny(&explore("annotator.train_share_loss=1")).unwrap();
    let e = refused(&["annotator.unet_detector=16"]);
    assert!(e.contains("annotator.unet_detector = 16") && e.contains("unet_explore"), "{e}");
    tiny(&explore("annotator.unet_detector=16")).unwrap();
    let e = refused(&explore("annotator.unet_detector_gate=true"));
    assert!(e.contains("annotator.unet_detector_gate = true") && e.contains("unet_detector > 0"), "{e}");
    for k in ["4", "33"] {
        let e = refused(&explore(&format!("annotator.unet_detector_context={k}")));
        assert!(e.contains(&format!("annotator.unet_detector_context = {k}")) && e.contains("odd"), "{e}");
    }
    let e = refused(&explore("annotator.unet_detector_context=5"));
    assert!(e.contains("unet_detector > 0"), "{e}");
    for v in ["0.5", "5", "nan"] {
        let mut pw = explore("annotator.unet_detector=16");
        pw.push(format!("annotator.unet_detector_power={v}"));
        let e = refused(&pw);
        assert!(e.contains("annotator.unet_detector_power") && e.contains("[1, 4]"), "{e}");
    }
    let e = refused(&explore("annotator.unet_detector_power=2"));
    assert!(e.contains("unet_detector > 0"), "{e}");
    for v in ["3", "7"] {
        let e = refused(&[format!("annotator.unet_detector_bits={v}")]);
        assert!(e.contains(&format!("annotator.unet_detector_bits = {v}")) && e.contains("4 to 6"), "{e}");
    }
    let mut ctx = explore("annotator.unet_detector=16");
    ctx.push("annotator.unet_detector_context=5".into());
    tiny(&ctx).unwrap();
    let e = refused(&["annotator.unet_stem_layers=0"]);
    assert!(e.contains("annotator.unet_stem_layers = 0") && e.contains("1 to 3"), "{e}");
    let e = refused(&["nonsense"]);
    assert!(e.contains("section.key=value"), "{e}");
    let e = refused(&["replay.reward_share=1.5"]);
    assert!(e.contains("replay.reward_share = 1.5") && e.contains("[0, 1]"), "{e}");
    let both = ["actor.terminal_on_success=true", "actor.extend_past_done=true"];
    let e = refused(&both);
    assert!(e.contains("actor.terminal_on_success") && e.contains("extend_past_done"), "{e}");
}

#[test]
fn round_trips_through_toml() {
    let c = Config::load(Some("tiny"), None, &[]).unwrap();
    let back: Config = toml::from_str(&c.to_toml()).unwrap();
    assert_eq!(c, back);
}

#[test]
fn annotator_fingerprint_follows_what_shapes_the_u_net_only() {
    // From the tiny preset, which has none of the options on (the cpu preset has the detector).
    let fp = |sets: &[&str]| {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        Config::load(Some("tiny"), None, &sets).unwrap().annotator_fingerprint()
    };
    let base = fp(&[]);
    assert_eq!(base, fp(&[]), "the same settings give the same hash");
    for changed in ["annotator.epochs=5", "annotator.grid=7", "world.task=\"wool\"", "world.size_x=128", "annotator.unet_embed=32", "annotator.train_zoom=0.1", "annotator.unet_pixel=8", "annotator.unet_smooth=1.5", "annotator.unet_stem=16", "annotator.train_peak_from=0.8", "annotator.fine_top_k=4"] {
        assert_ne!(base, fp(&[changed]), "{changed} must change the hash");
    }
    assert_ne!(fp(&["annotator.unet_pixel=8"]), fp(&["annotator.unet_pixel=8", "annotator.unet_pos=4"]), "unet_pos must change the hash");
    assert_ne!(fp(&["annotator.train_zoom=0"]), fp(&["annotator.train_zoom=0", "annotator.unet_explore=true"]), "unet_explore must change the hash");
    let explore = ["annotator.train_zoom=0", "annotator.unet_explore=true"];
    assert_ne!(fp(&explore), fp(&[explore[0], explore[1], "annotator.train_share_loss=1"]), "train_share_loss must change the hash");
    // Left out of the TOML at their defaults, so that adding the keys kept every earlier hash.
    let toml = Config::load(Some("tiny"), None, &[]).unwrap().to_toml();
    for key in ["fine_top_k", "unet_explore", "train_share_loss", "unet_detector", "unet_detector_gate", "unet_detector_context", "unet_detector_power", "unet_detector_bits", "unet_stem_layers"] {
        assert!(!toml.contains(key), "{key} in {toml}");
    }
    for same in ["annotator.serve_workers=1", "annotator.torch_threads=2", "annotator.strip_frames=2", "actor.count=4", "model.deter=128"] {
        assert_eq!(base, fp(&[same]), "{same} must not change the hash");
    }
}
