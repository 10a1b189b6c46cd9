#!/usr/bin/env python3
"""Hand-made states at the edges of what the reference accepts, played by the reference.

Each case is a state we build here (extreme ammo and blast strength, bombs whose life is 0 or
negative, long-lived and never-dying flames, boards larger than 11, view sizes other than 4),
loaded into the reference env the way it loads states (`env._init_game_state`, then
`reset()`, which calls `set_json_info`), stepped with a fixed action sequence, and written in
the conformance trace format (tests/fixtures/conformance/README.md) so that `pommer conform`
replays it. One difference from the shared traces: `initial_state` is the state as handed to
the reference (what our reader must load the same way), and `reset_state` is what the
reference made of it after `reset()`.

The states we refuse go to refused.jsonl: the state, what the reference does with it (it
plays every one of them; `reference` says how, from running it) and the words our reader's
error must contain.

Run in the reference's venv (../shared/tools/setup_ref.sh):

    python tools/reference_edges.py tests/fixtures/reference_edges
"""
import gzip, json, os, random, sys

import numpy as np
import pommerman
from pommerman import agents, constants

PASSAGE, RIGID, WOOD, BOMB, FLAMES = 0, 1, 2, 3, 4
EXTRA_BOMB, INCR_RANGE, KICK = 6, 7, 8
STOP, UP, DOWN, LEFT, RIGHT, LAY = 0, 1, 2, 3, 4, 5


def plain(x):
    """Numpy values and the reference's enums as plain JSON values (whole floats as ints)."""
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (constants.Item, constants.Action, constants.GameType, constants.Result)):
        return x.value
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, (float, np.floating)):
        f = float(x)
        return int(f) if f.is_integer() else f
    return x


def state_of(env):
    info = env.get_json_info()
    return plain({k: json.loads(v) for k, v in info.items() if k != 'intended_actions'})


def agent(seat, row, col, ammo=1, blast=2, kick=False, alive=True):
    return {'agent_id': seat, 'is_alive': alive, 'position': [row, col], 'ammo': ammo,
            'blast_strength': blast, 'can_kick': kick}


def bomb(bomber, row, col, life, blast=2, moving=None):
    return {'position': [row, col], 'bomber_id': bomber, 'life': life, 'blast_strength': blast,
            'moving_direction': moving}


def flame(row, col, life):
    return {'position': [row, col], 'life': life}


def make_state(size, agent_list, bombs=(), flames=(), items=(), cells=()):
    """A decoded get_json_info() state: passages, then `cells` ((row, col, id) each), and the
    board drawn as the reference draws it between steps (flames, bombs, living agents)."""
    board = [[PASSAGE] * size for _ in range(size)]
    for r, c, v in cells:
        board[r][c] = v
    for f in flames:
        board[f['position'][0]][f['position'][1]] = FLAMES
    for b in bombs:
        board[b['position'][0]][b['position'][1]] = BOMB
    for a in agent_list:
        if a['is_alive']:
            board[a['position'][0]][a['position'][1]] = 10 + a['agent_id']
    return {'board_size': size, 'step_count': 0, 'board': board, 'agents': list(agent_list),
            'bombs': list(bombs), 'flames': list(flames), 'items': [list(i) for i in items]}


def corners(size, **stats):
    """Four agents in the corners, seat order as the reference places them."""
    last = size - 1
    spots = [(0, 0), (last, 0), (last, last), (0, last)]
    return [agent(s, r, c, **stats) for s, (r, c) in enumerate(spots)]


class SeededSimple(agents.SimpleAgent):
    """The reference's SimpleAgent, its `random` re-seeded before each act() with a seed
    the trace records (`rng_seeds`), so that a port can make the same decisions."""
    next_seed = None

    def act(self, obs, action_space):
        random.seed(self.next_seed)
        return super().act(obs, action_space)


#: In place of joint actions: four SimpleAgents choose them, for this many steps at most.
SIMPLE = 'simple'


def tape(n_steps, seats, seed):
    """A fixed pseudo-random action sequence (one joint action per step)."""
    rng = random.Random(seed)
    return [[LAY if rng.random() < 0.12 else rng.randrange(5) for _ in range(seats)]
            for _ in range(n_steps)]


def fill(actions, n_steps, seats=4):
    """`actions` (a dict step -> joint action) with Stop everywhere else."""
    return [actions.get(i, [STOP] * seats) for i in range(n_steps)]


