//! `actor eval`: the policy of a run's last checkpoint on held-out world seeds, one episode each;
//! success rate and mean steps (a failure counts max steps), as the paper's table reports them.
//! Each evaluation writes `<out>/<label>.json`; the Markdown and CSV tables are remade from every
//! summary in `<out>`, so the runs of an experiment line up side by side.
//! With `--shards K` K processes share the episodes (shard i takes every K-th from i; every
//! episode is seeded by its index, so the episodes are those of one process) and
//! `actor eval-merge` sums their partial summaries.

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
    /// This process's share of the episodes: those with index ≡ shard (mod shards).
    #[arg(long, default_value_t = 0)]
    pub shard: u32,
    /// Processes sharing the episodes. With more than one, each writes a partial summary under
    /// `<out>/shards/` and `actor eval-merge` makes the table.
    #[arg(long, default_value_t = 1)]
    pub shards: u32,
    /// Config overrides on top of the run's config.toml.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub overrides: Vec<String>,
}

#[derive(Debug, Clone, clap::Args)]
pub struct MergeArgs {
    /// The `--out` the shards wrote to.
    #[arg(long)]
    pub out: PathBuf,
    #[arg(long)]
    pub label: String,
    #[arg(long)]
    pub shards: u32,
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
    if args.shards == 0 || args.shard >= args.shards {
        bail!("--shard {} --shards {}: the shard must be below the number of shards (≥ 1)", args.shard, args.shards);
    }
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
        services = common::service::Services::new(&format!("eval-{}", args.shard), &cfg.service_prefix(), cfg.actor.count.max(args.shards as usize), &cfg.transport)?;
        Some(Box::new(services.affordance_client(args.shard, env.task_index())?))
    } else {
        None
    };
    let state = std::env::temp_dir().join(format!("lsi-eval-{}.json", std::process::id()));
    let mut shaping = Shaping::new(client, state, &cfg, env.target_class());
    let mine: Vec<u32> = (args.shard..args.episodes).step_by(args.shards as usize).collect();
    let bar = ProgressBar::new(mine.len() as u64).with_style(ProgressStyle::with_template("eval {bar:30} {pos}/{len} episodes, {msg}").expect("template"));
    let (mut successes, mut steps, mut returns) = (0u32, 0u64, 0f64);
    for (done, &i) in mine.iter().enumerate() {
        if stop.requested() {
            bail!("stopped after {done} of {} episodes; no table written", mine.len());
        }
        // Every draw of an episode is seeded by its index, so sharding changes no episode.
        let seed = args.seed_base + u64::from(i);
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        tch::manual_seed(seed as i64);
        env.reset(seed)?;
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
        bar.set_message(format!("{:.0} % success", 100.0 * f64::from(successes) / (done + 1) as f64));
        bar.inc(1);
    }
    bar.finish();
    let label = args.label.clone().unwrap_or_else(|| args.run_dir.file_name().map_or("run".into(), |n| n.to_string_lossy().into_owned()));
    let part = Partial {
        label,
        task: cfg.world.task.clone(),
        policy: args.policy.clone(),
        episodes: mine.len() as u32,
        successes,
        steps,
        returns,
        weights_version: if random { 0 } else { acting.version },
        seed_base: args.seed_base,
    };
    let out = args.out.clone().unwrap_or_else(|| args.run_dir.join("eval"));
    if args.shards > 1 {
        let dir = out.join("shards");
        std::fs::create_dir_all(&dir)?;
        common::stats::write_json(&dir.join(shard_file(&part.label, args.shard, args.shards)), &part)?;
        return Ok(());
    }
    finish(&out, part)
}

/// One process's counts, before the division into rates (so shards add up exactly).
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Partial {
    label: String,
    task: String,
    policy: String,
    episodes: u32,
    successes: u32,
    /// Sum over episodes, a failure counting as max steps.
    steps: u64,
    returns: f64,
    weights_version: u64,
    seed_base: u64,
}

fn shard_file(label: &str, shard: u32, shards: u32) -> String {
    format!("{label}.{shard}-of-{shards}.json")
}

fn finish(out: &Path, p: Partial) -> Result<()> {
    let e = f64::from(p.episodes.max(1));
    let summary = Summary {
        label: p.label,
        task: p.task,
        policy: p.policy,
        episodes: p.episodes,
        successes: p.successes,
        success_rate: f64::from(p.successes) / e,
        mean_steps: p.steps as f64 / e,
        mean_return: p.returns / e,
        weights_version: p.weights_version,
        seed_base: p.seed_base,
    };
    std::fs::create_dir_all(out)?;
    common::stats::write_json(&out.join(format!("{}.json", summary.label)), &summary)?;
    println!("{}", serde_json::to_string(&summary)?);
    write_tables(out)
}

/// `actor eval-merge`: the K shards of one evaluation → its summary and the tables. Every shard
/// must be there and describe the same evaluation; the shard files are removed once merged.
pub fn merge(args: &MergeArgs) -> Result<()> {
    let dir = args.out.join("shards");
    let mut total: Option<Partial> = None;
    let mut files = Vec::new();
    for i in 0..args.shards {
        let f = dir.join(shard_file(&args.label, i, args.shards));
        let p: Partial = common::stats::read_json(&f).with_context(|| format!("shard {i} of {}: cannot read {}", args.shards, f.display()))?;
        files.push(f);
        total = Some(match total {
            None => p,
            Some(t) => {
                if (&t.task, &t.policy, t.weights_version, t.seed_base) != (&p.task, &p.policy, p.weights_version, p.seed_base) {
                    bail!("shard {i} of {:?} is another evaluation (task, policy, weights or seeds differ)", args.label);
                }
                Partial { episodes: t.episodes + p.episodes, successes: t.successes + p.successes, steps: t.steps + p.steps, returns: t.returns + p.returns, ..t }
            }
        });
    }
    let total = total.context("--shards must be at least 1")?;
    finish(&args.out, total)?;
    for f in files {
        std::fs::remove_file(&f).with_context(|| format!("cannot remove {}", f.display()))?;
    }
    Ok(())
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
