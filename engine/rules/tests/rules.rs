//! One test per rule of the reference forward model, on hand-drawn positions.

use rules::{Action, Config, GameResult, HiddenItem, Item, Position, Rules, State};
use Action::{Bomb as B, Down as D, Left as L, Right as R, Stop as S, Up as U};

fn team() -> Rules {
    Config::team().rules
}

fn ffa() -> Rules {
    Config::ffa().rules
}

fn p(row: u8, col: u8) -> Position {
    Position::new(row, col)
}

fn pic(rules: Rules, rows: &[&str]) -> State {
    State::from_picture(rules, rows).expect("valid picture")
}

/// Steps with the given actions for seats 0, 1, 2, 3.
fn step(s: &mut State, a: [Action; 4]) -> rules::Outcome {
    s.step(&a)
}

fn flame_cells(s: &State) -> Vec<Position> {
    let mut v: Vec<Position> = s.flames.iter().map(|f| f.position).collect();
    v.sort();
    v.dedup();
    v
}

const OPEN5: [&str; 5] = [
    ". . . . .",
    ". 0 . . .",
    ". . . . .",
    ". . . 1 .",
    ". . . . .",
];

#[test]
fn an_agent_moves_one_cell_and_the_board_follows() {
    let mut s = pic(team(), &OPEN5);
    step(&mut s, [R, S, S, S]);
    assert_eq!(s.agents[0].position, p(1, 2));
    assert_eq!(s.board.get(p(1, 2)), Item::Agent0);
    assert_eq!(s.board.get(p(1, 1)), Item::Passage);
}

#[test]
fn walls_and_the_board_edge_block_movement() {
    let mut s = pic(
        team(),
        &[
            "0 # . . .",
            "+ . . . .",
            ". . . . .",
            ". . . 1 .",
            ". . . . .",
        ],
    );
    for a in [U, L, R, D] {
        step(&mut s, [a, S, S, S]);
        assert_eq!(s.agents[0].position, p(0, 0), "{a} moved the agent");
    }
    assert_eq!(s.board.get(p(0, 1)), Item::Rigid);
    assert_eq!(s.board.get(p(1, 0)), Item::Wood);
}

#[test]
fn two_agents_wanting_one_cell_both_stay() {
    let mut s = pic(
        team(),
        &[
            ". . . . .",
            ". 0 . 1 .",
            ". . . . .",
            ". . . . .",
            ". . . . .",
        ],
    );
    step(&mut s, [R, L, S, S]);
    assert_eq!(
        (s.agents[0].position, s.agents[1].position),
        (p(1, 1), p(1, 3))
    );
}

#[test]
fn agents_swapping_cells_both_stay() {
    let mut s = pic(
        team(),
        &[
            ". . . . .",
            ". 0 1 . .",
            ". . . . .",
            ". . . . .",
            ". . . . .",
        ],
    );
    step(&mut s, [R, L, S, S]);
    assert_eq!(
        (s.agents[0].position, s.agents[1].position),
        (p(1, 1), p(1, 2))
    );
}

#[test]
fn an_agent_follows_an_agent_that_moves_away() {
    let mut s = pic(
        team(),
        &[
            ". . . . .",
            ". 0 1 . .",
            ". . . . .",
            ". . . . .",
            ". . . . .",
        ],
    );
    step(&mut s, [R, R, S, S]);
    assert_eq!(
        (s.agents[0].position, s.agents[1].position),
        (p(1, 2), p(1, 3))
    );
}

#[test]
fn an_agent_walking_into_a_standing_agent_stays() {
    let mut s = pic(
        team(),
        &[
            ". . . . .",
            ". 0 1 . .",
            ". . . . .",
            ". . . . .",
            ". . . . .",
        ],
    );
    step(&mut s, [R, S, S, S]);
    assert_eq!(
        (s.agents[0].position, s.agents[1].position),
        (p(1, 1), p(1, 2))
    );
}

#[test]
fn laying_a_bomb_spends_ammo_and_the_bomb_shows_once_the_agent_leaves() {
    let mut s = pic(team(), &OPEN5);
    step(&mut s, [B, S, S, S]);
    assert_eq!(s.agents[0].ammo, 0);
    assert_eq!(s.bombs.len(), 1);
    let b = s.bombs[0];
    assert_eq!(
        (b.position, b.bomber, b.life, b.blast_strength, b.moving),
        (p(1, 1), 0, 9, 2, None)
    );
    assert_eq!(
        s.board.get(p(1, 1)),
        Item::Agent0,
        "the agent hides its bomb"
    );
    step(&mut s, [R, S, S, S]);
    assert_eq!(s.board.get(p(1, 1)), Item::Bomb);
    assert_eq!(s.bombs[0].life, 8);
}