# ---------------------------------------------------------------------------------------
# The cases: (name, env id, agent_view_size override or None, state, joint actions)
# ---------------------------------------------------------------------------------------

def cases():
    out = []
    ffa, team = 'PommeFFACompetition-v0', 'PommeTeamCompetition-v0'

    # Ammo 255: a pickup gives min(256, 10) = 10; a bomb laid from 255 returns to
    # min(255, 10) = 10; untouched, 255 stays.
    a = corners(11)
    a[0].update(ammo=255)
    a[1].update(ammo=255, position=[5, 5])
    a[2].update(ammo=255)
    s = make_state(11, a, cells=[(0, 1, EXTRA_BOMB), (0, 3, EXTRA_BOMB)])
    acts = {0: [RIGHT, LAY, STOP, STOP], 1: [LAY, UP, STOP, STOP], 2: [RIGHT, LEFT, STOP, STOP],
            3: [RIGHT, STOP, STOP, STOP], 4: [STOP, LEFT, STOP, STOP]}
    out.append(('ammo_255_pickup', ffa, None, s, fill(acts, 14)))

    # Blast strength 255: a pickup gives min(256, cap); a bomb of 255 burns to the edges.
    for name, env_id in (('blast_255_pickup_ffa', ffa), ('blast_255_pickup_team', team)):
        a = corners(11)
        a[0].update(blast_strength=255)
        a[1].update(blast_strength=255, position=[5, 5])
        a[2].update(blast_strength=255)
        s = make_state(11, a, cells=[(0, 1, INCR_RANGE), (0, 2, INCR_RANGE), (3, 0, RIGID),
                                     (5, 9, WOOD)])
        acts = {0: [RIGHT, LAY, STOP, STOP], 1: [RIGHT, UP, STOP, STOP],
                2: [STOP, LEFT, STOP, STOP]}
        out.append((name, env_id, None, s, fill(acts, 14)))

    # Ammo 10 (the cap) and above it: a bomb's return and a pickup both give min(ammo+1, 10).
    a = corners(11)
    a[0].update(ammo=10)
    a[1].update(ammo=15)
    a[2].update(ammo=15, position=[8, 8])
    a[3].update(ammo=15)
    bombs = [bomb(0, 5, 5, 3), bomb(1, 7, 3, 2), bomb(0, 2, 8, 1, blast=1)]
    s = make_state(11, a, bombs=bombs, cells=[(8, 9, EXTRA_BOMB)])
    acts = {0: [LAY, STOP, RIGHT, LAY], 1: [DOWN, STOP, STOP, LEFT], 2: [STOP, STOP, STOP, LEFT]}
    out.append(('ammo_10_bomb_returns', ffa, None, s, fill(acts, 14)))

    # A bomb of life 0 never reaches life 0 again by ticking (-1, -2, ...): only flames set it
    # off. Here one is set off by another bomb's blast, one stays a dud, and one of blast 0
    # goes off without a flame.
    a = corners(11)
    bombs = [bomb(0, 5, 5, 0, blast=3), bomb(2, 5, 8, 4, blast=4), bomb(1, 9, 2, 0),
             bomb(3, 1, 9, 1, blast=0)]
    s = make_state(11, a, bombs=bombs)
    out.append(('bomb_life_0', ffa, None, s, fill({}, 14)))

    # Life -3: a dud that counts down forever; kicked, it slides like any bomb.
    a = corners(11)
    a[3].update(position=[3, 4], can_kick=True)
    a[1].update(position=[4, 3])
    bombs = [bomb(1, 3, 3, -3, blast=2), bomb(0, 7, 7, -1)]
    s = make_state(11, a, bombs=bombs)
    acts = {1: [STOP, UP, STOP, LEFT], 2: [STOP, UP, STOP, STOP], 4: [STOP, STOP, STOP, LEFT],
            5: [STOP, STOP, STOP, LEFT]}
    out.append(('bomb_life_neg3', ffa, None, s, fill(acts, 14)))

    # Flames that live 5 burn 6 steps; one over a hidden item shows the item when it goes out;
    # two on one cell keep it burning; a negative life never goes out (flame_life shows
    # life + 1: 0 and -1); an agent walking in dies.
    a = corners(11)
    a[1].update(position=[2, 0])
    flames = [flame(2, 2, 5), flame(2, 2, 1), flame(2, 3, 3), flame(8, 8, -1), flame(8, 7, -2),
              flame(4, 4, 0)]
    s = make_state(11, a, flames=flames, items=[[[2, 3], EXTRA_BOMB]], cells=[])
    acts = {3: [STOP, RIGHT, STOP, STOP], 4: [STOP, RIGHT, STOP, STOP]}
    out.append(('flame_life_5', ffa, None, s, fill(acts, 12)))

    # Blast strength 0 in a state: the reference's reset reads it as the default 2
    # (`blast_strength or DEFAULT_BLAST_STRENGTH`).
    a = corners(11)
    a[0].update(blast_strength=0)
    s = make_state(11, a)
    out.append(('blast_0_loaded', ffa, None, s, fill({0: [LAY, STOP, STOP, STOP],
                                                       1: [DOWN, STOP, STOP, STOP],
                                                       2: [RIGHT, STOP, STOP, STOP]}, 12)))

    # The largest board we hold (14x14), in both observabilities, with walls, items, bombs.
    for name, env_id, seed in (('board_14_ffa', ffa, 3), ('board_14_team', team, 4)):
        size = 14
        rng = random.Random(seed)
        cells, items = [], []
        for r in range(size):
            for c in range(size):
                if min(r, c) < 2 and max(r, c) < 2 or (r, c) in ((0, size - 1), (size - 1, 0),
                                                              (size - 1, size - 1)):
                    continue
                x = rng.random()
                if x < 0.12:
                    cells.append((r, c, RIGID))
                elif x < 0.3:
                    cells.append((r, c, WOOD))
                    if rng.random() < 0.5:
                        items.append([[r, c], rng.choice([EXTRA_BOMB, INCR_RANGE, KICK])])
        a = corners(size, ammo=3, blast=3)
        a[2]['can_kick'] = True
        keep = {(0, 0), (0, 1), (1, 0), (size - 1, size - 1), (size - 2, size - 1),
                (size - 1, size - 2), (0, size - 1), (0, size - 2), (1, size - 1),
                (size - 1, 0), (size - 2, 0), (size - 1, 1), (12, 12), (6, 13)}
        cells = [x for x in cells if (x[0], x[1]) not in keep]
        items = [i for i in items if tuple(i[0]) not in keep and
                 any((x[0], x[1]) == tuple(i[0]) and x[2] == WOOD for x in cells)]
        bombs = [bomb(2, 12, 12, 5, blast=4), bomb(3, 6, 13, 7, blast=13)]
        s = make_state(size, a, bombs=bombs, items=items, cells=cells)
        out.append((name, env_id, None, s, tape(60, 4, seed)))
        out.append((name + '_simple', env_id, None, s, SIMPLE))

    # View sizes other than 4: the cap on blast strength is the view size (2, 6).
    for view, start_blast in ((2, 1), (6, 5)):
        a = corners(11, blast=start_blast)
        s = make_state(11, a, cells=[(0, 1, INCR_RANGE), (0, 2, INCR_RANGE), (0, 3, INCR_RANGE),
                                     (9, 0, INCR_RANGE)])
        acts = {0: [RIGHT, UP, STOP, STOP], 1: [RIGHT, STOP, STOP, STOP],
                2: [RIGHT, STOP, STOP, STOP], 3: [LAY, STOP, STOP, STOP],
                4: [LEFT, STOP, STOP, STOP]}
        out.append(('team_view_%d' % view, team, view, s, fill(acts, 14)))
    return out


