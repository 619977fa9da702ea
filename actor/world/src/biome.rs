//! Biomes and how climate noise picks them.

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Biome {
    /// Below sea level away from rivers.
    Lake,
    River,
    /// Sand at the water's edge.
    Beach,
    Plains,
    Forest,
    Desert,
    /// Stone hills and mountains (iron ore is exposed in their cliffs).
    Hills,
}

impl Biome {
    pub fn name(self) -> &'static str {
        match self {
            Biome::Lake => "lake",
            Biome::River => "river",
            Biome::Beach => "beach",
            Biome::Plains => "plains",
            Biome::Forest => "forest",
            Biome::Desert => "desert",
            Biome::Hills => "hills",
        }
    }

    /// Per-column tree probability; spacing is enforced separately.
    pub fn tree_chance(self) -> f64 {
        match self {
            Biome::Plains => 0.012,
            Biome::Forest => 0.09,
            _ => 0.0,
        }
    }
}

/// Climate at a column, each roughly in [-1, 1].
pub struct Climate {
    pub height: i32,
    pub temperature: f64,
    pub moisture: f64,
    pub mountain: f64,
    pub river: bool,
}

/// Land biome from climate; water and beach are decided by the generator from heights.
pub fn land_biome(c: &Climate, sea_level: i32) -> Biome {
    if c.mountain > 0.35 || c.height > sea_level + 10 {
        Biome::Hills
    } else if c.temperature > 0.28 {
        Biome::Desert
    } else if c.moisture > 0.15 {
        Biome::Forest
    } else {
        Biome::Plains
    }
}
