//! Items and the agent's inventory (counts per item).

use std::fmt;

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Item {
    Log,
    Dirt,
    Sand,
    Cobblestone,
    IronOre,
    Wool,
    Bucket,
    WaterBucket,
    Shears,
    StonePickaxe,
}

pub const NUM_ITEMS: usize = 10;

impl Item {
    pub const ALL: [Item; NUM_ITEMS] = [
        Item::Log,
        Item::Dirt,
        Item::Sand,
        Item::Cobblestone,
        Item::IronOre,
        Item::Wool,
        Item::Bucket,
        Item::WaterBucket,
        Item::Shears,
        Item::StonePickaxe,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Item::Log => "log",
            Item::Dirt => "dirt",
            Item::Sand => "sand",
            Item::Cobblestone => "cobblestone",
            Item::IronOre => "iron_ore",
            Item::Wool => "wool",
            Item::Bucket => "bucket",
            Item::WaterBucket => "water_bucket",
            Item::Shears => "shears",
            Item::StonePickaxe => "stone_pickaxe",
        }
    }
}

/// Item counts, indexed by `Item as usize`. Fixed size so stepping never allocates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Inventory {
    pub counts: [u32; NUM_ITEMS],
}

impl Inventory {
    pub fn from_items(items: &[(Item, u32)]) -> Self {
        let mut inv = Inventory::default();
        for &(item, n) in items {
            inv.add(item, n);
        }
        inv
    }
    pub fn count(&self, item: Item) -> u32 {
        self.counts[item as usize]
    }
    pub fn has(&self, item: Item) -> bool {
        self.count(item) > 0
    }
    pub fn add(&mut self, item: Item, n: u32) {
        self.counts[item as usize] = self.counts[item as usize].saturating_add(n);
    }
    /// Removes one; false (and no change) when there is none.
    pub fn take(&mut self, item: Item) -> bool {
        let c = &mut self.counts[item as usize];
        if *c == 0 {
            return false;
        }
        *c -= 1;
        true
    }
    /// Non-zero items with their counts, for printing and logs.
    pub fn iter(&self) -> impl Iterator<Item = (Item, u32)> + '_ {
        Item::ALL.iter().map(|&i| (i, self.count(i))).filter(|&(_, n)| n > 0)
    }
}

impl fmt::Display for Inventory {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut first = true;
        for (item, n) in self.iter() {
            if !first {
                write!(f, ", ")?;
            }
            write!(f, "{}x{}", n, item.name())?;
            first = false;
        }
        if first {
            write!(f, "empty")?;
        }
        Ok(())
    }
}
