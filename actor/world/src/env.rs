//! The gym-like environment: reset, step, observation, task bookkeeping.

use image::imageops::{self, FilterType};
use image::{ImageBuffer, Rgb};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::action::Action;
use crate::blocks::{self, Block};
use crate::config::WorldConfig;
use crate::entities::Sheep;
use crate::error::WorldError;
use crate::gen::{generate, Generated};
use crate::grid::World;
use crate::inventory::{Inventory, Item};
use crate::nav::NavGrid;
use crate::physics::{Body, WALK_SPEED};
use crate::render::{basis, trace, Camera, Frame, Renderer};
use crate::spawn::{choose_spawn, target_blocks};
use crate::tasks::{Target, TaskKind};

pub const EYE_HEIGHT: f32 = 1.62;
pub const AGENT_HALF_WIDTH: f32 = 0.3;
pub const AGENT_HEIGHT: f32 = 1.8;
pub const REACH: f32 = 4.5;
pub const TURN_DEG: f32 = 10.0;
pub const PITCH_LIMIT: f32 = 70.0;
pub const STICKY_JUMP_STEPS: u32 = 10;
pub const MAX_HEALTH: f32 = 20.0;
/// Steps of breath under water (15 s), then 2 damage every second, as in Minecraft.
pub const MAX_AIR: i32 = 300;

#[derive(Clone, Debug, PartialEq)]
pub struct Agent {
    pub body: Body,
    /// Degrees; 0 looks along +z, positive turns right.
    pub yaw: f32,
    /// Degrees in [-70, 70]; positive looks down.
    pub pitch: f32,
    pub health: f32,
    pub air: i32,
    jump_steps_left: u32,
    attack_cell: Option<[i32; 3]>,
    attack_hits: u32,
}

impl Agent {
    fn new(feet: [f32; 3], yaw: f32) -> Agent {
        Agent {
            body: Body::new(feet, AGENT_HALF_WIDTH, AGENT_HEIGHT),
            yaw,
            pitch: 0.0,
            health: MAX_HEALTH,
            air: MAX_AIR,
            jump_steps_left: 0,
            attack_cell: None,
            attack_hits: 0,
        }
    }
    pub fn pos(&self) -> [f32; 3] {
        self.body.pos
    }
    pub fn eye(&self) -> [f32; 3] {
        let p = self.body.pos;
        [p[0], p[1] + EYE_HEIGHT, p[2]]
    }
    pub fn camera(&self) -> Camera {
        Camera { eye: self.eye(), yaw: self.yaw, pitch: self.pitch }
    }
    /// Steps of the current sticky jump still to come.
    pub fn jump_steps_left(&self) -> u32 {
        self.jump_steps_left
    }
}

/// What is under the crosshair within reach.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum LookTarget {
    Nothing,
    /// Includes water (which attack ignores and use fills a bucket from).
    Block { cell: [i32; 3], block: Block, dist: f32 },
    Sheep { index: usize, dist: f32 },
}

/// Observation: the full frame (RGB + semantic + depth, render resolution) and the agent's
/// RGB image, obs_height × obs_width × 3.
#[derive(Clone, Debug, Default)]
pub struct Obs {
    pub frame: Frame,
    pub obs: Vec<u8>,
}

#[derive(Clone, Debug, PartialEq)]
pub struct StepInfo {
    pub success: bool,
    pub death: bool,
    pub timeout: bool,
    pub inventory: Inventory,
    pub task: TaskKind,
    pub step: u32,
}

#[derive(Clone, Debug, PartialEq)]
pub struct StepOut {
    pub reward: f32,
    pub done: bool,
    pub info: StepInfo,
}

struct Cached {
    seed: u64,
    gen: Generated,
    nav: NavGrid,
}

impl Cached {
    fn new(seed: u64, cfg: &WorldConfig) -> Cached {
        let gen = generate(seed, cfg.size_x, cfg.size_z, cfg.height);
        let nav = NavGrid::build(&gen.world);
        Cached { seed, gen, nav }
    }
}