#[test]
fn no_bomb_without_ammo_and_never_two_on_one_cell() {
    let mut s = pic(team(), &OPEN5);
    s.agents[0].ammo = 2;
    s.agents[1].ammo = 0;
    step(&mut s, [B, B, S, S]);
    step(&mut s, [B, S, S, S]);
    assert_eq!(s.bombs.len(), 1);
    assert_eq!(
        s.agents[0].ammo, 1,
        "the second Bomb on the same cell does nothing"
    );
    assert_eq!(s.agents[1].ammo, 0);
}

#[test]
fn a_bomb_explodes_ten_steps_after_it_is_laid_and_gives_its_ammo_back() {
    let mut s = pic(
        team(),
        &[
            ". . . . . . .",
            ". 0 . . . . .",
            ". . . . . . .",
            ". . . . . . .",
            ". . . . . . .",
            ". . . . . 1 .",
            ". . . . . . .",
        ],
    );
    step(&mut s, [B, S, S, S]);
    step(&mut s, [R, S, S, S]);
    step(&mut s, [R, S, S, S]);
    for _ in 3..9 {
        step(&mut s, [S; 4]);
    }
    assert_eq!(s.bombs[0].life, 1);
    assert!(s.flames.is_empty());
    step(&mut s, [S; 4]);
    assert!(s.bombs.is_empty());
    assert_eq!(s.agents[0].ammo, 1);
    assert_eq!(
        flame_cells(&s),
        vec![p(0, 1), p(1, 0), p(1, 1), p(1, 2), p(2, 1)]
    );
    assert!(
        s.agents[0].alive,
        "two cells away is out of a strength-2 blast"
    );
}

#[test]
fn a_blast_reaches_strength_minus_one_cells_burns_wood_and_stops_at_walls() {
    let mut s = pic(
        team(),
        &[
            ". . . . . . .",
            ". . . + . . .",
            ". . . . . . .",
            ". # . . . . .",
            ". . . . . . .",
            ". . . . . . .",
            "0 . . . . . 1",
        ],
    );
    s.add_bomb(p(3, 3), 0, 1, 3);
    step(&mut s, [S; 4]);
    let expected = vec![
        p(1, 3),
        p(2, 3),
        p(3, 2),
        p(3, 3),
        p(3, 4),
        p(3, 5),
        p(4, 3),
        p(5, 3),
    ];
    assert_eq!(flame_cells(&s), expected);
    assert_eq!(
        s.board.get(p(3, 1)),
        Item::Rigid,
        "rigid walls stop and survive blasts"
    );
    assert_eq!(s.board.get(p(1, 3)), Item::Flames, "wood burns");
    assert_eq!(s.board.get(p(0, 3)), Item::Passage, "and stops the blast");
}

#[test]
fn explosions_chain_in_the_same_step() {
    let mut s = pic(
        team(),
        &[
            ". . . . . . .",
            ". . . . . . .",
            ". . . . . . .",
            ". . . . . . .",
            ". . . . . . .",
            ". . . . . . .",
            "0 . . . . . 1",
        ],
    );
    s.add_bomb(p(3, 1), 0, 1, 2);
    s.add_bomb(p(3, 2), 1, 7, 2);
    step(&mut s, [S; 4]);
    assert!(s.bombs.is_empty());
    assert!(
        flame_cells(&s).contains(&p(3, 3)),
        "the chained bomb's blast burns too"
    );
    assert_eq!(s.agents[1].ammo, 2, "both bombers get their ammo back");
}

#[test]
fn flames_burn_for_three_steps_then_reveal_the_hidden_item() {
    let mut s = pic(
        team(),
        &[
            ". . . . .",
            ". . . . .",
            ". . . + .",
            ". . . . .",
            "0 . . . 1",
        ],
    );
    s.items.push(HiddenItem {
        position: p(2, 3),
        item: Item::Kick,
    });
    s.add_bomb(p(2, 2), 0, 1, 2);
    step(&mut s, [S; 4]);
    for life in [2, 1, 0] {
        assert_eq!(
            s.flames
                .iter()
                .find(|f| f.position == p(2, 3))
                .map(|f| f.life),
            Some(life)
        );
        assert_eq!(s.board.get(p(2, 3)), Item::Flames);
        if life > 0 {
            step(&mut s, [S; 4]);
        }
    }
    step(&mut s, [S; 4]);
    assert!(s.flames.is_empty());
    assert_eq!(s.board.get(p(2, 3)), Item::Kick);
    assert!(s.items.is_empty());
}

