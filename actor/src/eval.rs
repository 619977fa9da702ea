//! `actor eval`: the policy of a run's last checkpoint on held-out world seeds, one episode each;
//! success rate and mean steps (a failure counts max steps), as the paper's table reports them.
//! Each evaluation writes `<out>/<label>.json`; the Markdown and CSV tables are remade from every
//! summary in `<out>`, so the runs of an experiment line up side by side.

use crate::env::{Environment, WorldEnv};
use crate::policy::Acting;
use crate::shaping::{Frame, MapSource, Shaping};
use anyhow::{bail, Context, Result};
use common::config::{Config, ConfigArgs, POLICY_FILE};
use common::shutdown::Shutdown;
use common::tuple::MAP_BYTES;
use indicatif::{ProgressBar, ProgressStyle};
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

/// World seeds of evaluation start here; training worlds use seeds derived from `run.seed`,
/// actor id and episode number through a multiplicative hash, so they do not meet these.
pub const HELD_OUT_SEED_BASE: u64 = 0x5EED_0000_0000;

#[derive(Debug, Clone, clap::Args)]
pub struct EvalArgs {
    /// The run to evaluate: its config.toml and checkpoint/policy.bin are read.
    #[arg(long)]
    pub run_dir: PathBuf,
    #[arg(long, default_value_t = 100)]
    pub episodes: u32,
    /// `greedy` (argmax, the paper's evaluation), `sample`, or `random` (the baseline).
    #[arg(long, default_value = "greedy")]
    pub policy: String,
    /// Row name in the table (default: the run dir's name).
    #[arg(long)]
    pub label: Option<String>,
    /// Where the summaries and tables go (default: <run dir>/eval).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// First held-out world seed (episode i uses base + i).
    #[arg(long, default_value_t = HELD_OUT_SEED_BASE)]
    pub seed_base: u64,
    /// iceoryx2 prefix of the annotator that serves this run's maps (when the run used one).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Config overrides on top of the run's config.toml.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Summary {
    pub label: String,
    pub task: String,
    pub policy: String,
    pub episodes: u32,
    pub successes: u32,
    pub success_rate: f64,
    /// Over all episodes, a failure counting as max steps.
    pub mean_steps: f64,
    pub mean_return: f64,
    /// Learner updates behind the evaluated policy (0 for the random baseline).
    pub weights_version: u64,
    pub seed_base: u64,
}