def refused():
    """States the reference plays but our engine refuses: (name, env, state, what our error
    says)."""
    out = []
    ffa = 'PommeFFACompetition-v0'
    a = corners(15)
    out.append(('board_15', ffa, make_state(15, a), 'board_size: 15 is above 14, the largest board the engine holds'))
    for field, value in (('ammo', -1), ('ammo', 256), ('blast_strength', -1),
                         ('blast_strength', 256)):
        a = corners(11)
        a[0][field] = value
        out.append(('%s_%d' % (field, value), ffa, make_state(11, a),
                    'agents[0].%s: %d is outside 0..=255' % (field, value)))
    a = corners(11)
    out.append(('bomb_blast_-1', ffa, make_state(11, a, bombs=[bomb(0, 5, 5, 3, blast=-1)]),
                'bombs[0].blast_strength: -1 is outside 0..=255'))
    out.append(('bomb_life_40000', ffa, make_state(11, a, bombs=[bomb(0, 5, 5, 40000)]),
                'bombs[0].life: 40000 is outside -32768..=32767'))
    out.append(('flame_life_32767', ffa, make_state(11, a, flames=[flame(5, 5, 32767)]),
                'flames[0].life: 32767 is outside -32768..=32766'))
    # The largest board full of new flames for three steps, beside more long-lived loaded
    # flames than the fourth board's worth of room.
    a = corners(14)
    out.append(('flames_overflow', ffa,
                make_state(14, a, flames=[flame(5, 5, life) for life in range(3, 200)]),
                'flames: 197 flames with life 3 or more'))
    return out


