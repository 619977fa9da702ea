//! `learner strip`: the world model before and after a jumpy transition, as one PNG, in the spirit
//! of the paper's Figure 5. A recorded episode with a long-term tuple is filtered through the
//! checkpoint's world model up to the step t the tuple starts from; the long-term transition
//! (the jump token) then imagines the state after the jump.
//!
//! Columns: o_{t−2}, o_{t−1}, o_t, the imagined post-jump state, and the actor's zoomed o′.
//! Rows: the real frames (blank where the model alone speaks), the decoded frames, the decoded
//! affordance maps. Δ̂ of the interval predictor and the recorded Δ′ are printed as JSON.

use anyhow::{bail, Context, Result};
use common::config::Config;
use common::episode_file::{list_episodes, read_episode, EpisodeData};
use common::tuple::{flags, OBS_H, OBS_W};
use image::{imageops, Rgb, RgbImage};
use nets::rssm::jump_token;
use nets::Agent;
use std::path::Path;
use tch::{Device, Kind, Tensor};

/// Steps filtered before the jump; the last three are drawn.
const CONTEXT: usize = 8;
const SCALE: u32 = 2;

pub fn draw(cfg: &Config, out: &Path) -> Result<()> {
    tch::set_num_threads(1);
    let mut agent = Agent::new(cfg, Device::Cpu)?;
    crate::checkpoint::load_agent(&cfg.run.checkpoint_dir(), &mut agent)?;
    let episodes = cfg.run.dir.join("episodes");
    let (ep, at) = find_jump(&episodes)?;
    let steps = &ep.steps[at + 1 - CONTEXT..=at];
    let long = ep.long.iter().find(|l| l.key.step == ep.steps[at].key.step).expect("found above");
    let wm = &agent.wm;
    let _guard = tch::no_grad_guard();
    let t = steps.len() as i64;
    let post = crate::probe::filter(wm, steps);
    let last = post.index_select(&Tensor::from_slice(&[t - 1]));
    let jumped = wm.rssm.img_step(&last, &jump_token(1, Device::Cpu));
    // The posterior after the jump, had the model seen the actor's o′ (what training fits).
    let long_embed = wm.embed(
        &Tensor::from_slice(&long.obs).reshape([1, OBS_H as i64, OBS_W as i64, 3]),
        &Tensor::from_slice(&long.affordance).reshape([1, OBS_H as i64, OBS_W as i64]),
        &Tensor::from_slice(&[long.reward]),
    );
    let seen = wm.rssm.obs_step(&jumped.deter, &long_embed);
    let shown = post.index_select(&Tensor::from_slice(&[t - 3, t - 2, t - 1]));
    let feats = Tensor::cat(&[shown.feat(), jumped.feat(), seen.feat()], 0);
    let recon = wm.decoder.forward(&feats).clamp(0.0, 1.0);
    let delta_hat = wm.interval(&last.feat(), &jumped.feat()).map(|(d, _)| d.double_value(&[0]));

    let cell = OBS_W as u32 * SCALE;
    let mut png = RgbImage::from_pixel(5 * cell + 4 * 4, 3 * cell + 2 * 4, Rgb([255, 255, 255]));
    let real: Vec<Option<&[u8]>> = vec![Some(&steps[CONTEXT - 3].obs), Some(&steps[CONTEXT - 2].obs), Some(&steps[CONTEXT - 1].obs), None, Some(&long.obs)];
    for (c, frame) in real.iter().enumerate() {
        let img = match frame {
            Some(f) => RgbImage::from_raw(OBS_W as u32, OBS_H as u32, f.to_vec()).expect("64×64×3"),
            None => RgbImage::from_pixel(OBS_W as u32, OBS_H as u32, Rgb([200, 200, 200])),
        };
        paste(&mut png, &img, c as u32, 0, cell);
    }
    for c in 0..5 {
        let r = recon.get(c);
        let rgb: Vec<u8> = Vec::try_from((r.narrow(0, 0, 3).permute([1, 2, 0]) * 255.0).to_kind(Kind::Uint8).flatten(0, -1))?;
        paste(&mut png, &RgbImage::from_raw(OBS_W as u32, OBS_H as u32, rgb).expect("64×64×3"), c as u32, 1, cell);
        let m: Vec<u8> = Vec::try_from((r.get(3) * 255.0).to_kind(Kind::Uint8).flatten(0, -1))?;
        let heat = RgbImage::from_fn(OBS_W as u32, OBS_H as u32, |x, y| heat(m[(y as usize) * OBS_W + x as usize]));
        paste(&mut png, &heat, c as u32, 2, cell);
    }
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    png.save(out).with_context(|| format!("cannot write {}", out.display()))?;
    let labelled = (long.flags & flags::IS_CALCULATED != 0).then_some(long.delta);
    println!(
        "{}",
        serde_json::json!({"png": out.display().to_string(), "episode_step": ep.steps[at].key.step, "delta_hat": delta_hat, "delta_label": labelled})
    );
    Ok(())
}

fn paste(dst: &mut RgbImage, img: &RgbImage, col: u32, row: u32, cell: u32) {
    let big = imageops::resize(img, cell, cell, imageops::FilterType::Nearest);
    imageops::replace(dst, &big, i64::from(col * (cell + 4)), i64::from(row * (cell + 4)));
}

/// Dark blue → yellow, so maps read at a glance.
fn heat(v: u8) -> Rgb<u8> {
    let t = f32::from(v) / 255.0;
    Rgb([(255.0 * t) as u8, (180.0 * t + 30.0 * (1.0 - t)) as u8, (90.0 * (1.0 - t)) as u8])
}

/// The first episode on disk with a long-term tuple at least CONTEXT − 1 steps in, and its index.
fn find_jump(dir: &Path) -> Result<(EpisodeData, usize)> {
    for f in list_episodes(dir)? {
        let ep = read_episode(&f)?;
        for l in &ep.long {
            if let Some(i) = ep.steps.iter().position(|s| s.key.step == l.key.step) {
                if i + 1 >= CONTEXT {
                    return Ok((ep, i));
                }
            }
        }
    }
    bail!("no episode in {} has a long-term tuple {CONTEXT} or more steps in", dir.display())
}
