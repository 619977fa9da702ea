//! Semantic class ids, one per pixel of a [`crate::Frame`]. Block classes equal the block ids
//! stored in the world, so the renderer writes the block byte straight into the semantic map.

pub const SKY: u8 = 0;
/// Air is never hit by a ray; a pixel that sees nothing is sky.
pub const AIR: u8 = SKY;
pub const GRASS: u8 = 1;
pub const DIRT: u8 = 2;
pub const STONE: u8 = 3;
pub const LOG: u8 = 4;
pub const LEAVES: u8 = 5;
pub const WATER: u8 = 6;
pub const SAND: u8 = 7;
pub const IRON_ORE: u8 = 8;
pub const BEDROCK: u8 = 9;
pub const SHEEP: u8 = 10;
pub const SHEEP_SHEARED: u8 = 11;
/// Number of classes; ids are `0..NUM_CLASSES`.
pub const NUM_CLASSES: usize = 12;

const NAMES: [&str; NUM_CLASSES] = [
    "sky", "grass", "dirt", "stone", "log", "leaves", "water", "sand", "iron_ore", "bedrock", "sheep",
    "sheep_sheared",
];

const COLOURS: [[u8; 3]; NUM_CLASSES] = [
    [135, 206, 235], // sky
    [60, 180, 60],   // grass
    [130, 85, 45],   // dirt
    [128, 128, 128], // stone
    [150, 75, 0],    // log
    [0, 100, 0],     // leaves
    [0, 60, 255],    // water
    [240, 220, 120], // sand
    [255, 120, 0],   // iron ore
    [30, 30, 30],    // bedrock
    [255, 0, 255],   // sheep
    [255, 150, 200], // sheared sheep
];

/// Human-readable class name; `"unknown"` for ids outside the table.
pub fn name(id: u8) -> &'static str {
    NAMES.get(id as usize).copied().unwrap_or("unknown")
}

/// Distinct colour per class for false-colour semantic images; unknown ids are white.
pub fn false_colour(id: u8) -> [u8; 3] {
    COLOURS.get(id as usize).copied().unwrap_or([255, 255, 255])
}
