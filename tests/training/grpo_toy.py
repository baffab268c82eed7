"""The toy GRPO task shared by the training tests (and runnable as a script for the resume test).

A tiny random Llama (hidden 64, 2 layers) reads a fixed prompt; a completion earns 1 when its
first token is in GOOD, the tokens whose embedding has a positive first coordinate (a set the
model can move towards with a single direction of its last hidden state), else 0. The known
best reply is therefore "any GOOD token first", and the exact probability mass the policy puts
on GOOD is measurable without sampling noise.
"""

from __future__ import annotations

import hashlib
import json
import sys
from typing import Any

import torch

from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings
from cosplay_agents.training.optim.grpo import GRPOTrainer, Sample
from cosplay_agents.training.optim.grpo_config import GRPOConfig
from cosplay_agents.training.optim.models import tiny_causal_lm

PROMPTS = ("Legal actions: 0. up 1. down", "Score: 128 Board:")
CONFIG = GRPOConfig(
    lr=5e-3, kl_coef=0.05, epochs=2, temperature=1.0, max_new_tokens=3, group_size=8
)


def build(seed: int = 0) -> tuple[AdapterModel, GRPOTrainer, list[list[int]], set[int]]:
    torch.set_num_threads(1)  # small models: a second thread only spins on 2 shared cores
    model, tok = tiny_causal_lm(seed=seed)
    am = AdapterModel(model, tok, settings=LoraSettings(r=8, alpha=16, dropout=0.05))
    emb = am.peft.get_input_embeddings().weight.detach()
    good = set((emb[:, 0] > 0).nonzero().squeeze(1).tolist())
    prompts = [tok(p).input_ids for p in PROMPTS]
    return am, GRPOTrainer(am, CONFIG, seed=seed), prompts, good


def rollout(trainer: GRPOTrainer, prompts: list[list[int]], good: set[int]) -> list[Sample]:
    samples = []
    for j, p in enumerate(prompts):
        for s in trainer.sample("action_taking", p, group=f"prompt-{j}"):
            s.reward = float(s.completion_ids[0] in good)
            samples.append(s)
    return samples


def good_mass(am: AdapterModel, prompts: list[list[int]], good: set[int]) -> float:
    am.activate("action_taking")
    was = am.peft.training
    am.peft.eval()
    idx = sorted(good)
    with torch.no_grad():
        mass = [
            torch.softmax(am.peft(input_ids=torch.tensor([p])).logits[0, -1], -1)[idx].sum().item()
            for p in prompts
        ]
    am.peft.train(was)
    return sum(mass) / len(mass)


def digest(am: AdapterModel) -> dict[str, str]:
    out = {}
    for name in am.names:
        h = hashlib.sha256()
        for key, tensor in sorted(am.parameters(name).items()):
            h.update(key.encode())
            h.update(tensor.detach().cpu().numpy().tobytes())
        out[name] = h.hexdigest()
    return out


def step_once(trainer: GRPOTrainer, prompts: list[list[int]], good: set[int]) -> dict[str, Any]:
    stats = trainer.step(rollout(trainer, prompts, good))
    return {"reward": stats.reward_mean, "loss": stats.loss, "kl": stats.kl}


if __name__ == "__main__":  # resume a checkpoint in a fresh process and take one more step
    from cosplay_agents.training.optim.checkpoint import load_checkpoint

    am, trainer, prompts, good = build()
    load_checkpoint(sys.argv[1], am, trainer)
    stats = step_once(trainer, prompts, good)
    print(json.dumps({"stats": stats, "digest": digest(am)}))
