//! Block ids (equal to their semantic class ids) and their properties.

use crate::inventory::Item;
use crate::semantic as s;

pub type Block = u8;
pub const AIR: Block = s::AIR;
pub const GRASS: Block = s::GRASS;
pub const DIRT: Block = s::DIRT;
pub const STONE: Block = s::STONE;
pub const LOG: Block = s::LOG;
pub const LEAVES: Block = s::LEAVES;
pub const WATER: Block = s::WATER;
pub const SAND: Block = s::SAND;
pub const IRON_ORE: Block = s::IRON_ORE;
pub const BEDROCK: Block = s::BEDROCK;
/// Block ids are `0..NUM_BLOCKS`.
pub const NUM_BLOCKS: usize = 10;

/// Bodies collide with it (water and air do not).
#[inline]
pub fn is_solid(b: Block) -> bool {
    b != AIR && b != WATER
}

/// What breaking a block takes and gives.
pub struct Breaking {
    /// Consecutive attack steps needed, by hand / with the stone pickaxe.
    pub hits_hand: u32,
    pub hits_pickaxe: u32,
    /// Item put in the inventory; `needs_pickaxe` blocks drop nothing when broken by hand.
    pub drop: Option<Item>,
    pub needs_pickaxe: bool,
}

/// `None` for blocks that cannot be broken (air, water, bedrock).
pub fn breaking(b: Block) -> Option<Breaking> {
    let (hits_hand, hits_pickaxe, drop, needs_pickaxe) = match b {
        GRASS | DIRT => (2, 2, Some(Item::Dirt), false),
        SAND => (2, 2, Some(Item::Sand), false),
        LEAVES => (1, 1, None, false),
        LOG => (3, 3, Some(Item::Log), false),
        // Stone and ore by hand take long and drop nothing, as in Minecraft.
        STONE => (12, 3, Some(Item::Cobblestone), true),
        IRON_ORE => (15, 4, Some(Item::IronOre), true),
        _ => return None,
    };
    Some(Breaking { hits_hand, hits_pickaxe, drop, needs_pickaxe })
}
