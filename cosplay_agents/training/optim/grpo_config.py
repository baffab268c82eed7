"""GRPO hyper-parameters and the paper's per-game schedule (Table 4), free of torch.

Table 4 of the paper gives, per game: total co-evolution steps, episodes per step, checkpoint
interval, GRPO learning rate, KL coefficient, clip ratio, maximum epochs and advantage clip.
Games without overrides (2048, Candy Crush) use the stated defaults: clip 0.2, 4 epochs, no
advantage clip, learning rate 5e-5, KL 0.05.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from cosplay_envs.catalog import resolve_game

__all__ = ["DEFAULT_MINIBATCH", "GAME_SCHEDULES", "GRPOConfig", "GameSchedule", "game_schedule"]

#: Samples per forward/backward pass of a GRPO update: one, because on a CPU that is both the
#: smallest and the fastest. With log-probabilities at completion positions only, what a
#: sample costs is the decoder activations kept for the backward pass: ~0.8 GB for one
#: 490-token sequence of SmolLM2-135M (30 layers, LoRA on six projections), more in RSS once
#: the allocator fragments. Measured peak RSS of a step (8 samples of ~470 + 20 tokens, one
#: CPU thread, model loaded = 1.45 GB): 3.2 GB at 1, 4.5 GB at 2, 8.3 GB at 4, so only 1
#: stays under 4 GB; and a 490-token sequence already fills the CPU's matmuls, so batching
#: sequences bought no speed (52 s at 1, 63 s at 2 and 4, on a shared 2-core machine). On a
#: GPU raise it (``cosplay coevolve --minibatch``); ``benchmarks/grpo_memory.py`` measures it.
DEFAULT_MINIBATCH = 1


@dataclass(frozen=True)
class GRPOConfig:
    """Settings of one GRPO update.

    Attributes:
        lr: AdamW learning rate (constant; the paper's cosine decay is not reproduced because
            a co-evolution run is a handful of steps).
        kl_coef: weight of the KL penalty against the base model (every adapter disabled).
        clip: PPO clip ratio epsilon: the ratio is clipped to ``[1 - clip, 1 + clip]``.
        epochs: passes over the batch per update (ratio differs from 1 from the second pass).
        adv_clip: clip normalised advantages to ``[-adv_clip, adv_clip]`` (``None``: no clip).
        max_grad_norm: gradient-norm clip.
        minibatch: samples per forward/backward pass (``None``: the whole batch at once).
            Gradients are accumulated over the minibatches of an epoch and the optimiser
            steps once per epoch, so this changes memory and speed, never the update. The
            default bounds memory: see the note on ``DEFAULT_MINIBATCH``.
        temperature: sampling temperature; log-probabilities are taken from the same
            temperature-scaled distribution, so the ratio compares like with like.
        max_new_tokens: completion length cap when sampling.
        group_size: completions sampled per prompt (the G of GRPO).
        std_floor: a group whose reward standard deviation is at most this has no spread; it
            contributes nothing to the loss and is counted in the step statistics.
    """

    lr: float = 5e-5
    kl_coef: float = 0.05
    clip: float = 0.2
    epochs: int = 4
    adv_clip: float | None = None
    max_grad_norm: float = 1.0
    minibatch: int | None = DEFAULT_MINIBATCH
    temperature: float = 0.7
    max_new_tokens: int = 64
    group_size: int = 4
    std_floor: float = 1e-6

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.group_size < 2:
            raise ValueError(
                "GRPO needs epochs >= 1 and group_size >= 2 (a group of one has no spread)"
            )
        if self.minibatch is not None and self.minibatch < 1:
            raise ValueError("minibatch must be at least 1 sample (or None: the whole batch)")
        if not 0 < self.clip < 1 or self.temperature <= 0:
            raise ValueError("clip must be in (0, 1) and temperature > 0")

    def with_overrides(self, **changes: object) -> GRPOConfig:
        """A copy with some fields changed (``None`` values are ignored)."""
        return replace(self, **{k: v for k, v in changes.items() if v is not None})


@dataclass(frozen=True)
class GameSchedule:
    """One row of Table 4: the co-evolution schedule and GRPO settings of a game."""

    total_steps: int
    episodes_per_step: int
    checkpoint_interval: int
    grpo: GRPOConfig


GAME_SCHEDULES: dict[str, GameSchedule] = {
    "2048": GameSchedule(10, 8, 3, GRPOConfig()),
    "candy": GameSchedule(10, 8, 3, GRPOConfig()),
    "tetris": GameSchedule(
        7, 8, 1, GRPOConfig(lr=2e-5, kl_coef=0.08, clip=0.10, epochs=2, adv_clip=3.0)
    ),
    "mario": GameSchedule(
        20, 8, 1, GRPOConfig(lr=3e-5, kl_coef=0.04, clip=0.15, epochs=3, adv_clip=5.0)
    ),
    "avalon": GameSchedule(
        20, 20, 1, GRPOConfig(lr=2e-5, kl_coef=0.06, clip=0.15, epochs=2, adv_clip=3.0)
    ),
    "diplomacy": GameSchedule(
        25, 28, 1, GRPOConfig(lr=1e-5, kl_coef=0.08, clip=0.12, epochs=2, adv_clip=3.0)
    ),
}


def game_schedule(game: str) -> GameSchedule:
    """Table 4 row of ``game`` (any name the game table accepts).

    Raises:
        ValueError: unknown game; the message lists the accepted names.
    """
    return GAME_SCHEDULES[resolve_game(game).key]
