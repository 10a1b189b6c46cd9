//! The game state: a plain value (fixed-size arrays, no heap) that clones cheaply, as the
//! reference's env holds it between steps (`get_json_info()`).

use crate::action::Action;
use crate::board::Board;
use crate::config::{GameType, Rules, MAX_AGENTS, MAX_CELLS};
use crate::item::Item;
use crate::position::Position;
use arrayvec::ArrayVec;

/// At most one bomb per cell: laying checks the cell, movement reverts collisions (and the
/// JSON reader refuses two on one cell).
pub const MAX_BOMBS: usize = MAX_CELLS;
/// New flames live three steps and each step's explosion lights a cell at most once: at most
/// three cells' worth of them burn at once. The fourth is for flames a state was loaded with,
/// which may live longer (or never go out); the JSON reader refuses a state whose flames
/// could ever overflow this (`json::state`).
pub const MAX_FLAMES: usize = 4 * MAX_CELLS;

/// One seat's bomber (`characters.Bomber`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Agent {
    pub position: Position,
    pub alive: bool,
    pub ammo: u8,
    pub blast_strength: u8,
    pub can_kick: bool,
}

/// A bomb on the board (`characters.Bomb`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Bomb {
    pub position: Position,
    /// Seat of the agent that laid it; it gets the ammo back when the bomb explodes.
    pub bomber: u8,
    /// Steps until it explodes; 9 after the step it was laid in. A bomb ticks down each step
    /// and explodes when its life reaches exactly 0, or when a flame reaches it: one loaded
    /// with life 0 or less (the reference accepts any) counts down below 0 and only a flame
    /// sets it off. Ticks stop at `i16::MIN`, 32,768 steps after such a bomb was loaded
    /// (the reference's Python int goes on).
    pub life: i16,
    pub blast_strength: u8,
    /// Up, Down, Left or Right while it slides after a kick.
    pub moving: Option<Action>,
}

/// A burning cell (`characters.Flame`). Lives 2 → 1 → 0, then goes out on the next step.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Flame {
    pub position: Position,
    /// A flame goes out in the step that finds its life at exactly 0 and ticks down
    /// otherwise: one loaded with life `L` ≥ 0 burns `L` more steps, one with a negative
    /// life never goes out (as in the reference; ticks stop at `i16::MIN`).
    pub life: i16,
    /// Seats whose bombs' blasts lit this flame (bit per seat), for telling suicides from
    /// kills. Not part of the reference's state: 0 for flames read from JSON.
    pub owners: u8,
}

/// A power-up hidden under a wood wall, revealed when the flames on its cell go out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct HiddenItem {
    pub position: Position,
    pub item: Item,
}

/// Everything that determines the rest of a game.
///
/// Lists keep the reference's order (bombs as laid, flames as lit, items as placed), which its
/// JSON shows and some rules depend on.
#[derive(Debug, PartialEq, Eq)]
pub struct State {
    pub rules: Rules,
    pub board: Board,
    pub num_agents: u8,
    /// Seats `0..num_agents` are in use.
    pub agents: [Agent; MAX_AGENTS],
    pub bombs: ArrayVec<Bomb, MAX_BOMBS>,
    pub flames: ArrayVec<Flame, MAX_FLAMES>,
    pub items: ArrayVec<HiddenItem, MAX_CELLS>,
    pub step_count: u32,
    /// In radio games, the message each seat sent with its last action (the reference's
    /// `radio_from_agent`): `[0, 0]` for silence or a seat dead before that step.
    pub radio: [Message; MAX_AGENTS],
}

// By hand rather than derived: a derived clone builds each list apart and moves it in,
// copying its whole capacity (most of a state's bytes, sized for the largest board and
// loaded flames); this copies only the entries in use.
impl Clone for State {
    fn clone(&self) -> State {
        let mut out = State {
            rules: self.rules,
            board: self.board,
            num_agents: self.num_agents,
            agents: self.agents,
            bombs: ArrayVec::new(),
            flames: ArrayVec::new(),
            items: ArrayVec::new(),
            step_count: self.step_count,
            radio: self.radio,
        };
        out.clone_lists_from(self);
        out
    }

    fn clone_from(&mut self, source: &State) {
        self.rules = source.rules;
        self.board = source.board;
        self.num_agents = source.num_agents;
        self.agents = source.agents;
        self.step_count = source.step_count;
        self.radio = source.radio;
        self.clone_lists_from(source);
    }
}

impl State {
    /// Makes the bomb, flame and item lists copies of `source`'s.
    #[inline]
    fn clone_lists_from(&mut self, source: &State) {
        // Never fails: the lists have the same capacities.
        self.bombs.clear();
        let _ = self.bombs.try_extend_from_slice(&source.bombs);
        self.flames.clear();
        let _ = self.flames.try_extend_from_slice(&source.flames);
        self.items.clear();
        let _ = self.items.try_extend_from_slice(&source.items);
    }
}