pub fn eval(args: &EvalArgs) -> Result<()> {
    let cfg = ConfigArgs {
        config: Some(args.run_dir.join("config.toml")),
        preset: None,
        overrides: args.overrides.clone(),
        run_dir: Some(args.run_dir.clone()),
        prefix: args.prefix.clone(),
    }
    .load()
    .with_context(|| format!("cannot load the config of the run in {}", args.run_dir.display()))?;
    let random = match args.policy.as_str() {
        "random" => true,
        "greedy" | "sample" => false,
        other => bail!("--policy {other:?}: expected greedy, sample or random"),
    };
    let mut acting = Acting::new(&cfg);
    acting.greedy = args.policy == "greedy";
    if !random {
        let file = cfg.run.checkpoint_dir().join(POLICY_FILE);
        let blob = std::fs::read(&file).with_context(|| format!("cannot read the policy {} (has the run checkpointed?)", file.display()))?;
        let version = updates_of(&cfg).unwrap_or(1).max(1);
        acting.load(version, &blob).with_context(|| format!("{} does not fit this config's model", file.display()))?;
    }
    let stop = Shutdown::install()?;
    let mut env = WorldEnv::new(&cfg.world)?;
    let services;
    let client: Option<Box<dyn MapSource>> = if cfg.actor.use_annotator {
        services = common::service::Services::new("eval", &cfg.service_prefix(), 1, &cfg.transport)?;
        Some(Box::new(services.affordance_client(0, env.task_index())?))
    } else {
        None
    };
    let state = std::env::temp_dir().join(format!("lsi-eval-{}.json", std::process::id()));
    let mut shaping = Shaping::new(client, state, &cfg, env.target_class());
    let mut rng = rand::rngs::StdRng::seed_from_u64(args.seed_base);
    let bar = ProgressBar::new(u64::from(args.episodes)).with_style(ProgressStyle::with_template("eval {bar:30} {pos}/{len} episodes, {msg}").expect("template"));
    let (mut successes, mut steps, mut returns) = (0u32, 0u64, 0f64);
    for i in 0..args.episodes {
        if stop.requested() {
            bail!("stopped after {i} of {} episodes; no table written", args.episodes);
        }
        env.reset(args.seed_base + u64::from(i))?;
        shaping.reset();
        let (mut reward, mut prev, mut n, mut ret) = (0f32, None, 0u32, 0f64);
        let success = loop {
            let action = if random {
                rng.random_range(0..env.num_actions())
            } else {
                let map = if cfg.actor.use_annotator {
                    let (rgb, w, h) = env.frame();
                    shaping.step(&Frame { rgb, semantic: env.semantic(), width: w, height: h }, &stop)?.map
                } else {
                    vec![0; MAP_BYTES]
                };
                acting.act(env.obs(), &map, reward, prev)?
            };
            let out = env.step(action)?;
            n += 1;
            reward = out.reward;
            ret += f64::from(out.reward);
            prev = Some(action);
            if out.done {
                break out.success;
            }
        };
        successes += u32::from(success);
        steps += u64::from(if success { n } else { env.max_steps() });
        returns += ret;
        bar.set_message(format!("{:.0} % success", 100.0 * f64::from(successes) / f64::from(i + 1)));
        bar.inc(1);
    }
    bar.finish();
    let label = args.label.clone().unwrap_or_else(|| args.run_dir.file_name().map_or("run".into(), |n| n.to_string_lossy().into_owned()));
    let e = f64::from(args.episodes.max(1));
    let summary = Summary {
        label,
        task: cfg.world.task.clone(),
        policy: args.policy.clone(),
        episodes: args.episodes,
        successes,
        success_rate: f64::from(successes) / e,
        mean_steps: steps as f64 / e,
        mean_return: returns / e,
        weights_version: if random { 0 } else { acting.version },
        seed_base: args.seed_base,
    };
    let out = args.out.clone().unwrap_or_else(|| args.run_dir.join("eval"));
    std::fs::create_dir_all(&out)?;
    common::stats::write_json(&out.join(format!("{}.json", summary.label)), &summary)?;
    println!("{}", serde_json::to_string(&summary)?);
    write_tables(&out)
}

fn updates_of(cfg: &Config) -> Option<u64> {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(cfg.run.checkpoint_dir().join("state.json")).ok()?).ok()?;
    v["updates"].as_u64()
}

/// results.md and results.csv from every summary in `dir`, sorted by task then label.
pub fn write_tables(dir: &Path) -> Result<()> {
    let mut rows: Vec<Summary> = Vec::new();
    for e in std::fs::read_dir(dir)?.flatten() {
        let p = e.path();
        if p.extension().is_some_and(|x| x == "json") {
            if let Ok(s) = common::stats::read_json::<Summary>(&p) {
                rows.push(s);
            }
        }
    }
    rows.sort_by(|a, b| (&a.task, &a.label).cmp(&(&b.task, &b.label)));
    let mut md = String::from("| task | run | policy | episodes | success % | mean steps | updates |\n|---|---|---|---|---|---|---|\n");
    let mut csv = String::from("task,run,policy,episodes,successes,success_rate,mean_steps,mean_return,updates,seed_base\n");
    for r in &rows {
        md += &format!("| {} | {} | {} | {} | {:.1} | {:.0} | {} |\n", r.task, r.label, r.policy, r.episodes, 100.0 * r.success_rate, r.mean_steps, r.weights_version);
        csv += &format!(
            "{},{},{},{},{},{:.4},{:.1},{:.4},{},{}\n",
            r.task, r.label, r.policy, r.episodes, r.successes, r.success_rate, r.mean_steps, r.mean_return, r.weights_version, r.seed_base
        );
    }
    std::fs::write(dir.join("results.md"), md)?;
    std::fs::write(dir.join("results.csv"), csv)?;
    Ok(())
}
