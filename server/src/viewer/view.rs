//! The JSON the web viewer draws a board from, for live matches (the spectator socket) and
//! replays (`GET /replays/<id>/states`) alike:
//!
//! `{"step":N,"size":11,"board":[121 item ids, row by row],"agents":[{"seat","alive",
//! "row","col","ammo","blast","kick"}],"bombs":[{"row","col","life","blast","bomber"}],
//! "flames":[{"row","col","life"}]}`: the whole board, unfogged (item ids as the
//! reference numbers them: 0 passage, 1 rigid, 2 wood, 3 bomb, 4 flames, 6-8 power-ups,
//! 10-13 agents); radio games add `"radio":[[w1,w2] per seat]`, the words each seat sent
//! with its last action (`[0,0]`: silence).

use rules::replay::Replay;
use rules::State;
use serde_json::{json, Value};

/// The view of `gs` as a JSON value.
pub fn value(gs: &State) -> Value {
    let agents: Vec<Value> = gs
        .agents()
        .iter()
        .enumerate()
        .map(|(seat, a)| {
            json!({
                "seat": seat,
                "alive": a.alive,
                "row": a.position.row,
                "col": a.position.col,
                "ammo": a.ammo,
                "blast": a.blast_strength,
                "kick": a.can_kick,
            })
        })
        .collect();
    let bombs: Vec<Value> = gs
        .bombs
        .iter()
        .map(|b| {
            json!({
                "row": b.position.row,
                "col": b.position.col,
                "life": b.life,
                "blast": b.blast_strength,
                "bomber": b.bomber,
            })
        })
        .collect();
    let flames: Vec<Value> = gs
        .flames
        .iter()
        .map(|f| json!({"row": f.position.row, "col": f.position.col, "life": f.life}))
        .collect();
    let mut v = json!({
        "step": gs.step_count,
        "size": gs.board.size(),
        "board": gs.board.cells(),
        "agents": agents,
        "bombs": bombs,
        "flames": flames,
    });
    if gs.rules.game_type.has_radio() {
        v["radio"] = json!(gs.radio[..gs.agents().len()]);
    }
    v
}

/// The view of `gs` as JSON text.
pub fn state(gs: &State) -> String {
    value(gs).to_string()
}

/// The view of every state of a replay, the initial one first; the error names the bad
/// field of the replay.
pub fn replay_states(replay: &Replay) -> Result<Vec<Value>, String> {
    let mut out = Vec::with_capacity(replay.actions.len() + 1);
    replay
        .play_back(|gs| out.push(value(gs)))
        .map_err(|e| e.to_string())?;
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rules::Action;

    #[test]
    fn views_show_the_board_agents_and_bombs_and_replays_play_again() {
        let game = rules::Game::new(rules::Config::team()).unwrap();
        let mut gs = game.new_initial_state(3);
        let mut replay = Replay::new(game.config(), &gs, vec!["a".into(); 4]);
        let acts = [Action::Bomb, Action::Stop, Action::Stop, Action::Stop];
        for _ in 0..3 {
            gs.step(&acts);
            replay.push(&acts[..4], None);
        }
        let v = value(&gs);
        assert_eq!(v["step"], 3);
        assert_eq!(v["board"].as_array().unwrap().len(), 121);
        assert_eq!(v["agents"].as_array().unwrap().len(), 4);
        assert_eq!(v["bombs"][0]["bomber"], 0);
        let states = replay_states(&replay).unwrap();
        assert_eq!(states.len(), 4);
        assert_eq!(states[3], v);
        assert_eq!(states[0]["step"], 0);
    }
}
