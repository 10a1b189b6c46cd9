//! A readable text picture of a board, for `pommer play` and for debugging.

use crate::item::Item;
use crate::state::State;
use std::fmt::Write;

/// One character per item: `.` passage, `#` rigid, `+` wood, `o` bomb, `*` flames, `?` fog,
/// `b`/`r`/`k` the extra-bomb, range and kick power-ups, `0`-`3` agents.
pub fn glyph(item: Item) -> char {
    match item {
        Item::Passage => '.',
        Item::Rigid => '#',
        Item::Wood => '+',
        Item::Bomb => 'o',
        Item::Flames => '*',
        Item::Fog => '?',
        Item::ExtraBomb => 'b',
        Item::IncrRange => 'r',
        Item::Kick => 'k',
        Item::AgentDummy => 'd',
        Item::Agent0 => '0',
        Item::Agent1 => '1',
        Item::Agent2 => '2',
        Item::Agent3 => '3',
    }
}

/// The board of `state`, then a line per agent with its stats and one listing the bombs
/// with the steps each has left.
pub fn render(state: &State) -> String {
    let mut out = String::new();
    let size = state.board.size();
    let _ = writeln!(out, "step {}", state.step_count);
    for r in 0..size {
        for c in 0..size {
            let p = crate::Position::new(r, c);
            let item = state.board.get(p);
            out.push(glyph(item));
            out.push(' ');
        }
        out.pop();
        out.push('\n');
    }
    for (seat, a) in state.agents().iter().enumerate() {
        let _ = writeln!(
            out,
            "agent {seat} {} at {}  ammo {}  blast {}  kick {}",
            if a.alive { "alive" } else { "dead " },
            a.position,
            a.ammo,
            a.blast_strength,
            if a.can_kick { "yes" } else { "no" },
        );
    }
    if !state.bombs.is_empty() {
        let bombs: Vec<String> = state
            .bombs
            .iter()
            .map(|b| format!("{}:{} (agent {})", b.position, b.life, b.bomber))
            .collect();
        let _ = writeln!(out, "bombs {}", bombs.join(", "));
    }
    out
}

/// The legend of [`glyph`]'s characters.
pub const LEGEND: &str =
    ". passage  # rigid  + wood  o bomb  * flames  ? fog  b extra bomb  r range  k kick  0-3 agents";

impl State {
    /// A state drawn as a picture, the inverse of [`render`]'s board: one string per row,
    /// cells separated by spaces or not, in [`glyph`]'s characters (`o` and `*` are not
    /// accepted: add bombs and flames with [`State::add_bomb`] and [`State::add_flame`]).
    /// Agents not drawn are dead. For hand-built positions in tests and examples.
    pub fn from_picture(rules: crate::Rules, rows: &[&str]) -> Result<State, String> {
        let size = rows.len();
        if !(2..=crate::MAX_BOARD_SIZE).contains(&size) {
            return Err(format!(
                "a picture has 2..={} rows, got {size}",
                crate::MAX_BOARD_SIZE
            ));
        }
        let mut state = State::blank(rules, size as u8);
        let n = state.num_agents as usize;
        let mut drawn = [false; crate::MAX_AGENTS];
        for (r, row) in rows.iter().enumerate() {
            let cells: Vec<char> = row.chars().filter(|c| !c.is_whitespace()).collect();
            if cells.len() != size {
                return Err(format!(
                    "row {r} has {} cells, the picture has {size} rows",
                    cells.len()
                ));
            }
            for (c, ch) in cells.into_iter().enumerate() {
                let p = crate::Position::new(r as u8, c as u8);
                let item = crate::item::ALL_ITEMS
                    .into_iter()
                    .find(|&i| {
                        glyph(i) == ch && !matches!(i, Item::Bomb | Item::Flames | Item::AgentDummy)
                    })
                    .ok_or_else(|| format!("row {r} col {c}: '{ch}' is not a picture character"))?;
                if let Some(seat) = item.agent_seat() {
                    if seat >= n || drawn[seat] {
                        return Err(format!(
                            "row {r} col {c}: agent {seat} is not a single seat of this game"
                        ));
                    }
                    drawn[seat] = true;
                    state.place_agent(seat, p);
                } else {
                    state.board.set(p, item);
                }
            }
        }
        for (seat, &d) in drawn.iter().enumerate().take(n) {
            state.agents[seat].alive = d;
        }
        Ok(state)
    }

    /// Puts a still bomb of `bomber` at `p` with `life` steps left and `blast_strength`; the
    /// board shows it unless an agent stands there.
    pub fn add_bomb(&mut self, p: crate::Position, bomber: usize, life: i16, blast_strength: u8) {
        self.bombs.push(crate::Bomb {
            position: p,
            bomber: bomber as u8,
            life,
            blast_strength,
            moving: None,
        });
        if self.board.get(p).agent_seat().is_none() {
            self.board.set(p, Item::Bomb);
        }
    }

    /// Lights a flame at `p` with `life` (2 when new).
    pub fn add_flame(&mut self, p: crate::Position, life: i16) {
        self.flames.push(crate::Flame {
            position: p,
            life,
            owners: 0,
        });
        self.board.set(p, Item::Flames);
    }
}

/// The colour of a cell's background and, for what stands on a cell (a bomb, a power-up,
/// an agent), of the smaller square drawn over it.
fn colours(item: Item) -> ([u8; 3], Option<[u8; 3]>) {
    const PASSAGE: [u8; 3] = [236, 236, 224];
    match item {
        Item::Passage => (PASSAGE, None),
        Item::Rigid => ([84, 84, 92], None),
        Item::Wood => ([164, 116, 64], None),
        Item::Bomb => (PASSAGE, Some([24, 24, 24])),
        Item::Flames => ([250, 140, 20], None),
        Item::Fog => ([176, 176, 184], None),
        Item::ExtraBomb => (PASSAGE, Some([70, 130, 230])),
        Item::IncrRange => (PASSAGE, Some([220, 70, 160])),
        Item::Kick => (PASSAGE, Some([110, 190, 70])),
        Item::AgentDummy => (PASSAGE, Some([128, 128, 128])),
        Item::Agent0 => (PASSAGE, Some([214, 48, 48])),
        Item::Agent1 => (PASSAGE, Some([40, 90, 214])),
        Item::Agent2 => (PASSAGE, Some([236, 150, 20])),
        Item::Agent3 => (PASSAGE, Some([30, 160, 90])),
    }
}

/// The board of `state` as RGB pixels, `cell` pixels a side per cell: row-major, three
/// bytes a pixel, `(size·cell)²` pixels. What stands on a cell is a square of half its side.
pub fn rgb(state: &State, cell: usize) -> Vec<u8> {
    let size = state.board.size() as usize;
    let side = size * cell;
    let mut px = vec![0u8; side * side * 3];
    let (inner_from, inner_to) = (cell / 4, cell - cell / 4);
    for r in 0..size {
        for c in 0..size {
            let item = state.board.get(crate::Position::new(r as u8, c as u8));
            let (back, front) = colours(item);
            for y in 0..cell {
                for x in 0..cell {
                    let inner =
                        (inner_from..inner_to).contains(&y) && (inner_from..inner_to).contains(&x);
                    let colour = match front {
                        Some(f) if inner => f,
                        _ => back,
                    };
                    let at = ((r * cell + y) * side + c * cell + x) * 3;
                    px[at..at + 3].copy_from_slice(&colour);
                }
            }
        }
    }
    px
}
