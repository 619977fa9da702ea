//! The five tasks of the paper as one table of data.

use std::fmt;
use std::str::FromStr;

use crate::biome::Biome;
use crate::blocks::{self, Block};
use crate::error::WorldError;
use crate::inventory::Item;
use crate::semantic;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum TaskKind {
    Log,
    Water,
    Sand,
    Wool,
    Iron,
}

/// What the agent must find.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Target {
    /// A block of this id, reached and attacked (or used on, for water).
    Block(Block),
    /// An unsheared sheep, used on with shears.
    Sheep,
}

/// Where an episode starts: on dry walkable ground, preferably in one of `biomes`, with the
/// nearest target between `min_dist` and `max_dist` blocks (horizontally) and reachable on foot.
#[derive(Clone, Copy, Debug)]
pub struct SpawnRule {
    pub biomes: &'static [Biome],
    pub min_dist: f32,
    pub max_dist: f32,
    /// Wool: a sheep is placed this far away (± 2 blocks) instead of searching for one.
    pub place_sheep_at: Option<f32>,
}

pub struct TaskSpec {
    pub kind: TaskKind,
    pub name: &'static str,
    pub instruction: &'static str,
    pub max_steps: u32,
    pub start_inventory: &'static [(Item, u32)],
    pub target: Target,
    /// Success when the count of this item rises above its start count.
    pub success_item: Item,
    /// Attack to get the target, or use (bucket, shears).
    pub use_item_on_target: bool,
    pub spawn: SpawnRule,
}

const LAND: &[Biome] = &[Biome::Plains, Biome::Forest, Biome::Desert, Biome::Beach, Biome::Hills];

pub const TASKS: [TaskSpec; 5] = [
    TaskSpec {
        kind: TaskKind::Log,
        name: "log",
        instruction: "Cut a tree.",
        max_steps: 1000,
        start_inventory: &[],
        target: Target::Block(blocks::LOG),
        success_item: Item::Log,
        use_item_on_target: false,
        spawn: SpawnRule { biomes: &[Biome::Plains], min_dist: 6.0, max_dist: 20.0, place_sheep_at: None },
    },
    TaskSpec {
        kind: TaskKind::Water,
        name: "water",
        instruction: "Obtain water.",
        max_steps: 1000,
        start_inventory: &[(Item::Bucket, 1)],
        target: Target::Block(blocks::WATER),
        success_item: Item::WaterBucket,
        use_item_on_target: true,
        spawn: SpawnRule { biomes: LAND, min_dist: 10.0, max_dist: 24.0, place_sheep_at: None },
    },
    TaskSpec {
        kind: TaskKind::Sand,
        name: "sand",
        instruction: "Obtain sand.",
        max_steps: 1000,
        start_inventory: &[],
        target: Target::Block(blocks::SAND),
        success_item: Item::Sand,
        use_item_on_target: false,
        spawn: SpawnRule { biomes: &[Biome::Plains, Biome::Forest, Biome::Hills], min_dist: 10.0, max_dist: 24.0, place_sheep_at: None },
    },
    TaskSpec {
        kind: TaskKind::Wool,
        name: "wool",
        instruction: "Obtain wool.",
        max_steps: 1000,
        start_inventory: &[(Item::Shears, 1)],
        target: Target::Sheep,
        success_item: Item::Wool,
        use_item_on_target: true,
        spawn: SpawnRule { biomes: &[Biome::Plains, Biome::Forest], min_dist: 13.0, max_dist: 17.0, place_sheep_at: Some(15.0) },
    },
    TaskSpec {
        kind: TaskKind::Iron,
        name: "iron",
        instruction: "Mine iron ore.",
        max_steps: 2000,
        start_inventory: &[(Item::StonePickaxe, 1)],
        target: Target::Block(blocks::IRON_ORE),
        success_item: Item::IronOre,
        use_item_on_target: false,
        spawn: SpawnRule { biomes: &[Biome::Hills], min_dist: 6.0, max_dist: 24.0, place_sheep_at: None },
    },
];

impl TaskKind {
    pub const ALL: [TaskKind; 5] = [TaskKind::Log, TaskKind::Water, TaskKind::Sand, TaskKind::Wool, TaskKind::Iron];

    pub fn spec(&self) -> &'static TaskSpec {
        &TASKS[*self as usize]
    }
    pub fn name(&self) -> &'static str {
        self.spec().name
    }
    pub fn instruction(&self) -> &'static str {
        self.spec().instruction
    }
    pub fn max_steps(&self) -> u32 {
        self.spec().max_steps
    }
    /// Semantic class the instruction refers to.
    pub fn target_class(&self) -> u8 {
        match self.spec().target {
            Target::Block(b) => b,
            Target::Sheep => semantic::SHEEP,
        }
    }
}

impl FromStr for TaskKind {
    type Err = WorldError;
    fn from_str(s: &str) -> Result<Self, WorldError> {
        TASKS.iter().find(|t| t.name == s.trim().to_ascii_lowercase()).map(|t| t.kind).ok_or_else(|| WorldError::UnknownTask {
            name: s.to_string(),
            allowed: TASKS.iter().map(|t| t.name).collect::<Vec<_>>().join(", "),
        })
    }
}

impl fmt::Display for TaskKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
