"""``VecEnv``: shapes, auto-reset, the learners' actions played, rewards and flags
consistent with each game's end, determinism across thread counts, and clear errors."""

import numpy as np
import pytest

import pommer
from pommer._engine import feature_layouts


def run(env, steps, seed=0):
    rng = np.random.default_rng(seed)
    env.reset()
    out = []
    for _ in range(steps):
        f, r, te, tr = env.step(rng.integers(0, 6, (env.num_envs, len(env.learners))))
        out.append((f.copy(), r.copy(), te.copy(), tr.copy(), env.result.copy()))
    return out


def test_shapes_and_layouts():
    rows = dict(feature_layouts())
    for features in ("egocentric", "egocentric_memory", "egocentric_memory_bombers", "board"):
        env = pommer.VecEnv(8, "team", opponents="random", features=features)
        f = env.reset()
        assert f.shape == (8, 2, rows[features]) and f.dtype == np.float32
        assert env.learners == [0, 2]
    assert pommer.VecEnv(4, "ffa", opponents="static").learners == [0]
    solo = pommer.VecEnv(4, "team", opponents="static", learners=[1], teammate="simple")
    assert solo.seats == ["static", None, "static", "simple"]


def test_games_end_reset_and_pay_as_their_outcome():
    env = pommer.VecEnv(32, "ffa", opponents="random", features="egocentric", seed=3)
    ended = 0
    for f, r, te, tr, result in run(env, 400):
        done = te[:, 0] | tr[:, 0]
        assert not (te & tr).any()
        # The game's reward is paid only when it ends: +1 to a winner, -1 otherwise.
        assert (r[~done] == 0).all()
        assert set(np.unique(r[done])) <= {-1.0, 1.0}
        assert ((result == 0) == (done & (r[:, 0] == 1))).all()
        assert (result[~done] == 3).all()
        ended += int(done.sum())
        # Reset at once: the new game's first rows are the game's step 0, its last
        # rows in final_features.
        assert (f[done, 0, :] != env.final_features[done, 0, :]).any(axis=1).all()
    assert ended > 20


def test_learners_actions_are_played():
    env = pommer.VecEnv(4, "ffa", opponents="static", features="board", seed=1)
    f = env.reset()
    # `ammo` is a scalar at 2420 of the board layout (ammo / 10); a bomb takes one.
    before = f[:, 0, 2420].copy()
    f, *_ = env.step(np.full((4, 1), 5))
    assert np.allclose(f[:, 0, 2420], before - 0.1)


def test_dead_learners_are_inactive_until_their_game_ends():
    env = pommer.VecEnv(16, "team", opponents="static", features="egocentric", seed=2)
    env.reset()
    stay = np.zeros((16, 2), dtype=np.int64)
    stay[:, 0] = 5  # seat 0 bombs itself at step one; seat 2 stands still
    _, r, te, tr = env.step(stay)
    stay[:, 0] = 0
    dead_seen = False
    for _ in range(12):
        _, r, te, tr = env.step(stay)
        active = env.active
        if not active[:, 0].all():
            dead_seen = True
            # The game goes on (its teammate lives): no termination, no reward yet.
            assert not (te | tr)[~active[:, 0]].any()
    assert dead_seen


def test_same_seed_same_games_whatever_the_threads():
    kw = dict(num_envs=12, mode="team", opponents="simple", features="egocentric_memory",
              seed=9, reward="shaped")
    a = run(pommer.VecEnv(threads=1, **kw), 120)
    b = run(pommer.VecEnv(threads=2, **kw), 120)
    for x, y in zip(a, b):
        for u, v in zip(x, y):
            assert np.array_equal(u, v)
    c = run(pommer.VecEnv(**{**kw, "seed": 10}), 120)
    assert not all(np.array_equal(x[0], y[0]) for x, y in zip(a, c))


def test_shaped_rewards_pay_during_the_game():
    env = pommer.VecEnv(16, "team", opponents="static", features="egocentric",
                        reward="shaped", seed=4)
    paid = sum((r > 0).sum() for _, r, te, tr, _ in run(env, 50))
    assert paid > 0  # new cells visited pay 0.01 each


def test_bad_arguments_are_refused_with_a_clear_error():
    env = pommer.VecEnv(4, "team", opponents="static")
    env.reset()
    with pytest.raises(ValueError, match=r"shape \(4, 3\), this env needs \(4, 2\)"):
        env.step(np.zeros((4, 3), dtype=np.int64))
    with pytest.raises(ValueError, match=r"game 1: actions\[0\]: 6 is not an action"):
        env.step(np.array([[0, 0], [6, 0], [0, 0], [0, 0]]))
    with pytest.raises(ValueError, match="unknown feature layout"):
        pommer.VecEnv(4, "team", features="pixels")
    with pytest.raises(ValueError, match="reward: 'dense'"):
        pommer.VecEnv(4, "team", reward="dense")
    with pytest.raises(ValueError, match="unknown env"):
        pommer.VecEnv(4, "PommeRadio-v9")
    with pytest.raises(ValueError, match="opponents: 3 given for 2 enemy seats"):
        pommer.VecEnv(4, "team", opponents=["static"] * 3)


