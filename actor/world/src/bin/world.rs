//! Look at the world: render frames of an episode to PNG, or measure a policy's success rate.
//!
//!   world render --task log --seed 3 --steps 50 --out dir/ [--policy random|scripted]
//!   world eval --task wool --policy scripted --episodes 50

use std::path::PathBuf;
use std::str::FromStr;

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use image::{ImageBuffer, Luma, Rgb};
use world::scripted::{RandomPolicy, ScriptedPolicy};
use world::{Env, Frame, TaskKind, WorldConfig, WorldError};

#[derive(Parser)]
#[command(name = "world", about = "The built-in voxel world of LS-Imagine")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Run an episode and write RGB, false-colour semantic and depth PNGs of its frames.
    Render {
        #[arg(long, default_value = "log")]
        task: String,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long, default_value_t = 0)]
        steps: u32,
        #[arg(long, default_value = "frames")]
        out: PathBuf,
        #[arg(long, default_value = "scripted")]
        policy: String,
        /// Write every Nth frame (the last one is always written).
        #[arg(long, default_value_t = 1)]
        every: u32,
        #[arg(long, default_value_t = 256)]
        width: usize,
        #[arg(long, default_value_t = 160)]
        height: usize,
        /// Stop once the task's target class covers this share of the frame (0 = never).
        #[arg(long, default_value_t = 0.0)]
        stop_when_visible: f32,
    },
    /// Success rate of a policy over seeds 0..episodes.
    Eval {
        #[arg(long, default_value = "log")]
        task: String,
        #[arg(long, default_value = "scripted")]
        policy: String,
        #[arg(long, default_value_t = 50)]
        episodes: u64,
        /// Print each episode's outcome.
        #[arg(long)]
        verbose: bool,
    },
}

enum Policy {
    Random(RandomPolicy),
    Scripted(ScriptedPolicy),
}

impl Policy {
    fn parse(name: &str, seed: u64) -> Result<Policy, WorldError> {
        match name {
            "random" => Ok(Policy::Random(RandomPolicy::new(seed))),
            "scripted" => Ok(Policy::Scripted(ScriptedPolicy::new())),
            _ => Err(WorldError::UnknownPolicy { name: name.to_string() }),
        }
    }
    fn act(&mut self, env: &Env) -> usize {
        match self {
            Policy::Random(p) => p.act(env),
            Policy::Scripted(p) => p.act(env),
        }
    }
}

fn save_frame(f: &Frame, dir: &std::path::Path, step: u32) -> Result<()> {
    let (w, h) = (f.width as u32, f.height as u32);
    let rgb = ImageBuffer::<Rgb<u8>, _>::from_raw(w, h, f.rgb.clone()).context("rgb buffer size")?;
    rgb.save(dir.join(format!("rgb_{step:05}.png")))?;
    let sem = ImageBuffer::<Rgb<u8>, _>::from_raw(w, h, f.semantic_rgb()).context("semantic buffer size")?;
    sem.save(dir.join(format!("semantic_{step:05}.png")))?;
    let far = f.depth.iter().copied().fold(1.0f32, f32::max);
    let depth: Vec<u8> = f.depth.iter().map(|&d| (255.0 * (1.0 - d / far)) as u8).collect();
    ImageBuffer::<Luma<u8>, _>::from_raw(w, h, depth).context("depth buffer size")?.save(dir.join(format!("depth_{step:05}.png")))?;
    Ok(())
}

fn main() -> Result<()> {
    match Cli::parse().cmd {
        Cmd::Render { task, seed, steps, out, policy, every, width, height, stop_when_visible } => {
            let task = TaskKind::from_str(&task)?;
            let cfg = WorldConfig { render_width: width, render_height: height, ..Default::default() };
            let mut env = Env::new(task, cfg)?;
            let mut policy = Policy::parse(&policy, seed)?;
            env.reset(seed);
            std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
            println!("task {:?} ({}), seed {seed}, spawn {:?}", task, task.instruction(), env.agent().pos());
            save_frame(&env.obs().frame, &out, 0)?;
            for _ in 0..steps {
                let a = policy.act(&env);
                let r = env.step(a)?;
                let s = r.info.step;
                let visible = stop_when_visible > 0.0 && env.obs().frame.class_fraction(task.target_class()) >= stop_when_visible;
                if s % every.max(1) == 0 || r.done || s == steps || visible {
                    save_frame(&env.obs().frame, &out, s)?;
                }
                if visible {
                    println!("target covers {:.0}% of the frame at step {s}", 100.0 * env.obs().frame.class_fraction(task.target_class()));
                    break;
                }
                if r.done {
                    println!("done at step {s}: success {} death {} timeout {}; inventory {}", r.info.success, r.info.death, r.info.timeout, r.info.inventory);
                    break;
                }
            }
            println!("wrote frames to {}", out.display());
        }
        Cmd::Eval { task, policy, episodes, verbose } => {
            let task = TaskKind::from_str(&task)?;
            let cfg = WorldConfig { render: false, ..Default::default() };
            let mut env = Env::new(task, cfg)?;
            let (mut wins, mut steps_sum) = (0u64, 0u64);
            for seed in 0..episodes {
                env.reset(seed);
                let mut p = Policy::parse(&policy, seed)?;
                loop {
                    let r = env.step(p.act(&env))?;
                    if r.done {
                        if verbose {
                            let a = env.agent();
                            println!(
                                "seed {seed}: success {} death {} step {} pos {:?} yaw {:.0} pitch {:.0} health {} look {:?}",
                                r.info.success, r.info.death, r.info.step, a.pos(), a.yaw, a.pitch, a.health, env.look_target()
                            );
                        }
                        wins += r.info.success as u64;
                        steps_sum += r.info.step as u64;
                        break;
                    }
                }
            }
            println!(
                "{task}: {policy} succeeded {wins}/{episodes} ({:.0}%), mean episode length {:.0}",
                100.0 * wins as f64 / episodes.max(1) as f64,
                steps_sum as f64 / episodes.max(1) as f64
            );
        }
    }
    Ok(())
}
