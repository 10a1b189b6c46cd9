//! What the `search` agent thinks in a recorded game: plays a replay back, shows the
//! agent of seat SEAT every observation of that seat (so its memory is what it would have
//! been), and from step FROM on prints the board and the world it believes in, the candidates' mean scores and
//! rollouts, and the move it would play beside the one the replay played.
//!
//!     cargo run --release --example search_explain -- REPLAY SEAT FROM [STEPS] [SEARCH_MS]

use agents::search::SearchAgent;
use rules::replay::Replay;
use rules::{render, Observation};

fn main() {
    let mut args = std::env::args().skip(1);
    let path = args.next().expect("REPLAY");
    let seat: usize = args.next().expect("SEAT").parse().expect("SEAT");
    let from: usize = args.next().expect("FROM").parse().expect("FROM");
    let steps: usize = args.next().map_or(5, |a| a.parse().expect("STEPS"));
    let ms: u32 = args.next().map_or(50, |a| a.parse().expect("SEARCH_MS"));
    let text = std::fs::read_to_string(&path).expect("the replay file");
    let replay: Replay = serde_json::from_str(&text).expect("a replay");
    let mut agent = SearchAgent::new(ms, 1);
    let mut obs = Observation::empty(11);
    let mut t = 0;
    replay
        .play_back(|state| {
            if t < replay.actions.len() && t < from + steps && state.agents[seat].alive {
                state.observe_into(seat, &mut obs);
                let plan = agent.plan(&obs);
                if t >= from {
                    println!("{}", render::render(state));
                    println!("believed:\n{}", render::render(agent.believed()));
                    for (a, mean, tries) in &plan.candidates {
                        println!("  {a:?}: mean {mean:.4} over {tries}");
                    }
                    println!("  targets {:?}", plan.targets);
                    let played = replay.actions[t][seat];
                    println!(
                        "  search plays {:?}; the replay played {played}",
                        plan.best()
                    );
                }
            }
            t += 1;
        })
        .expect("a replay that plays back");
}
