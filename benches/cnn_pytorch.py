"""PyTorch's side of the Nature-CNN comparison (`benches/cnn_vs_pytorch.sh` runs it after
`cargo bench --bench learner`): the same network as `cnn_flex/nature` (Nature-CNN torso on
[4, 64, 64] u8-valued floats scaled by 1/255, a 3-way policy head and a value head), the same
loss (mean of squared logits + mean of squared values), Adam (eps 1e-5, lr 1e-4), batch 256,
on the CPU with as many threads as given. Prints train and infer samples/s, median of a few
timed rounds."""

import argparse
import statistics
import time

import torch
from torch import nn


def nature_cnn() -> nn.Module:
    return nn.Sequential(
        nn.Conv2d(4, 32, 8, stride=4), nn.ReLU(),
        nn.Conv2d(32, 64, 4, stride=2), nn.ReLU(),
        nn.Conv2d(64, 64, 3, stride=1), nn.ReLU(),
        nn.Flatten(), nn.Linear(64 * 4 * 4, 512), nn.ReLU(),
    )


class Agent(nn.Module):
    def __init__(self) -> None:
        super().__init__()
        self.torso = nature_cnn()
        self.actor = nn.Linear(512, 3)
        self.critic = nn.Linear(512, 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        f = self.torso(x / 255.0)
        return self.actor(f), self.critic(f).squeeze(-1)


def rate(step, batch: int, seconds: float) -> float:
    step()  # warm-up
    rounds = []
    for _ in range(5):
        n, t0 = 0, time.perf_counter()
        while time.perf_counter() - t0 < seconds / 5:
            step()
            n += 1
        rounds.append(n * batch / (time.perf_counter() - t0))
    return statistics.median(rounds)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--seconds", type=float, default=10.0)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.manual_seed(0)
    i = torch.arange(a.batch * 4 * 64 * 64)
    x = torch.tensor([0.0, 128.0, 255.0])[i % 7 % 3].reshape(a.batch, 4, 64, 64)
    agent = Agent()
    opt = torch.optim.Adam(agent.parameters(), lr=1e-4, eps=1e-5)

    def train() -> None:
        p, v = agent(x)
        loss = p.pow(2).mean() + v.pow(2).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()

    def infer() -> None:
        with torch.no_grad():
            agent(x)[0].numpy()

    tr = rate(train, a.batch, a.seconds)
    inf = rate(infer, a.batch, a.seconds)
    print(f"pytorch {torch.__version__} threads {a.threads}: train {tr:.0f} samples/s, infer {inf:.0f} samples/s")


if __name__ == "__main__":
    main()