#[test]
fn flames_destroy_a_power_up_lying_in_the_open() {
    let mut s = pic(
        team(),
        &[
            ". . . . .",
            ". . . . .",
            ". . . b .",
            ". . . . .",
            "0 . . . 1",
        ],
    );
    s.add_bomb(p(2, 2), 0, 1, 2);
    for _ in 0..4 {
        step(&mut s, [S; 4]);
    }
    assert_eq!(s.board.get(p(2, 3)), Item::Passage);
}

#[test]
fn a_second_flame_on_a_hidden_item_loses_it_as_the_reference_does() {
    let mut s = pic(
        team(),
        &[
            ". . . . . .",
            ". . . . . .",
            ". . . + . .",
            ". . . . . .",
            ". . . . . .",
            "0 . . . . 1",
        ],
    );
    s.items.push(HiddenItem {
        position: p(2, 3),
        item: Item::ExtraBomb,
    });
    s.add_bomb(p(2, 2), 0, 1, 2);
    s.add_bomb(p(2, 4), 1, 2, 2);
    step(&mut s, [S; 4]);
    step(&mut s, [S; 4]);
    assert_eq!(s.flames.iter().filter(|f| f.position == p(2, 3)).count(), 2);
    step(&mut s, [S; 4]);
    step(&mut s, [S; 4]);
    assert_eq!(
        s.board.get(p(2, 3)),
        Item::Flames,
        "the later flame still burns"
    );
    assert!(
        s.items.is_empty(),
        "the item was taken when the first flame went out"
    );
    step(&mut s, [S; 4]);
    assert_eq!(s.board.get(p(2, 3)), Item::Passage);
}

#[test]
fn agents_in_a_blast_die_and_walking_into_flames_kills() {
    let mut s = pic(
        ffa(),
        &[
            ". . . . .",
            ". 0 . 1 .",
            ". . . . .",
            ". . 2 . .",
            ". . . . 3",
        ],
    );
    s.add_bomb(p(1, 2), 0, 1, 2);
    step(&mut s, [S; 4]);
    assert!(!s.agents[0].alive && !s.agents[1].alive);
    assert!(
        s.agents[2].alive,
        "two cells below a strength-2 bomb is safe"
    );
    assert_eq!(
        s.board.get(p(1, 1)),
        Item::Flames,
        "a dead agent leaves the board"
    );
    step(&mut s, [S, S, U, S]);
    assert!(
        !s.agents[2].alive,
        "agent 2 walked into the flames at (2, 2)"
    );
    assert_eq!(s.board.get(p(2, 2)), Item::Flames);
}

#[test]
fn picking_up_power_ups() {
    let mut s = pic(
        ffa(),
        &[
            ". . . . .",
            ". 0 b r k",
            ". . . . .",
            ". . . . .",
            "1 . . . .",
        ],
    );
    step(&mut s, [R, S, S, S]);
    assert_eq!(s.agents[0].ammo, 2);
    step(&mut s, [R, S, S, S]);
    assert_eq!(s.agents[0].blast_strength, 3);
    step(&mut s, [R, S, S, S]);
    assert!(s.agents[0].can_kick);
    assert_eq!(s.board.get(p(1, 4)), Item::Agent0);
    assert_eq!(
        s.board.get(p(1, 2)),
        Item::Passage,
        "a picked-up item is gone"
    );
}

#[test]
fn range_is_capped_at_the_view_size_in_team_even_downwards() {
    let mut s = pic(
        team(),
        &[
            ". . . . .",
            ". 0 r . .",
            ". . . . .",
            ". . . . .",
            "1 . . . r",
        ],
    );
    s.agents[0].blast_strength = 4;
    s.agents[1].blast_strength = 8;
    s.place_agent(1, p(4, 3));
    s.board.set(p(4, 0), Item::Passage);
    step(&mut s, [R, R, S, S]);
    assert_eq!(s.agents[0].blast_strength, 4, "capped at the view size 4");
    assert_eq!(
        s.agents[1].blast_strength, 4,
        "the reference's min(strength + 1, cap) lowers 8 to 4"
    );
}