def load(env_id, seats, state, view, players=None):
    env = pommerman.make(env_id, players or [agents.BaseAgent() for _ in range(seats)])
    if view is not None:
        env._agent_view_size = view
    env._init_game_state = {k: json.dumps(v) for k, v in state.items()}
    obs = env.reset()
    return env, obs


def record(name, env_id, view, state, joint_actions):
    seats = len(state['agents'])
    simple = joint_actions == SIMPLE
    players = [SeededSimple() for _ in range(seats)] if simple else None
    env, obs = load(env_id, seats, state, view, players)
    rec = {
        'id': 'edge-' + name, 'scenario': 'reference_edges', 'env': env_id,
        'game_type': env._game_type.value, 'board_size': env._board_size,
        'agent_view_size': env._agent_view_size,
        'partially_observable': bool(env._is_partially_observable),
        'max_steps': env._max_steps, 'agents': [SIMPLE if simple else 'scripted'] * seats,
        'initial_state': state, 'reset_state': state_of(env),
        'initial_obs': [plain(o) for o in obs], 'steps': [],
    }
    for step in range(200 if simple else len(joint_actions)):
        seeds = [None] * seats
        if simple:
            actions = []
            for i, p in enumerate(players):
                if p.is_alive:
                    seeds[i] = (len(name) * 1000 + step * 4 + i) % (2 ** 32)
                    p.next_seed = seeds[i]
                    actions.append(int(p.act(obs[i], env.action_space)))
                else:
                    actions.append(STOP)
        else:
            actions = joint_actions[step]
        obs, rewards, done, info = env.step(actions)
        rec['steps'].append({'actions': actions, 'rng_seeds': seeds,
                             'state': state_of(env), 'rewards': plain(rewards),
                             'done': bool(done), 'info': plain(info),
                             'obs': [plain(o) for o in obs]})
        if done:
            break
    return rec


def how_reference_plays(env_id, state):
    """What the reference makes of a state we refuse: it loads it and plays 12 steps of
    laying bombs and walking right; the seats' stats and the bombs' lives after that."""
    seats = len(state['agents'])
    try:
        env, _ = load(env_id, seats, state, None)
        for i in range(12):
            env.step([LAY if i == 0 else RIGHT] * seats)
        s = state_of(env)
        return 'plays: after 12 steps agents %s, bombs %s, flames %s' % (
            [(x['ammo'], x['blast_strength'], x['is_alive']) for x in s['agents']],
            [(b['position'], b['life']) for b in s['bombs']],
            [(f['position'], f['life']) for f in s['flames']][:4])
    except Exception as e:  # the reference's own refusal, named
        return 'refuses: %s: %s' % (type(e).__name__, e)


def main(out_dir):
    os.makedirs(out_dir, exist_ok=True)
    for name, env_id, view, state, joint in cases():
        rec = record(name, env_id, view, state, joint)
        path = os.path.join(out_dir, name + '.jsonl.gz')
        # mtime 0: the same cases give the same bytes.
        with open(path, 'wb') as raw, gzip.GzipFile(fileobj=raw, mode='wb', mtime=0) as f:
            f.write((json.dumps(rec, separators=(',', ':')) + '\n').encode())
        last = rec['steps'][-1]
        print(name, len(rec['steps']), 'steps', last['info'], file=sys.stderr)
    with open(os.path.join(out_dir, 'refused.jsonl'), 'w') as f:
        for name, env_id, state, ours in refused():
            line = {'id': name, 'env': env_id, 'state': state,
                    'reference': how_reference_plays(env_id, state), 'ours': ours}
            f.write(json.dumps(line, separators=(',', ':')) + '\n')
            print(name, line['reference'], file=sys.stderr)


if __name__ == '__main__':
    main(sys.argv[1] if len(sys.argv) > 1 else 'tests/fixtures/reference_edges')
