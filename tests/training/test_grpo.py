"""GRPO on a toy task whose rewarded reply is known (tiny random model, CPU, offline)."""

from __future__ import annotations

import pytest

from cosplay_agents.training.optim.grpo import group_advantages
from cosplay_agents.training.optim.grpo_config import GRPOConfig, game_schedule


def test_group_advantages_exact_and_zero_spread_counted() -> None:
    adv, flat = group_advantages([1.0, 0.0, 5.0, 5.0, 2.0, 4.0, 0.0], list("aabbccc"))
    assert flat == 1  # group b has no spread
    assert adv[:2] == [1.0, -1.0]
    assert adv[2:4] == [None, None]
    mean, std = 2.0, (8 / 3) ** 0.5
    assert adv[4:] == pytest.approx([0.0, 2 / std, -2 / std])
    assert mean == 2.0
    clipped, _ = group_advantages([0, 0, 0, 0, 0, 0, 0, 0, 0, 9], ["g"] * 10, adv_clip=2.0)
    assert clipped[-1] == 2.0 and clipped[0] == pytest.approx(-1 / 3)
    single, flat1 = group_advantages([3.0], ["solo"])
    assert single == [None] and flat1 == 1


def test_table4_defaults() -> None:
    tetris = game_schedule("tetris")
    assert (tetris.total_steps, tetris.episodes_per_step, tetris.checkpoint_interval) == (7, 8, 1)
    assert (tetris.grpo.lr, tetris.grpo.kl_coef, tetris.grpo.clip) == (2e-5, 0.08, 0.10)
    assert (tetris.grpo.epochs, tetris.grpo.adv_clip) == (2, 3.0)
    d = game_schedule("2048").grpo
    assert (d.lr, d.kl_coef, d.clip, d.epochs, d.adv_clip) == (5e-5, 0.05, 0.2, 4, None)
    assert game_schedule("diplomacy").grpo.lr == 1e-5
    with pytest.raises(ValueError, match="unknown game .chess.; accepted: 2048"):
        game_schedule("chess")
    with pytest.raises(ValueError, match="group_size"):
        GRPOConfig(group_size=1)


@pytest.mark.local
def test_reward_rises_only_active_adapter_changes_kl_grows() -> None:
    torch = pytest.importorskip("torch")
    from grpo_toy import build, digest, good_mass, rollout

    am, trainer, prompts, good = build()
    base = {n: p.detach().clone() for n, p in am.peft.named_parameters() if "lora_" not in n}
    before_digest = digest(am)
    before = good_mass(am, prompts, good)
    probe = rollout(trainer, prompts, good)  # fixed completions to measure KL on
    trainer.versions["action_taking"] = 0
    assert trainer.kl(probe) == 0.0  # B is zero-initialised: adapter == base
    first = trainer.step(probe)
    assert first.kl == 0.0 and first.optimizer_steps == CONFIG_EPOCHS
    kl_1 = trainer.kl(probe)
    for _ in range(4):
        trainer.step(rollout(trainer, prompts, good))
    after = good_mass(am, prompts, good)
    kl_5 = trainer.kl(probe)
    assert after > before + 0.2, (before, after)  # measured ~0.63 -> ~0.95
    assert 0.0 < kl_1 < kl_5
    after_digest = digest(am)
    assert after_digest["action_taking"] != before_digest["action_taking"]
    for name in ("skill_retrieval", "segmentation", "contract", "curator"):
        assert after_digest[name] == before_digest[name]
    for n, p in am.peft.named_parameters():
        if "lora_" not in n:
            assert torch.equal(p, base[n]), n


CONFIG_EPOCHS = 2


@pytest.mark.local
def test_sampled_logprobs_are_the_policys_and_stale_samples_refused() -> None:
    torch = pytest.importorskip("torch")
    from grpo_toy import build, rollout

    from cosplay_agents.training.optim.grpo import StalePolicyError

    am, trainer, prompts, good = build(seed=1)
    samples = rollout(trainer, prompts, good)
    ids, attn, cmask, old = trainer._batch(samples)
    am.peft.eval()
    with torch.no_grad():
        now = trainer._logprobs(ids, attn)
    assert torch.allclose(now * cmask, old, atol=1e-4)  # ratio starts at the real value, 1
    trainer.step(samples)
    with pytest.raises(StalePolicyError, match="before its update 1"):
        trainer.step(samples)
    stats = trainer.step(samples, allow_stale=True)
    assert stats.stale_samples == len(samples)
    with pytest.raises(ValueError, match="one adapter"):
        trainer.step(
            [samples[0], type(samples[0])(**{**samples[0].__dict__, "adapter": "curator"})]
        )


@pytest.mark.local
def test_zero_spread_groups_contribute_nothing() -> None:
    pytest.importorskip("torch")
    from grpo_toy import build, digest, rollout

    am, trainer, prompts, good = build(seed=2)
    samples = rollout(trainer, prompts, good)
    for s in samples:
        s.reward = 1.0
    before = digest(am)
    stats = trainer.step(samples)
    assert (stats.groups, stats.zero_spread_groups, stats.optimizer_steps) == (2, 2, 0)
    assert digest(am) == before


@pytest.mark.local
def test_greedy_decoding_takes_the_most_likely_token_whatever_the_seed() -> None:
    """Evaluation decodes greedily; sampling at the GRPO temperature is for rollouts only."""
    torch = pytest.importorskip("torch")
    from grpo_toy import build

    am, trainer, prompts, _ = build(seed=1)
    greedy = [trainer.sample("action_taking", prompts[0], n=2, seed=s, greedy=True)
              for s in (0, 1, 2)]  # fmt: skip
    replies = {tuple(s.completion_ids) for draw in greedy for s in draw}
    assert len(replies) == 1  # one reply, whatever the seed or row
    am.activate("action_taking")
    am.peft.eval()
    with torch.no_grad():
        logits = am.peft(input_ids=torch.tensor([prompts[0]])).logits[0, -1]
    assert greedy[0][0].completion_ids[0] == int(logits.argmax())
    sampled = {tuple(s.completion_ids) for s in trainer.sample("action_taking", prompts[0], n=8)}
    assert len(sampled) > 1  # the default still samples (the temperature is 1 here)