/// A radio message: [`RADIO_NUM_WORDS`](crate::config::RADIO_NUM_WORDS) words.
pub type Message = [u8; crate::config::RADIO_NUM_WORDS];

impl State {
    /// An all-passage board with the agents of `rules`' game type standing nowhere in
    /// particular (row 0): a start for hand-built positions.
    pub fn blank(rules: Rules, board_size: u8) -> State {
        let agent = Agent {
            position: Position::new(0, 0),
            alive: true,
            ammo: 1,
            blast_strength: crate::config::DEFAULT_BLAST_STRENGTH,
            can_kick: false,
        };
        State {
            rules,
            board: Board::new(board_size),
            num_agents: rules.game_type.num_agents() as u8,
            agents: [agent; MAX_AGENTS],
            bombs: ArrayVec::new(),
            flames: ArrayVec::new(),
            items: ArrayVec::new(),
            step_count: 0,
            radio: [[0; crate::config::RADIO_NUM_WORDS]; MAX_AGENTS],
        }
    }

    /// Sets what each seat says with its next action, as the reference's radio env does
    /// before a step: a living seat's message, or silence (`[0, 0]`) for one that sends
    /// none or is dead. Call it before [`State::step`] in radio games.
    pub fn send(&mut self, messages: &[Option<Message>; MAX_AGENTS]) {
        let n = self.num_agents as usize;
        for ((said, sent), agent) in self.radio[..n].iter_mut().zip(messages).zip(&self.agents) {
            *said = match sent {
                Some(m) if agent.alive => *m,
                _ => [0; crate::config::RADIO_NUM_WORDS],
            };
        }
    }

    /// The seats in play.
    #[inline]
    pub fn agents(&self) -> &[Agent] {
        &self.agents[..self.num_agents as usize]
    }

    /// Puts the agent of `seat` at `p`, alive, and marks the board.
    pub fn place_agent(&mut self, seat: usize, p: Position) {
        self.agents[seat].position = p;
        self.agents[seat].alive = true;
        self.board.set(p, Item::agent(seat));
    }

    /// Whether a bomb lies at `p` (the bomb list, not the board: an agent can hide one).
    #[inline]
    pub fn bomb_at(&self, p: Position) -> bool {
        self.bombs.iter().any(|b| b.position == p)
    }

    /// Seats whose bombs lit the flames burning at `p` (bit per seat; 0 when none or unknown).
    pub fn flame_owners(&self, p: Position) -> u8 {
        self.flames
            .iter()
            .filter(|f| f.position == p)
            .fold(0, |m, f| m | f.owners)
    }

    /// The hidden item at `p`, if any.
    pub fn hidden_item_at(&self, p: Position) -> Option<Item> {
        self.items.iter().find(|h| h.position == p).map(|h| h.item)
    }

    /// The seats still alive.
    pub fn alive_seats(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.num_agents as usize).filter(|&s| self.agents[s].alive)
    }

    /// The teammate of `seat` as the reference names it: the other team member in Team,
    /// `AgentDummy` otherwise.
    pub fn teammate(&self, seat: usize) -> Item {
        teammate(self.rules.game_type, seat)
    }

    /// The enemies of `seat` in the reference's order (Team appends `AgentDummy`).
    pub fn enemies(&self, seat: usize) -> ArrayVec<Item, 3> {
        enemies(self.rules.game_type, seat)
    }
}

/// The teammate of `seat` in a game of `game_type` (`Bomber.set_agent_id`).
pub fn teammate(game_type: GameType, seat: usize) -> Item {
    match game_type {
        GameType::Team | GameType::TeamRadio => Item::agent((seat + 2) % 4),
        GameType::Ffa | GameType::OneVsOne => Item::AgentDummy,
    }
}

/// The enemies of `seat` in a game of `game_type`, in the reference's order.
pub fn enemies(game_type: GameType, seat: usize) -> ArrayVec<Item, 3> {
    use Item::{Agent0 as A0, Agent1 as A1, Agent2 as A2, Agent3 as A3, AgentDummy as D};
    const FFA: [[Item; 3]; 4] = [[A1, A2, A3], [A0, A2, A3], [A0, A1, A3], [A0, A1, A2]];
    const TEAM: [[Item; 3]; 4] = [[A1, A3, D], [A0, A2, D], [A1, A3, D], [A0, A2, D]];
    match game_type {
        GameType::Ffa => ArrayVec::from(FFA[seat]),
        GameType::Team | GameType::TeamRadio => ArrayVec::from(TEAM[seat]),
        GameType::OneVsOne => {
            let mut out = ArrayVec::new();
            out.push(if seat == 0 { A1 } else { A0 });
            out
        }
    }
}
