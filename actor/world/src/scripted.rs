//! Reference policies. `ScriptedPolicy` uses privileged state (block and sheep positions) to
//! walk to the nearest target and act on it: plan a column path, turn toward each waypoint,
//! walk, jump 1-block steps, dig through what blocks the way or the view, then aim and
//! attack/use. Tests use it to prove each task is solvable; `RandomPolicy` is the baseline.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::action::{Action, NUM_ACTIONS};
use crate::blocks;
use crate::env::{Env, LookTarget, REACH, TURN_DEG};
use crate::nav::NO_SPOT;
use crate::render::basis;
use crate::spawn::{aim_point, goal_map};
use crate::tasks::Target;

/// Uniform over the 12 actions.
pub struct RandomPolicy {
    rng: ChaCha8Rng,
}

impl RandomPolicy {
    pub fn new(seed: u64) -> Self {
        RandomPolicy { rng: ChaCha8Rng::seed_from_u64(seed) }
    }
    pub fn act(&mut self, _env: &Env) -> usize {
        self.rng.random_range(0..NUM_ACTIONS)
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
enum Goal {
    Block([i32; 3]),
    Sheep(usize),
}

#[derive(Default)]
pub struct ScriptedPolicy {
    path: Vec<(i32, i32)>,
    next: usize,
    goal: Option<Goal>,
    /// Targets given up on (unreachable view, stuck).
    given_up: Vec<Goal>,
    since_plan: u32,
    stuck: u32,
    aim_fail: u32,
    last_pos: [f32; 3],
    /// Block being dug out of the way.
    dig: Option<[i32; 3]>,
    dig_steps: u32,
    explore: u32,
    approach: u32,
    /// The previous action walked (so no movement means blocked, not turning).
    last_walked: bool,
}

fn wrap180(a: f32) -> f32 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

/// Yaw and pitch (degrees) that look from `eye` at `p`.
pub fn look_angles(eye: [f32; 3], p: [f32; 3]) -> (f32, f32) {
    let (dx, dy, dz) = (p[0] - eye[0], p[1] - eye[1], p[2] - eye[2]);
    let yaw = (-dx).atan2(dz).to_degrees();
    let pitch = (-dy).atan2((dx * dx + dz * dz).sqrt()).to_degrees();
    (yaw, pitch)
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// One turn toward the wanted view, or None when within half a turn step on both axes.
fn turn_toward(yaw: f32, pitch: f32, want_yaw: f32, want_pitch: f32, tolerance: f32) -> Option<Action> {
    let dy = wrap180(want_yaw - yaw);
    if dy.abs() > tolerance {
        return Some(if dy > 0.0 { Action::YawRight } else { Action::YawLeft });
    }
    let dp = want_pitch.clamp(-70.0, 70.0) - pitch;
    if dp.abs() > TURN_DEG * 0.5 {
        return Some(if dp > 0.0 { Action::PitchDown } else { Action::PitchUp });
    }
    None
}

impl ScriptedPolicy {
    pub fn new() -> Self {
        Self::default()
    }

    pub fn act(&mut self, env: &Env) -> usize {
        self.decide(env) as usize
    }

    fn decide(&mut self, env: &Env) -> Action {
        if env.is_done() {
            return Action::Noop;
        }
        let spec = env.task().spec();
        let act_on_target = if spec.use_item_on_target { Action::Use } else { Action::Attack };
        match (env.look_target(), spec.target) {
            (LookTarget::Block { block, .. }, Target::Block(tb)) if block == tb => return act_on_target,
            (LookTarget::Sheep { index, .. }, Target::Sheep) if !env.sheep()[index].sheared => return act_on_target,
            _ => {}
        }
        let agent = env.agent();
        let pos = agent.pos();
        let walked = std::mem::take(&mut self.last_walked);
        let moved = ((pos[0] - self.last_pos[0]).powi(2) + (pos[2] - self.last_pos[2]).powi(2)).sqrt();
        self.last_pos = pos;
        self.since_plan += 1;

        if let Some(cell) = self.dig {
            if let Some(a) = self.dig_step(env, cell) {
                return a;
            }
        }
        if self.explore > 0 {
            // No reachable target known: wander a while, then plan again.
            self.explore -= 1;
            if self.explore % 40 == 39 {
                return Action::YawRight;
            }
            return if agent.body.collided_horizontally { Action::Jump } else { Action::Forward };
        }
        let replan_every = if spec.target == Target::Sheep { 30 } else { 300 };
        if !self.goal_valid(env) || self.since_plan > replan_every || self.stuck > 30 {
            if self.stuck > 30 {
                if let Some(g) = self.goal {
                    self.given_up.push(g);
                }
            }
            self.plan(env);
        }
        let Some(goal) = self.goal else { return Action::Noop };

        // Walk the path.
        while self.next < self.path.len() {
            let (wx, wz) = self.path[self.next];
            let (dx, dz) = (wx as f32 + 0.5 - pos[0], wz as f32 + 0.5 - pos[2]);
            // The last waypoint needs the body well inside the column, or it may stand on an edge.
            let last = self.next + 1 == self.path.len();
            let r = if last { 0.2 } else { 0.6 };
            if dx * dx + dz * dz < r * r {
                self.next += 1;
            } else {
                break;
            }
        }
        if self.next < self.path.len() {
            return self.walk_step(env, moved, walked);
        }
        self.stuck = 0;
        let aim = match goal {
            Goal::Block(cell) => aim_point(env.world().get(cell[0], cell[1], cell[2]), cell),
            Goal::Sheep(i) => env.sheep()[i].centre(),
        };
        let eye = agent.eye();
        let (wy, wp) = look_angles(eye, aim);
        if dist(eye, aim) > REACH - 0.3 {
            // Out of reach (the sheep walked off, or we stand short): step toward it a while.
            self.approach += 1;
            if self.approach > 25 {
                self.approach = 0;
                self.given_up.push(goal);
                self.goal = None;
                return Action::Noop;
            }
            return turn_toward(agent.yaw, 0.0, wy, 0.0, 15.0).unwrap_or(Action::Forward);
        }
        self.approach = 0;
        if let Some(a) = turn_toward(agent.yaw, agent.pitch, wy, wp, TURN_DEG * 0.5) {
            return a;
        }
        // Aimed but the crosshair shows something else: dig it away if it is in the way.
        self.aim_fail += 1;
        if let LookTarget::Block { cell, block, .. } = env.look_target() {
            if blocks::breaking(block).is_some() && Goal::Block(cell) != goal {
                self.dig = Some(cell);
                self.dig_steps = 0;
                return Action::Attack;
            }
        }
        if self.aim_fail > 6 {
            self.aim_fail = 0;
            self.given_up.push(goal);
            self.goal = None;
        }
        Action::Noop
    }

    fn walk_step(&mut self, env: &Env, moved: f32, walked: bool) -> Action {
        let agent = env.agent();
        let pos = agent.pos();
        let (wx, wz) = self.path[self.next];
        // Steer at the waypoint after next when it is on the same level: smoother, fewer turns.
        let nav = env.nav();
        let (ax, az) = match self.path.get(self.next + 1) {
            Some(&(nx, nz)) if nav.feet_at(nx, nz) == nav.feet_at(wx, wz) => (nx, nz),
            _ => (wx, wz),
        };
        let (want_yaw, _) = look_angles(pos, [ax as f32 + 0.5, pos[1], az as f32 + 0.5]);
        if agent.body.in_water {
            // Swim toward the waypoint; jump+forward climbs out at the bank.
            return turn_toward(agent.yaw, 0.0, want_yaw, 0.0, 25.0).unwrap_or(Action::Jump);
        }
        if let Some(a) = turn_toward(agent.yaw, 0.0, want_yaw, 0.0, 15.0) {
            return a;
        }
        if agent.jump_steps_left() > 0 {
            return Action::Forward;
        }
        if walked {
            self.stuck = if moved < 0.02 { self.stuck + 1 } else { 0 };
        }
        self.last_walked = true;
        let here = nav.feet_at(pos[0].floor() as i32, pos[2].floor() as i32);
        let there = nav.feet_at(wx, wz);
        let feet = pos[1].floor() as i32;
        if there != NO_SPOT && (there as i32 > feet || (self.stuck > 2 && here != NO_SPOT)) {
            if self.stuck > 6 {
                // Jumping does not help: something stands in the way at head height.
                let (f, _, _) = basis(agent.yaw, 0.0);
                let ahead = [(pos[0] + f[0] * 0.8).floor() as i32, (pos[2] + f[2] * 0.8).floor() as i32];
                for y in [feet + 1, feet, feet + 2, feet + 3] {
                    if blocks::breaking(env.world().get(ahead[0], y, ahead[1])).is_some() {
                        self.dig = Some([ahead[0], y, ahead[1]]);
                        self.dig_steps = 0;
                        self.stuck = 0;
                        return Action::Noop;
                    }
                }
            }
            return Action::Jump;
        }
        Action::Forward
    }

    /// Aim at a block in the way and hit it until it is gone.
    fn dig_step(&mut self, env: &Env, cell: [i32; 3]) -> Option<Action> {
        self.dig_steps += 1;
        let block = env.world().get(cell[0], cell[1], cell[2]);
        if !blocks::is_solid(block) || self.dig_steps > 60 {
            self.dig = None;
            return None;
        }
        let agent = env.agent();
        let (wy, wp) = look_angles(agent.eye(), [cell[0] as f32 + 0.5, cell[1] as f32 + 0.5, cell[2] as f32 + 0.5]);
        if let LookTarget::Block { cell: c, .. } = env.look_target() {
            if c == cell {
                return Some(Action::Attack);
            }
        }
        Some(turn_toward(agent.yaw, agent.pitch, wy, wp, TURN_DEG * 0.5).unwrap_or_else(|| {
            self.dig = None;
            Action::Noop
        }))
    }

    fn goal_valid(&self, env: &Env) -> bool {
        match self.goal {
            None => false,
            Some(Goal::Block(c)) => match env.target() {
                Target::Block(b) => env.world().get(c[0], c[1], c[2]) == b,
                Target::Sheep => false,
            },
            Some(Goal::Sheep(i)) => env.sheep().get(i).is_some_and(|s| !s.sheared),
        }
    }

    fn plan(&mut self, env: &Env) {
        self.since_plan = 0;
        self.stuck = 0;
        self.aim_fail = 0;
        self.next = 0;
        self.path.clear();
        self.goal = None;
        let world = env.world();
        let nav = env.nav();
        let pos = env.agent().pos();
        let start = (pos[0].floor() as i32, pos[2].floor() as i32);
        let sz = world.sz;
        let found = match env.target() {
            Target::Block(b) => {
                let live: Vec<[i32; 3]> = env
                    .target_blocks()
                    .iter()
                    .copied()
                    .filter(|&c| world.get(c[0], c[1], c[2]) == b && !self.given_up.contains(&Goal::Block(c)))
                    .collect();
                [40.0, 400.0].iter().find_map(|&radius| {
                    let map = goal_map(world, nav, &live, b, pos, radius);
                    let path = nav.path(world, start, 40_000, |x, z| map[x as usize * sz + z as usize] != 0)?;
                    let &(gx, gz) = path.last()?;
                    let cell = live[map[gx as usize * sz + gz as usize] as usize - 1];
                    Some((path, Goal::Block(cell)))
                })
            }
            Target::Sheep => {
                let flock: Vec<(usize, i32, i32)> = env
                    .sheep()
                    .iter()
                    .enumerate()
                    .filter(|(i, s)| !s.sheared && !self.given_up.contains(&Goal::Sheep(*i)))
                    .map(|(i, s)| (i, s.pos()[0].floor() as i32, s.pos()[2].floor() as i32))
                    .collect();
                let near = |x: i32, z: i32| flock.iter().find(|s| (s.1 - x).abs() <= 2 && (s.2 - z).abs() <= 2 && (s.1, s.2) != (x, z));
                nav.path(world, start, 40_000, |x, z| near(x, z).is_some()).and_then(|path| {
                    let &(gx, gz) = path.last()?;
                    Some((path.clone(), Goal::Sheep(near(gx, gz)?.0)))
                })
            }
        };
        match found {
            Some((path, goal)) => {
                self.path = path;
                self.goal = Some(goal);
            }
            None => {
                self.given_up.clear();
                self.explore = 120;
            }
        }
    }
}
