//! The hunt study: why games against a passive opponent end in ties. Measured from the
//! true state of each evaluation game (an analysis, not a training signal): when the
//! first opponent died, and over the *hunt* (the steps after that while the other still
//! lives, or the whole game when none died) whether the learning team saw its prey,
//! how near it came, how many bombs it laid, how often the prey stood in their reach, and
//! what the shaped reward paid the team per quarter of the game.

use arrayvec::ArrayVec;
use features::reward::blast_cells;
use rules::{Position, State};
use serde::Serialize;

/// Steps per quarter of the reference's 800-step game.
const QUARTER: u32 = 200;
/// An observation sees `VIEW` cells each way (the reference's 9 × 9 window).
const VIEW: u8 = 4;

/// One game's hunt.
#[derive(Clone, Debug, Default, Serialize)]
pub struct Hunt {
    /// The learning team's seats, and the opponents'.
    #[serde(skip)]
    team: [usize; 2],
    #[serde(skip)]
    opponents: [usize; 2],
    /// The step the first opponent died in.
    pub first_kill: Option<u32>,
    /// Steps of the hunt.
    pub steps: u32,
    /// Hunt steps with a living opponent in a living learning seat's view.
    pub in_view: u32,
    /// Sum over hunt steps of the least Manhattan distance between a living learning seat
    /// and a living opponent.
    pub distance: u64,
    /// Bombs the learning team laid during the hunt.
    pub bombs: u32,
    /// Hunt steps with a living opponent inside the blast of a learning team's bomb.
    pub threatened: u32,
    /// The intermediate reward `T` both learning seats earned, per 200-step quarter.
    pub reward_by_quarter: [f32; 4],
}

impl Hunt {
    /// The hunt of the team on seats `team` for the opponents on seats `opponents`.
    pub fn new(team: [usize; 2], opponents: [usize; 2]) -> Hunt {
        Hunt {
            team,
            opponents,
            ..Hunt::default()
        }
    }

    /// After a step: adds it to the hunt while the hunt is on, `t` being the intermediate
    /// reward the two learning seats earned in it.
    pub fn observe(&mut self, state: &State, t: f32) {
        let quarter = ((state.step_count.saturating_sub(1)) / QUARTER).min(3) as usize;
        self.reward_by_quarter[quarter] += t;
        let prey = living(state, self.opponents);
        if self.first_kill.is_none() && prey.len() < self.opponents.len() {
            // The hunt for the last one starts now: what came before is forgotten.
            *self = Hunt {
                first_kill: Some(state.step_count),
                reward_by_quarter: self.reward_by_quarter,
                ..Hunt::new(self.team, self.opponents)
            };
        }
        let hunters = living(state, self.team);
        if prey.is_empty() || hunters.is_empty() {
            return;
        }
        self.steps += 1;
        if hunters
            .iter()
            .any(|h| prey.iter().any(|&p| h.sees(p, VIEW)))
        {
            self.in_view += 1;
        }
        self.distance += hunters
            .iter()
            .flat_map(|h| prey.iter().map(|&p| h.manhattan(p)))
            .min()
            .unwrap_or(0) as u64;
        let team = self.team;
        let ours = || {
            state
                .bombs
                .iter()
                .filter(move |b| team.contains(&(b.bomber as usize)))
        };
        // A bomb shows life 9 after the step it was laid in.
        self.bombs += ours().filter(|b| b.life == 9 && b.moving.is_none()).count() as u32;
        let reached = ours().any(|b| {
            blast_cells(&state.board, b.position, b.blast_strength)
                .iter()
                .any(|c| prey.contains(c))
        });
        self.threatened += reached as u32;
    }
}

/// Where the living agents of `seats` stand.
fn living(state: &State, seats: [usize; 2]) -> ArrayVec<Position, 2> {
    seats
        .iter()
        .filter(|&&s| state.agents[s].alive)
        .map(|&s| state.agents[s].position)
        .collect()
}

/// The hunts of one kind of game (the wins, the ties or the losses against an opponent).
#[derive(Clone, Debug, Default, Serialize)]
pub struct HuntSummary {
    pub games: u64,
    /// Games in which an opponent died.
    pub one_killed: u64,
    /// Mean step of the first kill, over the games with one.
    pub first_kill_step: f64,
    /// Fractions of the hunt steps (pooled) with prey in view, and with prey in a bomb's
    /// reach; bombs laid per 100 hunt steps; mean least distance to the prey.
    pub in_view: f64,
    pub threatened: f64,
    pub bombs_per_100: f64,
    pub distance: f64,
    /// Mean `T` per game in each quarter (both seats together).
    pub reward_by_quarter: [f64; 4],
}

