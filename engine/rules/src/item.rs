//! The values a board cell can hold, with the reference's numbering (`constants.Item`).

use std::fmt;

/// One cell's content. The discriminants are the reference's item ids, which is what boards,
/// observations and JSON carry.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(u8)]
pub enum Item {
    Passage = 0,
    Rigid = 1,
    Wood = 2,
    Bomb = 3,
    Flames = 4,
    /// Outside an agent's view under partial observability.
    Fog = 5,
    ExtraBomb = 6,
    IncrRange = 7,
    Kick = 8,
    /// Stands for "no teammate" in FFA and for the missing fourth enemy in Team.
    AgentDummy = 9,
    Agent0 = 10,
    Agent1 = 11,
    Agent2 = 12,
    Agent3 = 13,
}

/// Every item, indexed by id.
pub const ALL_ITEMS: [Item; 14] = [
    Item::Passage,
    Item::Rigid,
    Item::Wood,
    Item::Bomb,
    Item::Flames,
    Item::Fog,
    Item::ExtraBomb,
    Item::IncrRange,
    Item::Kick,
    Item::AgentDummy,
    Item::Agent0,
    Item::Agent1,
    Item::Agent2,
    Item::Agent3,
];

impl Item {
    /// The item with this id, or `None` for an id the reference does not define.
    #[inline]
    pub fn from_id(id: u8) -> Option<Item> {
        ALL_ITEMS.get(id as usize).copied()
    }

    /// The reference's id of this item.
    pub fn id(self) -> u8 {
        self as u8
    }

    /// The board value of the agent in `seat` (`Agent0` + seat).
    pub fn agent(seat: usize) -> Item {
        ALL_ITEMS[10 + seat]
    }

    /// The seat of an agent item, `None` for any other item (`AgentDummy` included).
    #[inline]
    pub fn agent_seat(self) -> Option<usize> {
        let id = self as u8;
        (10..=13).contains(&id).then(|| (id - 10) as usize)
    }

    /// Extra bomb, range or kick: what an agent picks up.
    pub fn is_powerup(self) -> bool {
        matches!(self, Item::ExtraBomb | Item::IncrRange | Item::Kick)
    }

    /// Rigid or wood: what stops movement and flames.
    pub fn is_wall(self) -> bool {
        matches!(self, Item::Rigid | Item::Wood)
    }

    /// The reference's name of the item (`Item.name`), as its network server writes it.
    pub fn name(self) -> &'static str {
        match self {
            Item::Passage => "Passage",
            Item::Rigid => "Rigid",
            Item::Wood => "Wood",
            Item::Bomb => "Bomb",
            Item::Flames => "Flames",
            Item::Fog => "Fog",
            Item::ExtraBomb => "ExtraBomb",
            Item::IncrRange => "IncrRange",
            Item::Kick => "Kick",
            Item::AgentDummy => "AgentDummy",
            Item::Agent0 => "Agent0",
            Item::Agent1 => "Agent1",
            Item::Agent2 => "Agent2",
            Item::Agent3 => "Agent3",
        }
    }

    /// The item with this reference name.
    pub fn from_name(name: &str) -> Option<Item> {
        ALL_ITEMS.iter().copied().find(|i| i.name() == name)
    }
}

impl fmt::Display for Item {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}
