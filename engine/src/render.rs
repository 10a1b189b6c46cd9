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