def test_the_example_steps_a_vec_env():
    import pathlib, runpy, sys
    example = pathlib.Path(__file__).resolve().parents[1] / "examples" / "vec_env_steps.py"
    sys.argv = [str(example), "--steps", "2000"]
    stats = runpy.run_path(str(example), run_name="__main__")["STATS"]
    assert stats["steps"] == 2000 and stats["games_ended"] > 0


# -- the radio game -------------------------------------------------------------------------

def radio_space():
    """The reference's radio action space."""
    from gymnasium.spaces import Discrete, Tuple
    return Tuple((Discrete(6), Discrete(8), Discrete(8)))


def one_hot(words):
    """The message block of an egocentric_memory_message row for ``words``."""
    block = np.zeros(16, np.float32)
    if tuple(words) != (0, 0):
        block[words[0]] = block[8 + words[1]] = 1.0
    return block


def test_radio_words_of_a_learner_reach_its_teammates_next_rows():
    env = pommer.VecEnv(3, "radio", opponents="static", seed=1)
    assert env.env_id == "PommeRadioCompetition-v2" and env.learners == [0, 2]
    assert env.features == "egocentric_memory_message" and env.row_len == 1659
    assert env.action_space == radio_space()
    f = env.reset()
    assert f.shape == (3, 2, 1659) and (env.messages == 0).all() and (f[:, :, -16:] == 0).all()
    actions = np.zeros((3, 2, 3), dtype=np.int64)
    actions[:, 0, 1:] = [[1, 2], [7, 0], [0, 5]]   # seat 0's words, per game
    actions[:, 1, 1:] = [[3, 6], [4, 4], [0, 0]]   # seat 2's
    f, *_ = env.step(actions)
    # Seat 2 (learner 1) hears seat 0's words, seat 0 hears seat 2's.
    assert env.messages[:, 1].tolist() == [[1, 2], [7, 0], [0, 5]]
    assert env.messages[:, 0].tolist() == [[3, 6], [4, 4], [0, 0]]
    for i in range(3):
        for k in range(2):
            assert np.array_equal(f[i, k, -16:], one_hot(env.messages[i, k]))
    assert env.observation(0, 2)["message"] == (1, 2)
    assert env.observation(1, 0)["message"] == (4, 4)
    # A new game starts silent, whatever the last one's words were.
    f = env.reset()
    assert (env.messages == 0).all() and (f[:, :, -16:] == 0).all()
    f, *_ = env.step(actions)
    assert env.messages[:, 1].tolist() == [[1, 2], [7, 0], [0, 5]]
    # Action ids alone are silence; int32 as well as int64; one learner's (num_envs, 3).
    f, *_ = env.step(np.zeros((3, 2), dtype=np.int32))
    assert (env.messages == 0).all() and (f[:, :, -16:] == 0).all()
    solo = pommer.VecEnv(2, "radio", opponents="static", learners=[1], teammate="static")
    solo.reset()
    solo.step(np.array([[0, 6, 1], [0, 2, 3]]))
    assert [solo.observation(i, 3)["message"] for i in range(2)] == [(6, 1), (2, 3)]


def test_radio_words_of_a_talking_engine_teammate_reach_the_learner():
    def heard(teammate, seed):
        env = pommer.VecEnv(4, "radio", opponents="simple", learners=[0], teammate=teammate,
                            seed=seed)
        f = env.reset()
        out = []
        for _ in range(40):
            f, *_ = env.step(np.zeros((4, 1), dtype=np.int64))
            for i in range(4):
                assert np.array_equal(f[i, 0, -16:], one_hot(env.messages[i, 0]))
                # What the learner's row holds is what the teammate sent.
                assert env.observation(i, 0)["message"] == tuple(env.messages[i, 0])
            out.append(env.messages.copy())
        return np.array(out)

    talk = heard("talker", 5)
    assert len({tuple(m) for m in talk.reshape(-1, 2)}) > 20   # random words, 64 pairs
    assert np.array_equal(talk, heard("talker", 5))           # the same seed, the same words
    assert (heard("simple", 5) == 0).all()                     # SimpleAgent is silent


def test_radio_actions_are_checked():
    env = pommer.VecEnv(2, "radio", opponents="static")
    env.reset()
    bad = np.zeros((2, 2, 3), dtype=np.int64)
    bad[1, 0, 2] = 8
    with pytest.raises(ValueError, match=r"game 1: actions\[0\]\[2\]: word 8 is outside 0\.\.=7"):
        env.step(bad)
    bad[1, 0, 2], bad[0, 1, 1] = 0, -1
    with pytest.raises(ValueError, match=r"game 0: actions\[1\]\[1\]: word -1 is outside 0\.\.=7"):
        env.step(bad)
    bad[0, 1] = [6, 0, 0]
    with pytest.raises(ValueError, match=r"game 0: actions\[1\]: 6 is not an action"):
        env.step(bad)
    with pytest.raises(ValueError, match=r"shape \(2, 2, 2\), this env needs \(2, 2\) "
                                         r"\(action ids\) or \(2, 2, 3\)"):
        env.step(np.zeros((2, 2, 2), dtype=np.int64))
    team = pommer.VecEnv(2, "team", opponents="static")
    team.reset()
    with pytest.raises(ValueError, match="words are sent only in radio games"):
        team.step(np.zeros((2, 2, 3), dtype=np.int64))
