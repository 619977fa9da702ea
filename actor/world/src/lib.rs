//! A seeded voxel open world standing in for MineDojo: biomes, trees, water, sand, iron ore,
//! wandering sheep, Minecraft-like physics, the reference's 12 discrete actions, the paper's
//! five tasks, and a CPU first-person renderer that also returns per-pixel semantic classes and
//! depth. See docs/world.md.

pub mod action;
pub mod biome;
pub mod blocks;
pub mod config;
pub mod entities;
pub mod env;
pub mod error;
pub mod gen;
pub mod grid;
mod horizon;
pub mod inventory;
pub mod nav;
pub mod physics;
pub mod raycast;
pub mod render;
pub mod scripted;
pub mod semantic;
pub mod spawn;
pub mod tasks;
pub mod texture;
pub mod zoom;

pub use action::{Action, NUM_ACTIONS};
pub use config::WorldConfig;
pub use env::{Agent, Env, LookTarget, Obs, StepInfo, StepOut, EYE_HEIGHT, PITCH_LIMIT, REACH};
pub use error::WorldError;
pub use grid::World;
pub use inventory::{Inventory, Item};
pub use render::{Camera, Frame, Renderer};
pub use tasks::{TaskKind, TASKS};
