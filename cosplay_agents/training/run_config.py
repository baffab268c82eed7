"""What a co-evolution run depends on: one dataclass, written to the run's ``config.json``.

Kept apart from the loop (:mod:`cosplay_agents.training.loop`) so that reading, writing and
validating a run's settings needs neither the model nor the loop's machinery.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from cosplay_agents.core.adapters import DEFAULT_ADAPTERS, AdapterMap
from cosplay_agents.training.optim.adapters import LoraSettings
from cosplay_agents.training.optim.grpo_config import GAME_SCHEDULES
from cosplay_envs.catalog import resolve_game

__all__ = ["CoevolveConfig"]

#: Default lookahead and prompt budget of the multi-player games (see the attributes).
_LOOKAHEAD = {"avalon": 200, "diplomacy": 28}
_PROMPT_TOKENS = {"avalon": 3072, "diplomacy": 8192}


@dataclass
class CoevolveConfig:
    """Everything a co-evolution run depends on (recorded in ``run_dir/config.json``).

    Each entry below is also the ``--help`` of its ``cosplay coevolve`` flag, whose name, type
    and default come from the field (:mod:`cosplay_agents.training.cli`): one text, two readers.

    Attributes:
        game: any game name (2048, tetris, candy, mario, avalon, diplomacy).
        run_dir: output folder (checkpoints, rollouts, metrics, plots).
        model: ``"smollm2"`` (the embedded SmolLM2-135M-Instruct), a local Hugging Face
            folder, or ``"tiny"`` (a small random model: for tests, it learns nothing).
        iterations: co-evolution iterations (default: the game's Table 4 total).
        episodes_per_iteration: rollout episodes per iteration, one training seed each
            (default: Table 4's episodes per step).
        checkpoint_interval: iterations between regular checkpoints (default: Table 4's);
            the best iteration and the last one are always saved.
        group_size: completions sampled per decision state (the G of GRPO).
        group_states: decision states per iteration that get a group.
        lookahead: steps after a completion's action, shared by its group, that join its
            reward (0: the step's own reward only). Default: 2 env steps of a seeded random
            policy in single-player games; in Avalon and Diplomacy, decisions of the scripted
            bots in every seat (Avalon: to the game's end; Diplomacy: about two phases).
        max_steps: episode horizon (default: the env's step cap, the paper's protocol; a
            shorter one is recorded as reduced).
        validation_seeds: held-out seeds that choose the best checkpoint.
        eval_seeds: seeds of the final evaluation (disjoint from training and validation).
        sft_episodes: scripted-teacher episodes for cold start (0: no SFT).
        sft_epochs: cold-start epochs.
        sft_decision_weight: cold-start loss weight of a decision reply's tokens after its
            ``ACTION:`` (the move) against its other tokens (1: a plain token mean; see
            :class:`~cosplay_agents.training.optim.sft.SFTConfig`).
        seed: seed of the trainer's random stream.
        lora: adapter settings.
        adapters: function -> adapter name (``AdapterMap.merged()`` for one adapter).
        grpo: GRPO overrides on top of the game's Table 4 row.
        max_new_tokens: reply budget (default: derived from the teacher's replies; a value
            that cannot hold them is refused).
        max_prompt_tokens: the prompt budget; prompts are fitted to it (view, then history
            shrink; instructions, state, skill block and legal actions never do). Default:
            1536 tokens, 3072 for Avalon and 8192 for Diplomacy (its legal orders alone can
            take several thousand).
        env_kwargs: keyword arguments of the env (e.g. Diplomacy's ``max_phases``; a run on
            a smaller game than the default says so in its config).
        train_opponents: multi-player only. ``None`` (default): self-play, every seat is
            the current decision agent (one shared model and adapters); else the agent
            name (``"scripted"``, ``"random"``, ``"cosplay"``, ...) that plays the other seats
            of each training episode, the trained seat rotating over the seats.
        train_opponent_options: that agent's options (e.g. ``llm``, ``base_url``).
        validation_opponents: multi-player only: who fills the other seats in validation
            and the final evaluation, never the moving self-play policy (default: the
            scripted bots).
        max_view_chars: how much of the env's text view the agent's prompt shows.
        skills: train with a skill bank (``--no-skills``: without one, the "GRPO without skills"
            ablation run).
        bank_groups: most sampled groups per skill-bank stage per iteration.
        bank_window: iterations of trajectories each bank update re-decodes.
        bank_sft_episodes: scripted episodes the skill-bank cold start decodes (they also
            seed the run's bank, so the bank stages have skills to work on from iteration 1).
        teacher_trajectories: MCAP files or folders of them recorded by any decision agent
            run; their model calls join the scripted teacher's as cold-start data.
        dtype: torch dtype the base model loads in (``bfloat16`` halves GPU memory).
        device: where the model runs (``"cpu"``, ``"cuda"``).
        rollout_server: URL of an OpenAI-compatible server serving the adapters by name
            (vLLM ``--enable-lora`` with runtime LoRA updating); the decision agent's calls
            and the bank's untrained replies go there, and updated adapters are pushed to it
            after each GRPO step (:mod:`cosplay_agents.training.rollout.server`). None: the
            trainer's model plays.
        adapter_dir: where pushed adapters are written (default ``run_dir/served-adapters``);
            the server must be able to read it.
        adapter_dir_on_server: that folder's path as the server sees it (default: the same).
        stale_retries: times a reply from an older adapter version is asked again before
            the run stops with an error.

    Raises:
        ValueError: an unknown game, or validation and evaluation seeds that overlap.
    """

    game: str
    run_dir: Path
    model: str = "smollm2"
    iterations: int | None = None
    episodes_per_iteration: int | None = None
    checkpoint_interval: int | None = None
    group_size: int = 4
    group_states: int = 16
    lookahead: int | None = None
    max_steps: int | None = None
    validation_seeds: tuple[int, ...] = (100_000, 100_001)
    eval_seeds: tuple[int, ...] = (200_000, 200_001, 200_002, 200_003)
    sft_episodes: int = 2
    sft_epochs: int = 2
    sft_decision_weight: float = 10.0
    seed: int = 0
    lora: LoraSettings = field(default_factory=LoraSettings)
    adapters: AdapterMap = DEFAULT_ADAPTERS
    grpo: dict[str, Any] = field(default_factory=dict)
    max_new_tokens: int | None = None
    max_prompt_tokens: int | None = None
    max_view_chars: int = 1200
    skills: bool = True
    bank_groups: int = 4
    bank_window: int = 3
    bank_sft_episodes: int = 8
    teacher_trajectories: tuple[str, ...] = ()
    dtype: str = "float32"
    device: str = "cpu"
    env_kwargs: dict[str, Any] = field(default_factory=dict)
    train_opponents: str | None = None
    train_opponent_options: dict[str, Any] = field(default_factory=dict)
    validation_opponents: str = "scripted"
    rollout_server: str | None = None
    adapter_dir: Path | None = None
    adapter_dir_on_server: str | None = None
    stale_retries: int = 1

    def __post_init__(self) -> None:
        game = resolve_game(self.game)
        self.game = game.key
        self._check_rollout_server()
        if set(self.validation_seeds) & set(self.eval_seeds):
            both = sorted(set(self.validation_seeds) & set(self.eval_seeds))
            raise ValueError(
                "validation seeds choose the best checkpoint and must be disjoint from the "
                f"evaluation seeds; both hold {both}"
            )
        if not game.multiplayer and (self.train_opponents or self.train_opponent_options):
            raise ValueError(f"{self.game} is single-player; train_opponents apply to "
                             "avalon and diplomacy")  # fmt: skip
        if self.train_opponent_options and not self.train_opponents:
            raise ValueError("train_opponent_options need train_opponents (the agent they "
                             "configure)")  # fmt: skip
        if self.lookahead is None:
            self.lookahead = _LOOKAHEAD.get(self.game, 2)
        if self.max_prompt_tokens is None:
            self.max_prompt_tokens = _PROMPT_TOKENS.get(self.game, 1536)
        weight = self.sft_decision_weight
        if isinstance(weight, bool) or not isinstance(weight, int | float) or not weight > 0:
            raise ValueError(f"sft_decision_weight must be a number > 0, got {weight!r}")
        if self.bank_window < 1:
            raise ValueError(f"bank_window must be at least 1 iteration, got {self.bank_window}")

    def _check_rollout_server(self) -> None:
        if self.rollout_server is None:
            if self.adapter_dir is not None or self.adapter_dir_on_server is not None:
                raise ValueError("adapter_dir and adapter_dir_on_server need rollout_server "
                                 "(the server the adapters are pushed to)")  # fmt: skip
            return
        if not str(self.rollout_server).startswith(("http://", "https://")):
            raise ValueError("rollout_server must be an http:// or https:// URL (e.g. "
                             f"http://127.0.0.1:8000/v1), got {self.rollout_server!r}")  # fmt: skip
        if self.stale_retries < 0:
            raise ValueError(f"stale_retries must be >= 0, got {self.stale_retries}")

    def train_seeds(self, iteration: int) -> list[int]:
        """Training seeds of an iteration (disjoint from validation and evaluation seeds)."""
        k = self.episodes_per_iteration or GAME_SCHEDULES[self.game].episodes_per_step
        seeds = [iteration * k + j for j in range(k)]
        if set(seeds) & (set(self.validation_seeds) | set(self.eval_seeds)):
            raise ValueError("training seeds overlap validation/evaluation seeds")
        return seeds