pub struct Env {
    task: TaskKind,
    cfg: WorldConfig,
    renderer: Renderer,
    /// Last generated world, so resetting to the same seed skips generation.
    cache: Cached,
    world: World,
    sheep: Vec<Sheep>,
    agent: Agent,
    inventory: Inventory,
    start_inventory: Inventory,
    targets: Vec<[i32; 3]>,
    rng: ChaCha8Rng,
    seed: u64,
    step: u32,
    done: bool,
    success: bool,
    obs: Obs,
    /// The last frame's blocks before the sheep were drawn, and what it was rendered from.
    terrain: Frame,
    terrain_key: Option<TerrainKey>,
}

/// Everything a terrain frame depends on, bit for bit.
#[derive(Clone, Copy, PartialEq, Eq)]
struct TerrainKey {
    revision: u64,
    eye: [u32; 3],
    yaw: u32,
    pitch: u32,
}

impl Env {
    /// Validates the config and resets to seed 0, so the env is usable at once.
    pub fn new(task: TaskKind, cfg: WorldConfig) -> Result<Env, WorldError> {
        cfg.validate()?;
        let renderer = Renderer::new(cfg.render_width, cfg.render_height, cfg.fov_deg, cfg.frustum_aspect(), cfg.view_distance);
        let mut env = Env {
            task,
            renderer,
            cache: Cached::new(0, &cfg),
            world: World::new_empty(cfg.size_x, cfg.size_z, cfg.height, 0),
            sheep: Vec::new(),
            agent: Agent::new([0.0; 3], 0.0),
            inventory: Inventory::default(),
            start_inventory: Inventory::default(),
            targets: Vec::new(),
            rng: ChaCha8Rng::seed_from_u64(0),
            seed: 0,
            step: 0,
            done: false,
            success: false,
            obs: Obs { frame: Frame::new(cfg.render_width, cfg.render_height), obs: vec![0; cfg.obs_width * cfg.obs_height * 3] },
            terrain: Frame::default(),
            terrain_key: None,
            cfg,
        };
        env.reset(0);
        Ok(env)
    }

