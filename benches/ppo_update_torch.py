"""One PPO update of the reference's shape in PyTorch, timed: the comparison point of `dgrasp bench ppo`.

The update follows christsa/dgrasp's `raisimGymTorch/algo/ppo` as its runner configures it: the
critic re-evaluates every stored observation, GAE (gamma 0.996, lambda 0.95) runs backwards over
the steps, advantages are normalised, then 4 epochs x 4 in-order minibatches (`shuffle_batch=False`)
of the step-major rollout, each with the adaptive-KL learning rate, the clipped surrogate (0.2),
the clipped value loss (coefficient 0.5), a global gradient-norm clip of 0.5 and one Adam step.
Networks: obs -> 128 -> 128 -> 51 actor and obs -> 128 -> 128 -> 1 critic, LeakyReLU, orthogonal
initialisation with gain sqrt(2), a learned state-independent std starting at 1.

The rollout is synthetic (normal observations and rewards, actions sampled from the policy):
the update's cost does not depend on what the numbers are. Prints one JSON object on stdout.
Run: python3 benches/ppo_update_torch.py [--envs 200] [--steps 195] [--rounds 3]
"""

import argparse
import copy
import json
import math
import statistics
import time

import numpy as np
import torch
from torch import nn


def mlp(inputs, hidden, outputs):
    layers, width = [], inputs
    for h in hidden:
        layers += [nn.Linear(width, h), nn.LeakyReLU()]
        width = h
    layers.append(nn.Linear(width, outputs))
    net = nn.Sequential(*layers)
    for m in net:
        if isinstance(m, nn.Linear):
            nn.init.orthogonal_(m.weight, gain=math.sqrt(2.0))
            nn.init.zeros_(m.bias)
    return net


class Learner:
    """Actor, critic, std and their Adam optimiser."""

    def __init__(self, obs_dim, act_dim, lr):
        self.actor = mlp(obs_dim, [128, 128], act_dim)
        self.critic = mlp(obs_dim, [128, 128], 1)
        self.std = nn.Parameter(torch.ones(act_dim))
        self.params = [*self.actor.parameters(), self.std, *self.critic.parameters()]
        self.optimizer = torch.optim.Adam(self.params, lr=lr)
        self.lr = lr

    def log_prob(self, obs, actions):
        mean = self.actor(obs)
        dist = torch.distributions.Normal(mean, self.std)
        return dist.log_prob(actions).sum(-1), mean


def synthetic_rollout(learner, envs, steps, obs_dim, gen):
    obs = torch.randn(steps, envs, obs_dim, generator=gen)
    with torch.no_grad():
        mean = learner.actor(obs)
        actions = mean + learner.std * torch.randn(mean.shape, generator=gen)
        dist = torch.distributions.Normal(mean, learner.std)
        log_prob = dist.log_prob(actions).sum(-1, keepdim=True)
        last_values = learner.critic(torch.randn(envs, obs_dim, generator=gen)).numpy()
    sigma = learner.std.detach().expand_as(mean).clone()
    rewards = torch.randn(steps, envs, 1, generator=gen).numpy()
    dones = np.zeros((steps, envs, 1), dtype=bool)
    return obs, actions, mean, sigma, log_prob, rewards, dones, last_values


def update(learner, rollout, gamma=0.996, lam=0.95, epochs=4, minibatches=4, clip=0.2,
           value_coef=0.5, max_grad_norm=0.5, desired_kl=0.01):
    obs, actions, mu, sigma, old_log_prob, rewards, dones, last_values = rollout
    steps, envs = obs.shape[0], obs.shape[1]
    with torch.no_grad():
        values = learner.critic(obs).numpy()
    returns = np.zeros_like(values)
    advantage = 0.0
    for t in reversed(range(steps)):
        next_values = last_values if t == steps - 1 else values[t + 1]
        not_done = 1.0 - dones[t]
        delta = rewards[t] + not_done * gamma * next_values - values[t]
        advantage = delta + not_done * gamma * lam * advantage
        returns[t] = advantage + values[t]
    adv = returns - values
    adv = (adv - adv.mean()) / (adv.std() + 1e-8)

    flat = lambda x, w: torch.as_tensor(x).reshape(-1, w)
    obs_f, act_f = flat(obs, obs.shape[-1]), flat(actions, actions.shape[-1])
    mu_f, sigma_f = flat(mu, mu.shape[-1]), flat(sigma, sigma.shape[-1])
    logp_f, val_f = flat(old_log_prob, 1), flat(values, 1)
    ret_f, adv_f = flat(returns, 1), flat(adv, 1)
    size = steps * envs // minibatches
    for _ in range(epochs):
        for b in range(minibatches):
            s = slice(b * size, (b + 1) * size)
            log_prob, mean = learner.log_prob(obs_f[s], act_f[s])
            value = learner.critic(obs_f[s])
            with torch.no_grad():
                std = learner.std
                kl = torch.sum(
                    torch.log(std / sigma_f[s] + 1e-5)
                    + (sigma_f[s].square() + (mu_f[s] - mean).square()) / (2.0 * std.square())
                    - 0.5,
                    dim=-1,
                ).mean()
                if kl > desired_kl * 2.0:
                    learner.lr = max(1e-5, learner.lr / 1.2)
                elif 0.0 < kl < desired_kl / 2.0:
                    learner.lr = min(1e-2, learner.lr * 1.2)
                for group in learner.optimizer.param_groups:
                    group["lr"] = learner.lr
            ratio = torch.exp(log_prob - logp_f[s].squeeze(-1))
            a = adv_f[s].squeeze(-1)
            surrogate = torch.max(-a * ratio, -a * ratio.clamp(1.0 - clip, 1.0 + clip)).mean()
            value_clipped = val_f[s] + (value - val_f[s]).clamp(-clip, clip)
            value_loss = torch.max((value - ret_f[s]).square(), (value_clipped - ret_f[s]).square()).mean()
            loss = surrogate + value_coef * value_loss
            learner.optimizer.zero_grad()
            loss.backward()
            nn.utils.clip_grad_norm_(learner.params, max_grad_norm)
            learner.optimizer.step()


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--envs", type=int, default=200)
    p.add_argument("--steps", type=int, default=195)
    p.add_argument("--obs", type=int, default=279)
    p.add_argument("--act", type=int, default=51)
    p.add_argument("--rounds", type=int, default=3)
    args = p.parse_args()
    torch.manual_seed(1)
    gen = torch.Generator().manual_seed(1)
    learner = Learner(args.obs, args.act, 5e-4)
    rollout = synthetic_rollout(learner, args.envs, args.steps, args.obs, gen)
    times = []
    for _ in range(max(1, args.rounds)):
        fresh = copy.deepcopy(learner)
        fresh.params = [*fresh.actor.parameters(), fresh.std, *fresh.critic.parameters()]
        fresh.optimizer = torch.optim.Adam(fresh.params, lr=fresh.lr)
        start = time.perf_counter()
        update(fresh, rollout)
        times.append(time.perf_counter() - start)
    print(json.dumps({
        "torch_version": torch.__version__,
        "threads": torch.get_num_threads(),
        "transitions": args.envs * args.steps,
        "median_s": statistics.median(times),
        "min_s": min(times),
        "max_s": max(times),
    }))


if __name__ == "__main__":
    main()