#[test]
fn ammo_never_exceeds_ten() {
    let mut s = pic(
        ffa(),
        &[
            ". . . . .",
            ". 0 b . .",
            ". . . . .",
            ". . . . .",
            "1 . . . .",
        ],
    );
    s.agents[0].ammo = 10;
    step(&mut s, [R, S, S, S]);
    assert_eq!(s.agents[0].ammo, 10);
}

#[test]
fn a_kick_sends_a_bomb_sliding_until_a_wall_stops_it() {
    let mut s = pic(
        ffa(),
        &[
            ". . . . . .",
            ". 0 . . . #",
            ". . . . . .",
            ". . . . . .",
            ". . . . . .",
            "1 . . . . .",
        ],
    );
    s.agents[0].can_kick = true;
    s.add_bomb(p(1, 2), 1, 9, 2);
    step(&mut s, [R, S, S, S]);
    assert_eq!(s.agents[0].position, p(1, 2));
    assert_eq!((s.bombs[0].position, s.bombs[0].moving), (p(1, 3), Some(R)));
    step(&mut s, [S; 4]);
    assert_eq!((s.bombs[0].position, s.bombs[0].moving), (p(1, 4), Some(R)));
    step(&mut s, [S; 4]);
    assert_eq!(
        (s.bombs[0].position, s.bombs[0].moving),
        (p(1, 4), None),
        "the rigid wall stops it"
    );
}

#[test]
fn a_kick_into_an_agent_fails_and_the_kicker_stays() {
    let mut s = pic(
        ffa(),
        &[
            ". . . . .",
            ". 0 . 1 .",
            ". . . . .",
            ". . . . .",
            ". . . . .",
        ],
    );
    s.agents[0].can_kick = true;
    s.add_bomb(p(1, 2), 1, 9, 2);
    step(&mut s, [R, S, S, S]);
    assert_eq!(s.agents[0].position, p(1, 1));
    assert_eq!((s.bombs[0].position, s.bombs[0].moving), (p(1, 2), None));
}

#[test]
fn an_agent_that_cannot_kick_is_stopped_by_a_bomb() {
    let mut s = pic(
        ffa(),
        &[
            ". . . . .",
            ". 0 . . .",
            ". . . . .",
            ". . . . .",
            "1 . . . .",
        ],
    );
    s.add_bomb(p(1, 2), 1, 9, 2);
    step(&mut s, [R, S, S, S]);
    assert_eq!(s.agents[0].position, p(1, 1));
    assert_eq!(s.bombs[0].position, p(1, 2));
}

#[test]
fn a_moving_bomb_bounces_off_a_standing_agent_and_stops() {
    let mut s = pic(
        ffa(),
        &[
            ". . . . .",
            ". 0 . . .",
            ". . . . .",
            ". . . . .",
            "1 . . . .",
        ],
    );
    s.add_bomb(p(1, 3), 1, 9, 2);
    s.bombs[0].moving = Some(L);
    step(&mut s, [S; 4]);
    assert_eq!((s.bombs[0].position, s.bombs[0].moving), (p(1, 2), Some(L)));
    step(&mut s, [S; 4]);
    assert_eq!((s.bombs[0].position, s.bombs[0].moving), (p(1, 2), None));
    assert_eq!(s.agents[0].position, p(1, 1));
}

#[test]
fn bombs_swapping_cells_both_stop() {
    let mut s = pic(
        ffa(),
        &[
            ". . . . .",
            ". . . . .",
            ". . . . .",
            ". . . . .",
            "0 . . . 1",
        ],
    );
    s.add_bomb(p(1, 1), 0, 9, 2);
    s.add_bomb(p(1, 2), 1, 9, 2);
    s.bombs[0].moving = Some(R);
    s.bombs[1].moving = Some(L);
    step(&mut s, [S; 4]);
    assert_eq!((s.bombs[0].position, s.bombs[0].moving), (p(1, 1), None));
    assert_eq!((s.bombs[1].position, s.bombs[1].moving), (p(1, 2), None));
}

#[test]
fn an_agent_walking_into_a_moving_bombs_path_takes_the_cell_first() {
    // Agent and bomb want the same cell: the agent cannot kick, so both go back.
    let mut s = pic(
        ffa(),
        &[
            ". . . . .",
            ". 0 . . .",
            ". . . . .",
            ". . . . .",
            "1 . . . .",
        ],
    );
    s.add_bomb(p(1, 3), 1, 9, 2);
    s.bombs[0].moving = Some(L);
    step(&mut s, [R, S, S, S]);
    assert_eq!(s.agents[0].position, p(1, 1));
    assert_eq!((s.bombs[0].position, s.bombs[0].moving), (p(1, 3), None));
}