impl HuntSummary {
    /// Pools `hunts`.
    pub fn of<'a>(hunts: impl IntoIterator<Item = &'a Hunt>) -> HuntSummary {
        let mut s = HuntSummary::default();
        let (mut steps, mut in_view, mut threatened, mut bombs, mut distance) = (0u64, 0, 0, 0, 0);
        let mut kill_steps = 0u64;
        for h in hunts {
            s.games += 1;
            if let Some(k) = h.first_kill {
                s.one_killed += 1;
                kill_steps += k as u64;
            }
            steps += h.steps as u64;
            in_view += h.in_view as u64;
            threatened += h.threatened as u64;
            bombs += h.bombs as u64;
            distance += h.distance;
            for (q, r) in s.reward_by_quarter.iter_mut().zip(h.reward_by_quarter) {
                *q += r as f64;
            }
        }
        let ratio = |a: u64, b: u64| if b == 0 { 0.0 } else { a as f64 / b as f64 };
        s.first_kill_step = ratio(kill_steps, s.one_killed);
        s.in_view = ratio(in_view, steps);
        s.threatened = ratio(threatened, steps);
        s.bombs_per_100 = 100.0 * ratio(bombs, steps);
        s.distance = ratio(distance, steps);
        let games = s.games.max(1) as f64;
        for q in &mut s.reward_by_quarter {
            *q /= games;
        }
        s
    }
}

/// The hunt table (Markdown): one row per opponent and result.
pub fn markdown(rows: &[(String, &'static str, HuntSummary)]) -> String {
    let mut md = String::from(
        "| opponent | result | games | an opponent killed | first kill (step) | prey in view | prey in reach | bombs / 100 steps | distance | T by quarter |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for (opponent, result, s) in rows {
        if s.games == 0 {
            continue;
        }
        let q = s.reward_by_quarter;
        md += &format!(
            "| {opponent} | {result} | {} | {:.2} | {:.0} | {:.3} | {:.3} | {:.2} | {:.1} | {:.3} / {:.3} / {:.3} / {:.3} |\n",
            s.games,
            s.one_killed as f64 / s.games as f64,
            s.first_kill_step,
            s.in_view,
            s.threatened,
            s.bombs_per_100,
            s.distance,
            q[0],
            q[1],
            q[2],
            q[3]
        );
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;
    use rules::{Action, Config};

    #[test]
    fn a_hunt_starts_at_the_first_kill_and_counts_what_it_sees() {
        // Seat 1 stands in the blast of seat 0's bomb; seat 3 is far away in its corner.
        let mut state = State::from_picture(
            Config::team().rules,
            &[
                ". . . . . . . . . . .",
                ". 0 . 1 . . . . . . .",
                ". . . . . . . . . . .",
                ". . . . . . . . . . .",
                ". . . . . . . . . . .",
                ". . . . . . . . . . .",
                ". . . . . . . . . . .",
                ". . . . . . . . . . .",
                ". . . . . . . . . . .",
                ". . . . . . . . . . .",
                "2 . . . . . . . . . 3",
            ],
        )
        .unwrap();
        state.agents[0].blast_strength = 3;
        let mut hunt = Hunt::new([0, 2], [1, 3]);
        let script = [Action::Bomb, Action::Down, Action::Down];
        for i in 0..12 {
            let mut actions = [Action::Stop; 4];
            actions[0] = script.get(i).copied().unwrap_or(Action::Stop);
            state.step(&actions);
            hunt.observe(&state, 0.01);
            if i == 0 {
                // Before any kill the hunt is the whole game: the bomb just laid has
                // seat 1, three cells away, in view and in its reach.
                assert_eq!(
                    (hunt.steps, hunt.bombs, hunt.threatened, hunt.in_view),
                    (1, 1, 1, 1)
                );
                assert_eq!(hunt.distance, 2);
            }
        }
        assert!(!state.agents[1].alive, "the bomb killed seat 1");
        let kill = hunt.first_kill.expect("a kill");
        // The hunt is the kill's step and those after it: seat 3, far in its corner, was
        // never in view or in reach, and no bomb was laid.
        assert_eq!(hunt.steps, 12 - kill + 1);
        assert_eq!((hunt.bombs, hunt.threatened, hunt.in_view), (0, 0, 0));
        assert!(hunt.distance >= 9 * hunt.steps as u64);
        assert!((hunt.reward_by_quarter[0] - 0.12).abs() < 1e-5);
        let s = HuntSummary::of([&hunt]);
        assert_eq!((s.games, s.one_killed), (1, 1));
        assert_eq!(s.first_kill_step, kill as f64);
        let md = markdown(&[("static".into(), "win", s)]);
        assert!(md.contains("| static | win | 1 | 1.00 |"), "{md}");
    }
}
