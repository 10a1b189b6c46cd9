#!/usr/bin/env python3
"""Record the reference's own initial boards, seed by seed, for tests/fixtures/reference_boards/.

Run in the reference's venv (../shared/tools/setup_ref.sh: CPython 3.9, the `pommerman`
package importable):
    python tools/reference_boards.py tests/fixtures/reference_boards

For each env and seed the protocol is the one `pommer new` reproduces:
    env = pommerman.make(env_id, agents); random.seed(seed); env.reset()
and everything written comes from `env.get_json_info()`. It writes:
- `<env_id>.jsonl.gz`: one line per seed, {"seed", "board", "items", "agents"}: the board as
  one string of base-16 digits (cell values 0-13, row-major), the items as [row, col, value]
  in the reference's order, the agents' positions.
- `json_info.jsonl`: for a few seeds per env, `json.dumps(env.get_json_info())` itself, the
  bytes `pommer new --env ENV --seed N` must print.
- `set_order.json`: `list(set(...))` of the free cells `make_board` starts from, for board
  sizes 5 to 16: CPython's set iteration order, which the boards depend on.
"""
import gzip, itertools, json, os, random, sys

import pommerman
from pommerman import agents

ENVS = ['PommeTeamCompetition-v0', 'PommeFFACompetition-v0', 'OneVsOne-v0',
        'PommeRadioCompetition-v2']
LARGE = [2**31 - 1, 2**31, 2**32 - 1, 2**32, 2**32 + 5, 2**53 + 1, 2**63 - 1, 2**63,
         2**64 - 2, 2**64 - 1]
# 40 more seeds spread over the 64-bit range (a fixed odd multiplier, so the list is fixed).
SPREAD = [(i * 0x9E3779B97F4A7C15 + 12345) % 2**64 for i in range(1, 41)]
SEEDS = list(range(2000)) + LARGE + SPREAD
JSON_SEEDS = [0, 1, 7, 2**32 + 5, 2**64 - 1]


def agent_list(env_id):
    n = 2 if env_id == 'OneVsOne-v0' else 4
    return [agents.RandomAgent() for _ in range(n)]


def board_digits(board):
    return ''.join('%x' % v for row in board for v in row)


def main(out_dir):
    os.makedirs(out_dir, exist_ok=True)
    json_lines = []
    for env_id in ENVS:
        env = pommerman.make(env_id, agent_list(env_id))
        with gzip.open(os.path.join(out_dir, env_id + '.jsonl.gz'), 'wt', compresslevel=9) as f:
            for seed in SEEDS:
                random.seed(seed)
                env.reset()
                info = env.get_json_info()
                if seed in JSON_SEEDS:
                    json_lines.append({'env': env_id, 'seed': seed, 'json': json.dumps(info)})
                items = [[r, c, v] for (r, c), v in json.loads(info['items'])]
                positions = [a['position'] for a in json.loads(info['agents'])]
                f.write(json.dumps({'seed': seed, 'board': board_digits(json.loads(info['board'])),
                                    'items': items, 'agents': positions},
                                   separators=(',', ':')) + '\n')
        print(env_id, len(SEEDS), 'seeds', file=sys.stderr)
    with open(os.path.join(out_dir, 'json_info.jsonl'), 'w') as f:
        for line in json_lines:
            f.write(json.dumps(line) + '\n')
    orders = {}
    for size in range(5, 17):
        cells = set([(x, y) for x, y in itertools.product(range(size), range(size)) if x != y])
        orders[str(size)] = [list(p) for p in cells]
    with open(os.path.join(out_dir, 'set_order.json'), 'w') as f:
        json.dump({'python': sys.version.split()[0], 'orders': orders}, f, separators=(',', ':'))
        f.write('\n')


if __name__ == '__main__':
    main(sys.argv[1] if len(sys.argv) > 1 else 'tests/fixtures/reference_boards')