    /// Starts an episode in the world of `seed` (generated, or copied from the cache when the
    /// seed repeats) at the task's spawn.
    pub fn reset(&mut self, seed: u64) -> &Obs {
        if self.cache.seed != seed {
            self.cache = Cached::new(seed, &self.cfg);
        }
        let (g, nav) = (&self.cache.gen, &self.cache.nav);
        self.world.clone_from(&g.world);
        self.sheep.clone_from(&g.sheep);
        let spec = self.task.spec();
        // Spawns differ per task in the same world; the stream is fixed by (seed, task).
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ (0x5EED_0000 + self.task as u64));
        self.targets = target_blocks(&self.world, spec.target);
        let (feet, yaw) = choose_spawn(&self.world, nav, &mut self.sheep, spec, &self.targets, &mut self.rng);
        self.agent = Agent::new(feet, yaw);
        self.start_inventory = Inventory::from_items(spec.start_inventory);
        self.inventory = self.start_inventory;
        self.seed = seed;
        self.step = 0;
        self.done = false;
        self.success = false;
        self.render_obs();
        &self.obs
    }

    pub fn step(&mut self, action: usize) -> Result<StepOut, WorldError> {
        let action = Action::try_from(action)?;
        if self.done {
            return Err(WorldError::EpisodeOver);
        }
        self.apply(action);
        for s in self.sheep.iter_mut() {
            s.tick(&self.world, &mut self.rng);
        }
        self.step += 1;
        let spec = self.task.spec();
        self.success = self.inventory.count(spec.success_item) > self.start_inventory.count(spec.success_item);
        let death = self.agent.health <= 0.0;
        let timeout = !self.success && !death && self.step >= self.max_steps();
        self.done = self.success || death || timeout;
        if self.cfg.render {
            self.render_obs();
        }
        Ok(StepOut {
            reward: if self.success { 1.0 } else { 0.0 },
            done: self.done,
            info: StepInfo { success: self.success, death, timeout, inventory: self.inventory, task: self.task, step: self.step },
        })
    }

    /// One more step in the same world after the episode ended (the reference keeps acting past
    /// done until its pending long-term pairs resolve). The result still says `done`; the reward
    /// is 0, as success was already paid.
    pub fn step_past_done(&mut self, action: usize) -> Result<StepOut, WorldError> {
        let was_done = self.done;
        self.done = false;
        let mut out = self.step(action);
        self.done |= was_done;
        if let Ok(o) = out.as_mut() {
            o.done |= was_done;
            if was_done {
                o.reward = 0.0;
            }
        }
        out
    }

    fn apply(&mut self, action: Action) {
        let a = &mut self.agent;
        match action {
            Action::PitchUp => a.pitch = (a.pitch - TURN_DEG).max(-PITCH_LIMIT),
            Action::PitchDown => a.pitch = (a.pitch + TURN_DEG).min(PITCH_LIMIT),
            Action::YawLeft => a.yaw = (a.yaw - TURN_DEG).rem_euclid(360.0),
            Action::YawRight => a.yaw = (a.yaw + TURN_DEG).rem_euclid(360.0),
            Action::Jump => a.jump_steps_left = STICKY_JUMP_STEPS,
            _ => {}
        }
        let sticky = a.jump_steps_left > 0;
        if sticky {
            a.jump_steps_left -= 1;
        }
        // Movement in the agent's frame: (forward, right).
        let (mut fwd, mut right) = (0.0f32, 0.0f32);
        match action {
            Action::Forward => fwd += 1.0,
            Action::Back => fwd -= 1.0,
            Action::StrafeLeft => right -= 1.0,
            Action::StrafeRight => right += 1.0,
            _ => {}
        }
        if sticky && action != Action::Forward {
            fwd += 1.0;
        }
        let (s, c) = a.yaw.to_radians().sin_cos();
        let wish = [(-s * fwd - c * right) * WALK_SPEED, (c * fwd - s * right) * WALK_SPEED];
        let res = a.body.tick(&self.world, wish, sticky);
        if res.landed_after_fall > 3.0 {
            a.health -= (res.landed_after_fall - 3.0).ceil();
        }
        self.breathe();
        if action == Action::Attack {
            self.attack();
        } else {
            self.agent.attack_cell = None;
            self.agent.attack_hits = 0;
        }
        if action == Action::Use {
            self.use_item();
        }
    }

    fn breathe(&mut self) {
        let e = self.agent.eye();
        let eye_in_water = self.world.get(e[0].floor() as i32, e[1].floor() as i32, e[2].floor() as i32) == blocks::WATER;
        let a = &mut self.agent;
        if eye_in_water {
            a.air -= 1;
            if a.air <= -20 {
                a.air = 0;
                a.health -= 2.0;
            }
        } else {
            a.air = (a.air + 5).min(MAX_AIR);
        }
    }

    fn attack(&mut self) {
        let LookTarget::Block { cell, block, .. } = self.look_target() else {
            self.agent.attack_cell = None;
            return;
        };
        let Some(br) = blocks::breaking(block) else { return };
        let a = &mut self.agent;
        if a.attack_cell != Some(cell) {
            a.attack_cell = Some(cell);
            a.attack_hits = 0;
        }
        a.attack_hits += 1;
        let pickaxe = self.inventory.has(Item::StonePickaxe);
        let needed = if pickaxe { br.hits_pickaxe } else { br.hits_hand };
        if a.attack_hits >= needed {
            a.attack_cell = None;
            a.attack_hits = 0;
            self.world.set(cell[0], cell[1], cell[2], blocks::AIR);
            if let Some(item) = br.drop.filter(|_| pickaxe || !br.needs_pickaxe) {
                self.inventory.add(item, 1);
            }
        }
    }

    fn use_item(&mut self) {
        match self.look_target() {
            LookTarget::Block { block: blocks::WATER, .. } if self.inventory.take(Item::Bucket) => {
                self.inventory.add(Item::WaterBucket, 1);
            }
            LookTarget::Sheep { index, .. } if self.inventory.has(Item::Shears) && !self.sheep[index].sheared => {
                self.sheep[index].sheared = true;
                let n = self.rng.random_range(1..=3);
                self.inventory.add(Item::Wool, n);
            }
            _ => {}
        }
    }

    /// Block or sheep under the crosshair within reach.
    pub fn look_target(&self) -> LookTarget {
        let eye = self.agent.eye();
        let (dir, _, _) = basis(self.agent.yaw, self.agent.pitch);
        let in_water = self.world.get(eye[0].floor() as i32, eye[1].floor() as i32, eye[2].floor() as i32) == blocks::WATER;
        let hit = trace(&self.world, eye, dir, REACH, in_water);
        let block_t = hit.map_or(REACH, |h| h.t);
        let mut best = hit.map_or(LookTarget::Nothing, |h| LookTarget::Block { cell: h.cell, block: h.block, dist: h.t });
        let mut best_t = block_t;
        for (i, s) in self.sheep.iter().enumerate() {
            if let Some((t, ..)) = s.intersect(eye, dir, best_t) {
                best_t = t;
                best = LookTarget::Sheep { index: i, dist: t };
            }
        }
        best
    }

    fn render_obs(&mut self) {
        let cam = self.agent.camera();
        // The blocks' picture depends on the blocks and the camera only: a step that moved
        // neither (noop, turning against the pitch limit, walking into a wall) reuses it.
        let key = TerrainKey { revision: self.world.revision(), eye: cam.eye.map(f32::to_bits), yaw: cam.yaw.to_bits(), pitch: cam.pitch.to_bits() };
        if self.terrain_key == Some(key) {
            self.obs.frame.clone_from(&self.terrain);
        } else {
            self.renderer.render_terrain(&self.world, &cam, &mut self.obs.frame);
            self.terrain.clone_from(&self.obs.frame);
            self.terrain_key = Some(key);
        }
        self.renderer.draw_entities(&self.world, &self.sheep, &cam, &mut self.obs.frame);
        let (ow, oh) = (self.cfg.obs_width, self.cfg.obs_height);
        let f = &self.obs.frame;
        if f.width == ow && f.height == oh {
            self.obs.obs.copy_from_slice(&f.rgb);
            return;
        }
        if let Some(img) = ImageBuffer::<Rgb<u8>, &[u8]>::from_raw(f.width as u32, f.height as u32, &f.rgb[..]) {
            let small = imageops::resize(&img, ow as u32, oh as u32, FilterType::Triangle);
            self.obs.obs.copy_from_slice(small.as_raw());
        }
    }

    /// Renders the current world (with its sheep) from any eye position and view, at the
    /// render resolution. For the annotator and tests; the episode is unaffected.
    pub fn render_at(&self, eye: [f32; 3], yaw: f32, pitch: f32) -> Frame {
        let mut f = Frame::new(self.renderer.width, self.renderer.height);
        self.renderer.render(&self.world, &self.sheep, &Camera { eye, yaw, pitch }, &mut f);
        f
    }

    pub fn obs(&self) -> &Obs {
        &self.obs
    }
    pub fn task(&self) -> TaskKind {
        self.task
    }
    pub fn config(&self) -> &WorldConfig {
        &self.cfg
    }
    pub fn world(&self) -> &World {
        &self.world
    }
    pub fn sheep(&self) -> &[Sheep] {
        &self.sheep
    }
    pub fn agent(&self) -> &Agent {
        &self.agent
    }
    pub fn inventory(&self) -> &Inventory {
        &self.inventory
    }
    pub fn seed(&self) -> u64 {
        self.seed
    }
    pub fn step_count(&self) -> u32 {
        self.step
    }
    pub fn is_done(&self) -> bool {
        self.done
    }
    pub fn max_steps(&self) -> u32 {
        self.cfg.max_steps.unwrap_or(self.task.max_steps())
    }
    /// Target blocks found at reset (exposed ones; surface water); some may since be broken.
    pub fn target_blocks(&self) -> &[[i32; 3]] {
        &self.targets
    }
    /// The walkability grid of the current seed (built at generation; ignores blocks broken since).
    pub fn nav(&self) -> &NavGrid {
        &self.cache.nav
    }
    /// Replaces the agent's pose (tests, tools). Feet position; pitch is clamped.
    pub fn set_agent_pose(&mut self, feet: [f32; 3], yaw: f32, pitch: f32) {
        self.agent.body = Body::new(feet, AGENT_HALF_WIDTH, AGENT_HEIGHT);
        self.agent.yaw = yaw.rem_euclid(360.0);
        self.agent.pitch = pitch.clamp(-PITCH_LIMIT, PITCH_LIMIT);
        if self.cfg.render {
            self.render_obs();
        }
    }
    /// Sets one block (tests building physics courses).
    pub fn set_block(&mut self, cell: [i32; 3], block: Block) {
        self.world.set(cell[0], cell[1], cell[2], block);
    }
    pub fn target(&self) -> Target {
        self.task.spec().target
    }
}
