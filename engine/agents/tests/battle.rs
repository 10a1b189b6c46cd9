//! Agents at scale: SimpleAgent's statistics against the reference's, SmartSimple's
//! suicides against SimpleAgent's, battles that do not depend on threads, replays that
//! re-simulate.

use agents::battle::{self, BattleSpec, Rate, Summary};
use agents::pyrandom::PyRandom;
use agents::safety;
use agents::simple::SimpleAgent;
use agents::smart::SmartSimpleAgent;
use agents::Agent;
use rules::{Config, Game, State};
use std::path::PathBuf;

fn spec(config: Config, agents: &str, games: usize, threads: usize) -> BattleSpec {
    BattleSpec {
        options: Default::default(),
        game: Game::new(config).unwrap(),
        agents: agents.split(',').map(String::from).collect(),
        games,
        seed: 2024,
        threads,
        replays: false,
    }
}

fn play(spec: &BattleSpec) -> (Summary, Vec<battle::GameRecord>) {
    let (summary, records, _) = battle::run(spec, &|_| {}).unwrap();
    (summary, records)
}

/// How far (in standard errors of the difference) our figure may lie from the
/// reference's: two-sided 99.9%. Both sides are samples: a check against the reference's
/// interval alone, at 95% for each of several figures, failed for a quarter of the
/// generators' streams (a new draw order of the fast SimpleAgent failed it, and 2,000 more
/// reference games then showed the reference's old tie figure to be the low one).
const Z: f64 = 3.29;

/// Reference figures: games played, counts per outcome, mean length.
struct Reference {
    games: f64,
    mean_steps: f64,
}

/// Our rate against the reference's `count` of `of.games`, as two binomial samples.
fn assert_rate_agrees(name: &str, ours: &Rate, ours_games: usize, count: f64, of: &Reference) {
    let (n1, n2) = (ours_games as f64, of.games);
    let reference = count / n2;
    let pooled = (ours.count as f64 + count) / (n1 + n2);
    let se = (pooled * (1.0 - pooled) * (1.0 / n1 + 1.0 / n2)).sqrt();
    assert!(
        (ours.rate - reference).abs() <= Z * se,
        "{name}: ours {:.3} over {n1} games, the reference's {reference:.3} over {n2}: more than {Z} standard errors ({se:.4}) apart",
        ours.rate,
    );
}

/// Our mean length against the reference's, with the spread of our lengths standing in
/// for the reference's (which was not recorded).
fn assert_length_agrees(records: &[battle::GameRecord], of: &Reference) {
    let reference = of.mean_steps;
    let n = records.len() as f64;
    let mean = records.iter().map(|r| r.steps as f64).sum::<f64>() / n;
    let var = records
        .iter()
        .map(|r| (r.steps as f64 - mean).powi(2))
        .sum::<f64>()
        / (n - 1.0);
    let se = (var * (1.0 / n + 1.0 / of.games)).sqrt();
    assert!(
        (mean - reference).abs() <= Z * se,
        "mean length {mean:.1} over {n} games, the reference's {reference} over {}: more than {Z} standard errors ({se:.1}) apart",
        of.games
    );
}

#[test]
fn simple_agents_in_team_play_like_the_reference() {
    const GAMES: usize = 3000;
    let (s, records) = play(&spec(
        Config::team(),
        "simple,simple,simple,simple",
        GAMES,
        2,
    ));
    eprintln!("{}", s.table());
    // The reference over 2,610 games: 210 (the figures of the issue that asked for this
    // test: 0.476, 0.390, 0.133 ties, 318.5 steps), 400 (`tools/reference_stats.py --env
    // PommeTeamCompetition-v0 --games 400 --seed 12`: wins 200/158, 42 ties, 285.4 steps)
    // and 2,000 (`--games 2000 --seed 21`: wins 988/704, 308 ties, 305.0 steps), pooled.
    let reference = Reference {
        games: 2610.0,
        mean_steps: (210.0 * 318.5 + 400.0 * 285.4 + 2000.0 * 304.997) / 2610.0,
    };
    let [team0, team1, ties] = [
        100.0 + 200.0 + 988.0,
        82.0 + 158.0 + 704.0,
        28.0 + 42.0 + 308.0,
    ];
    assert_rate_agrees("team 0 wins", &s.wins[0], GAMES, team0, &reference);
    assert_rate_agrees("team 1 wins", &s.wins[1], GAMES, team1, &reference);
    assert_rate_agrees("ties", &s.ties, GAMES, ties, &reference);
    assert_length_agrees(&records, &reference);
}

#[test]
fn simple_agents_in_ffa_play_like_the_reference() {
    // The reference over 500 games, measured with `tools/reference_stats.py --env
    // PommeFFACompetition-v0 --games 500 --seed 11`: wins 124/76/98/81, 121 ties, 383.3
    // steps. (An earlier 210-game figure gave seat 0 0.300, which 500 games do not bear out.)
    let reference = Reference {
        games: 500.0,
        mean_steps: 383.3,
    };
    const GAMES: usize = 3000;
    let (s, records) = play(&spec(
        Config::ffa(),
        "simple,simple,simple,simple",
        GAMES,
        2,
    ));
    eprintln!("{}", s.table());
    for (seat, wins) in [124.0, 76.0, 98.0, 81.0].into_iter().enumerate() {
        assert_rate_agrees(
            &format!("seat {seat} wins"),
            &s.wins[seat],
            GAMES,
            wins,
            &reference,
        );
    }
    assert_rate_agrees("ties", &s.ties, GAMES, 121.0, &reference);
    assert_length_agrees(&records, &reference);
}

