"""neat-python on Gymnasium's CartPole-v1, the peer of `gpugym train --config
configs/neat_cartpole.toml`: the same knobs (written into a neat-python config file from the
gpugym config), one episode per genome on one core, network evaluation included. Prints
env steps/s over the generations run. Used by benches/neat_throughput.sh.

    python benches/neat_python_cartpole.py --pop 150 --generations 30
"""
import argparse
import os
import sys
import tempfile
import time

try:
    import tomllib
except ImportError:  # Python < 3.11
    import tomli as tomllib

import gymnasium as gym
import neat

SECTIONS = {
    "NEAT": ["fitness_criterion", "fitness_threshold", "no_fitness_termination", "pop_size", "reset_on_extinction"],
    "DefaultSpeciesSet": ["compatibility_threshold"],
    "DefaultStagnation": ["species_fitness_func", "max_stagnation", "species_elitism"],
    "DefaultReproduction": ["elitism", "survival_threshold", "min_species_size"],
}
OURS = {"generations", "episodes_per_genome", "fitness"}


def neat_config(path, pop):
    table = tomllib.load(open(path, "rb"))["neat"]
    table.update(pop_size=pop, no_fitness_termination=True, fitness_threshold=1e9, num_inputs=4, num_outputs=2)
    placed = set().union(*SECTIONS.values()) | OURS
    lines = []
    for section, keys in SECTIONS.items():
        lines.append(f"[{section}]")
        lines += [f"{k} = {table[k]}" for k in keys if k in table]
    lines.append("[DefaultGenome]")
    lines += [f"{k} = {v}" for k, v in table.items() if k not in placed]
    f = tempfile.NamedTemporaryFile("w", suffix=".cfg", delete=False)
    f.write("\n".join(lines) + "\n")
    f.close()
    return neat.Config(neat.DefaultGenome, neat.DefaultReproduction, neat.DefaultSpeciesSet, neat.DefaultStagnation, f.name)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", default=os.path.join(os.path.dirname(__file__), "..", "configs", "neat_cartpole.toml"))
    ap.add_argument("--pop", type=int, default=150)
    ap.add_argument("--generations", type=int, default=30)
    a = ap.parse_args()
    config = neat_config(a.config, a.pop)
    env = gym.make("CartPole-v1")
    steps = [0]

    def evaluate(genomes, config):
        for seed, (_, g) in enumerate(genomes):
            net = neat.nn.FeedForwardNetwork.create(g, config)
            obs, _ = env.reset(seed=steps[0] + seed)
            total, done = 0.0, False
            while not done:
                out = net.activate(obs)
                obs, r, term, trunc, _ = env.step(int(out[1] > out[0]))
                total += r
                steps[0] += 1
                done = term or trunc
            g.fitness = total

    p = neat.Population(config)
    start = time.perf_counter()
    p.run(evaluate, a.generations)
    secs = time.perf_counter() - start
    print(f"neat-python: population {a.pop}, {a.generations} generations, {steps[0]} env steps in {secs:.1f} s: "
          f"{steps[0] / secs:,.0f} env steps/s")


if __name__ == "__main__":
    sys.exit(main())