#[test]
fn team_outcomes() {
    // Seats 1 and 3 are not drawn, so they are dead: team 0 has won.
    let mut s = pic(
        team(),
        &[
            ". . . . .",
            ". 0 . . .",
            ". . . . .",
            ". . . 2 .",
            ". . . . .",
        ],
    );
    let o = step(&mut s, [S; 4]);
    assert_eq!(
        (o.rewards(), o.done, o.info.result),
        (&[1, -1, 1, -1][..], true, GameResult::Win)
    );
    assert_eq!(o.info.winners.as_slice(), &[0, 2]);

    let mut s = pic(
        team(),
        &[
            ". . . . .",
            ". . 0 . .",
            ". 1 . 3 .",
            ". . 2 . .",
            ". . . . .",
        ],
    );
    let o = step(&mut s, [S; 4]);
    assert_eq!(
        (o.rewards(), o.done, o.info.result),
        (&[0, 0, 0, 0][..], false, GameResult::Incomplete)
    );
    s.step_count = 799;
    let o = step(&mut s, [S; 4]);
    assert_eq!(
        (o.rewards(), o.done, o.info.result),
        (&[-1, -1, -1, -1][..], true, GameResult::Tie)
    );

    let mut s = pic(
        team(),
        &[
            ". . . . .",
            ". . 0 . .",
            ". 1 . 3 .",
            ". . 2 . .",
            ". . . . .",
        ],
    );
    s.add_bomb(p(2, 2), 0, 1, 2);
    let o = step(&mut s, [S; 4]);
    assert!(s.agents().iter().all(|a| !a.alive));
    assert_eq!(
        (o.rewards(), o.done, o.info.result),
        (&[-1, -1, -1, -1][..], true, GameResult::Tie)
    );
}

#[test]
fn ffa_and_one_vs_one_outcomes() {
    let mut s = pic(
        ffa(),
        &[
            ". . . . .",
            ". 0 . . .",
            ". . . . .",
            ". . . 1 .",
            ". . . . 2",
        ],
    );
    let o = step(&mut s, [S; 4]);
    assert_eq!((o.rewards(), o.done), (&[0, 0, 0, -1][..], false));
    s.step_count = 799;
    let o = step(&mut s, [S; 4]);
    assert_eq!(
        (o.rewards(), o.done, o.info.result),
        (&[-1, -1, -1, -1][..], true, GameResult::Tie)
    );

    let mut s = pic(
        ffa(),
        &[
            ". . . . .",
            ". 0 . . .",
            ". . . . .",
            ". . . . .",
            ". . . . .",
        ],
    );
    let o = step(&mut s, [S; 4]);
    assert_eq!(
        (o.rewards(), o.done, o.info.result),
        (&[1, -1, -1, -1][..], true, GameResult::Win)
    );
    assert_eq!(o.info.winners.as_slice(), &[0]);

    let one = Config::one_vs_one().rules;
    let mut s = pic(
        one,
        &[
            ". . . . .",
            ". 0 . . .",
            ". . . . .",
            ". . . 1 .",
            ". . . . .",
        ],
    );
    let o = step(&mut s, [S; 4]);
    assert_eq!((o.rewards(), o.done), (&[0, 0][..], false));
    s.step_count = 799;
    let o = step(&mut s, [S; 4]);
    assert_eq!(
        (o.rewards(), o.info.result),
        (&[-1, -1][..], GameResult::Tie)
    );
}

#[test]
fn a_reset_state_starts_its_game_silent() {
    let game = rules::Game::new(Config::radio()).unwrap();
    let mut state = game.new_initial_state(3);
    state.send(&[Some([1, 2]), Some([3, 4]), Some([5, 6]), Some([7, 7])]);
    state.step(&[S; 4]);
    assert_eq!(
        state.observation(0).message,
        Some([5, 6]),
        "the teammate's words"
    );
    let mut rng = <rand::rngs::SmallRng as rand::SeedableRng>::seed_from_u64(1);
    game.reset(&mut state, &mut rng);
    assert_eq!(state.radio, [[0, 0]; 4]);
    assert_eq!(state.observation(0).message, Some([0, 0]));
}
