"""Plays the reference's own clients against our server, unchanged.

Needs the reference package (see ../shared/tools/setup_ref.sh) on PYTHONPATH and a running
server started with two extra agent ports, e.g.

    target/release/server --bind 127.0.0.1:5050 --agent-port 10080=simple \
        --agent-port 10081=smart_simple
    python tools/reference_clients.py --server 127.0.0.1:5050 --games 5

1. HttpAgent: a reference Team game where seats 0 and 2 are the reference's HttpAgent
   talking to our agent ports (the reference's DockerAgentRunner protocol) and seats 1 and 3
   the reference's SimpleAgent; the reference runs the game.
2. IonPlayer: the reference's WebSocket client (network.client.match) plays a `vs:simple`
   room and fetches the replay.
"""

import argparse

import pommerman
from pommerman import agents


def http_agents(games, ports):
    seats = [agents.HttpAgent(port=ports[0], host="127.0.0.1"), agents.SimpleAgent(),
             agents.HttpAgent(port=ports[1], host="127.0.0.1"), agents.SimpleAgent()]
    env = pommerman.make("PommeTeamCompetition-v0", seats)
    for game in range(games):
        state, done, steps = env.reset(), False, 0
        while not done:
            state, reward, done, info = env.step(env.act(state))
            steps += 1
        print("HttpAgent game %d: %d steps, rewards %s, %s" % (game, steps, reward, info["result"]))
    env.close()


def ion_player(server, games):
    from pommerman.network.client import match
    from pommerman.network.client.network import Network

    class Simple(agents.SimpleAgent):
        # The reference client calls init_agent(id=...), BaseAgent names it id_.
        def init_agent(self, id=None, game_type=None):
            super().init_agent(id, game_type)

    net = Network(server)
    print("server status [players, matches]:", net.server_status())
    for game in range(games):
        reward, match_id = match(net, room="vs:simple", agent=Simple)
        replay = net.get_replay(match_id)
        print("IonPlayer match %s: reward %s, %d steps in its replay"
              % (match_id, reward, len(replay["actions"])))


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--server", default="127.0.0.1:5050")
    p.add_argument("--ports", default="10080,10081")
    p.add_argument("--games", type=int, default=3)
    a = p.parse_args()
    http_agents(a.games, [int(x) for x in a.ports.split(",")])
    ion_player(a.server, a.games)


if __name__ == "__main__":
    main()