#[test]
fn smart_simple_kills_itself_less_often_than_simple() {
    let (simple, _) = play(&spec(
        Config::team(),
        "simple,simple,simple,simple",
        1000,
        2,
    ));
    let (smart, _) = play(&spec(
        Config::team(),
        "smart_simple,smart_simple,smart_simple,smart_simple",
        1000,
        2,
    ));
    let (a, b): (usize, usize) = (simple.suicides.iter().sum(), smart.suicides.iter().sum());
    eprintln!("suicides over 1000 Team games: SimpleAgent {a}, SmartSimple {b}");
    assert!(
        b * 10 < a * 8,
        "SmartSimple {b} suicides vs SimpleAgent {a}"
    );
    // Against opponents that stand still, the filter's assumptions hold exactly: no suicides.
    let (alone, _) = play(&spec(
        Config::ffa(),
        "smart_simple,static,static,static",
        300,
        2,
    ));
    assert_eq!(alone.suicides[0], 0);
    let (alone, _) = play(&spec(Config::ffa(), "simple,static,static,static", 300, 2));
    assert!(
        alone.suicides[0] > 50,
        "SimpleAgent alone: {}",
        alone.suicides[0]
    );
}

#[test]
fn smart_simple_survives_positions_where_simple_walks_into_certain_death() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../tests/fixtures/suicide_positions.jsonl");
    let text = std::fs::read_to_string(path).unwrap();
    let mut checked = 0;
    for line in text.lines() {
        let state = State::from_json(line, Config::ffa().rules).unwrap();
        let obs = state.observation(0);
        let simple_choice = SimpleAgent::new(PyRandom::seeded(0)).act(&obs);
        assert!(
            safety::is_suicidal(&obs, simple_choice),
            "step {}",
            state.step_count
        );
        let smart_choice = SmartSimpleAgent::new(PyRandom::seeded(0)).act(&obs);
        assert!(!safety::is_suicidal(&obs, smart_choice));
        assert!(!safety::survives_standing_opponents(
            &state,
            0,
            &mut SimpleAgent::new(PyRandom::seeded(0)),
            40
        ));
        assert!(safety::survives_standing_opponents(
            &state,
            0,
            &mut SmartSimpleAgent::new(PyRandom::seeded(0)),
            40
        ));
        checked += 1;
    }
    assert_eq!(checked, 5);
}

#[test]
fn smart_simple_nobomb_never_lays_a_bomb() {
    let game = Game::new(Config::team()).unwrap();
    let mut agent = SmartSimpleAgent::no_bomb(PyRandom::seeded(1));
    let mut state = game.new_initial_state(5);
    for _ in 0..300 {
        let a = agent.act(&state.observation(0));
        assert_ne!(a, rules::Action::Bomb);
        if state
            .step(&[
                a,
                rules::Action::Stop,
                rules::Action::Stop,
                rules::Action::Stop,
            ])
            .done
        {
            break;
        }
    }
}

#[test]
fn a_battle_does_not_depend_on_the_number_of_threads() {
    let (_, one) = play(&spec(
        Config::team(),
        "smart_simple,simple,random,static",
        40,
        1,
    ));
    let (_, two) = play(&spec(
        Config::team(),
        "smart_simple,simple,random,static",
        40,
        2,
    ));
    assert_eq!(one, two);
}

#[test]
fn replays_resimulate_to_the_recorded_result() {
    let mut s = spec(
        Config::team(),
        "simple,smart_simple,simple,smart_simple",
        6,
        2,
    );
    s.replays = true;
    let (_, records, replays) = battle::run(&s, &|_| {}).unwrap();
    assert_eq!(replays.len(), 6);
    for (record, replay) in records.iter().zip(&replays) {
        let json = serde_json::to_string(replay).unwrap();
        let back: rules::replay::Replay = serde_json::from_str(&json).unwrap();
        let (state, outcome) = back.resimulate().unwrap();
        let outcome = outcome.expect("games have steps");
        assert!(outcome.done);
        assert_eq!(state.step_count, record.steps);
        assert_eq!(outcome.rewards(), &replay.reward[..]);
        assert_eq!(outcome.info.winners.to_vec(), record.winners);
        assert_eq!(replay.mode, "PommeTeamCompetition-v0");
        assert_eq!(replay.board.len(), 11);
    }
}

#[test]
fn unknown_agent_names_are_refused_before_any_game() {
    let err = battle::run(
        &spec(Config::team(), "simple,simpel,simple,simple", 5, 1),
        &|_| {},
    )
    .unwrap_err();
    assert!(err
        .to_string()
        .starts_with("unknown agent 'simpel': known agents are static, random"));
}
