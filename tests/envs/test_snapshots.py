"""snapshot() / restore() on all six envs, and core.snapshot_env / restore_env through wrappers.

Every test plays a seeded prefix with a seeded random legal policy, snapshots, records a
continuation (text and numeric observations, rewards, flags, infos as JSON), restores and
replays it: everything must come out identical, however often the snapshot is restored.
"""

from __future__ import annotations

import json
import pickle
import sys
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import cosplay_envs  # noqa: F401  (registers the ids)
from cosplay_envs import avalon_v0, diplomacy_v0  # diplomacy_v0 loads the engine when built
from cosplay_envs.core import EnvSnapshot, ScenarioError, restore_env, snapshot_env
from cosplay_envs.twenty48 import rules as twenty48

GYM_GAMES = ["cosplay/2048-v0", "cosplay/Candy-v0", "cosplay/Tetris-v0"]
PREFIX, CONTINUATION = 12, 15


# ------------------------------------------------------------------ single-player helpers


def legal_action(rng: np.random.Generator, obs: dict[str, Any]) -> int:
    """A uniformly random legal action (0 when nothing is legal: a documented no-op)."""
    legal = np.flatnonzero(obs["action_mask"])
    return int(rng.choice(legal)) if legal.size else 0


def record(obs: dict[str, Any], info: dict[str, Any]) -> tuple[Any, ...]:
    return obs["text"], obs["observation"].copy(), obs["action_mask"].copy(), json.dumps(info)


def same(a: Any, b: Any) -> bool:
    """Equality that compares numpy arrays by value, inside tuples and lists too."""
    if isinstance(a, np.ndarray) or isinstance(b, np.ndarray):
        return bool(np.array_equal(a, b)) and np.asarray(a).dtype == np.asarray(b).dtype
    if isinstance(a, tuple | list) and isinstance(b, tuple | list):
        return len(a) == len(b) and all(same(x, y) for x, y in zip(a, b, strict=True))
    return a == b


def play(env: gym.Env, obs: dict[str, Any], steps: int, seed: int) -> list[tuple[Any, ...]]:
    """Play ``steps`` seeded random legal actions; record what every step returned."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(legal_action(rng, obs))
        out.append((*record(obs, info), reward, terminated, truncated))
        if terminated or truncated:
            break
    return out


def prefix(env: gym.Env, seed: int = 3, steps: int = PREFIX) -> tuple[dict[str, Any], dict]:
    """Reset with ``seed`` and play a seeded random prefix; returns the last (obs, info)."""
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed + 100)
    for _ in range(steps):
        obs, _, terminated, truncated, info = env.step(legal_action(rng, obs))
        assert not (terminated or truncated), "prefix too long for this test"
    return obs, info


@pytest.fixture(params=GYM_GAMES)
def gym_env(request: pytest.FixtureRequest) -> gym.Env:
    env = gym.make(request.param).unwrapped
    yield env
    env.close()


# ------------------------------------------------------------------ single-player games


def test_restore_replays_the_continuation(gym_env: gym.Env) -> None:
    obs, info = prefix(gym_env)
    snap = gym_env.snapshot()
    first = play(gym_env, obs, CONTINUATION, seed=7)
    for _ in range(2):  # one snapshot, restored twice
        restored = gym_env.restore(snap)
        assert same(record(*restored), record(obs, info))
        assert same(play(gym_env, obs, CONTINUATION, seed=7), first)


def test_restore_into_another_env_of_the_same_game(gym_env: gym.Env) -> None:
    obs, info = prefix(gym_env)
    snap = gym_env.snapshot()
    first = play(gym_env, obs, CONTINUATION, seed=8)
    other = gym.make(gym_env.spec.id).unwrapped  # never reset
    assert same(record(*other.restore(snap)), record(obs, info))
    assert same(play(other, obs, CONTINUATION, seed=8), first)
    assert other.np_random_seed == gym_env.np_random_seed == 3


def test_restore_returns_the_info_of_an_illegal_last_step(gym_env: gym.Env) -> None:
    """The step's own info parts (illegal_reason, step score) come back with the state."""
    obs, _ = gym_env.reset(seed=5)
    rng = np.random.default_rng(5)
    while obs["action_mask"].all():  # play on until some action is masked
        obs, *_ = gym_env.step(legal_action(rng, obs))
    obs, _, _, _, info = gym_env.step(int(np.flatnonzero(obs["action_mask"] == 0)[0]))
    assert "illegal_reason" in info
    snap = gym_env.snapshot()
    gym_env.step(legal_action(rng, obs))
    assert same(record(*gym_env.restore(snap)), record(obs, info))


def scribble(env: gym.Env) -> None:
    """Overwrite every writable array the env (or its Tetris game) holds, in place."""
    game = getattr(env, "_game", None)
    for value in [*vars(env).values(), *vars(game or env).values()]:
        if isinstance(value, np.ndarray) and value.flags.writeable:
            value.fill(1)


def test_snapshot_is_not_changed_by_further_play_or_mutation(gym_env: gym.Env) -> None:
    obs, info = prefix(gym_env)
    snap = gym_env.snapshot()
    frozen = pickle.dumps(snap)
    scribble(gym_env)  # at once: the snapshot shares no array with the env
    assert pickle.dumps(snap) == frozen
    assert same(record(*gym_env.restore(snap)), record(obs, info))
    play(gym_env, obs, CONTINUATION, seed=9)
    scribble(gym_env)
    assert pickle.dumps(snap) == frozen
    restored = gym_env.restore(snap)
    assert same(record(*restored), record(obs, info))
    restored[0]["observation"].fill(0)  # the returned observation is the caller's to change
    assert same(record(*gym_env.restore(snap)), record(obs, info))


def twenty48_scenario(obs: dict[str, Any], info: dict[str, Any]) -> dict[str, Any]:
    board = twenty48.to_values(tuple(int(e) for e in obs["observation"].reshape(-1)))
    return {"board": board, "score": info["score"]}


def candy_scenario(obs: dict[str, Any], info: dict[str, Any]) -> dict[str, Any]:
    board = obs["observation"].tolist()
    return {"board": board, "moves_left": info["moves_left"], "score": info["score"]}


def tetris_scenario(obs: dict[str, Any], info: dict[str, Any]) -> dict[str, Any]:
    board = obs["observation"][:200].reshape(20, 10).tolist()
    return {"board": board, "current": info["current"], "queue": info["queue"],
            "lines": info["lines"], "score": info["score"]}  # fmt: skip


@pytest.mark.parametrize(
    ("game_id", "scenario"),
    [
        ("cosplay/2048-v0", twenty48_scenario),
        ("cosplay/Candy-v0", candy_scenario),
        ("cosplay/Tetris-v0", tetris_scenario),
    ],
)
def test_the_generator_is_restored_not_just_the_board(
    game_id: str, scenario: Callable[[dict[str, Any], dict[str, Any]], dict[str, Any]]
) -> None:
    """2048's spawns, Candy's refills and Tetris's next bag come from the restored generator.

    The same continuation from the snapshot is identical every time; the same position loaded
    as a scenario under other seeds (same actions) spawns, refills or deals differently, so
    the equality is the generator's doing, not the board's.
    """
    env = gym.make(game_id).unwrapped
    obs, info = prefix(env)
    snap, state = env.snapshot(), scenario(obs, info)
    continuations = []
    for _ in range(2):
        env.restore(snap)
        continuations.append(play(env, obs, 6, seed=12))
    assert same(continuations[0], continuations[1])
    other = gym.make(game_id).unwrapped
    differs = []
    for seed in range(5):  # one spawn can coincide by chance; five seeds' six steps cannot
        other.reset(seed=1000 + seed, options={"state": state})
        differs.append(not same(play(other, obs, 6, seed=12), continuations[0]))
    assert any(differs)


def test_restoring_another_games_snapshot_is_refused() -> None:
    source = gym.make("cosplay/2048-v0").unwrapped
    candy = gym.make("cosplay/Candy-v0").unwrapped
    source.reset(seed=0)
    with pytest.raises(
        ScenarioError, match="needs the CandySnapshot.*got TwentyFortyEightSnapshot"
    ):
        candy.restore(source.snapshot())
    with pytest.raises(ScenarioError, match="TetrisSnapshot.*got dict"):
        gym.make("cosplay/Tetris-v0").unwrapped.restore({"board": []})


@pytest.mark.parametrize(
    ("game_id", "kwargs", "field"),
    [
        ("cosplay/Candy-v0", {"scoring": "saga"}, "scoring='saga'"),
        ("cosplay/Candy-v0", {"moves": 30}, "moves=30"),
        ("cosplay/Tetris-v0", {"scoring": "nes"}, "scoring='nes'"),
        ("cosplay/Tetris-v0", {"preview": 2}, "preview=2"),
    ],
)
def test_a_snapshot_of_other_settings_is_refused(game_id: str, kwargs: dict, field: str) -> None:
    source = gym.make(game_id, **kwargs).unwrapped
    source.reset(seed=0)
    with pytest.raises(ScenarioError, match=f"taken with {field}.*accepted"):
        gym.make(game_id).unwrapped.restore(source.snapshot())


def test_snapshot_before_reset_is_an_error(gym_env: gym.Env) -> None:
    with pytest.raises(RuntimeError, match=r"reset\(\)"):
        gym_env.snapshot()


@pytest.mark.parametrize("game_id", GYM_GAMES)
def test_snapshot_env_restores_the_time_limit(game_id: str) -> None:
    env = gym.make(game_id, max_episode_steps=9)
    obs, _ = prefix(env, steps=4)
    snap = snapshot_env(env)
    assert isinstance(snap, EnvSnapshot) and snap.elapsed_steps == (4,)
    first = play(env, obs, 50, seed=5)
    assert len(first) == 5 and first[-1][-1] is True  # truncated at the limit, not over
    fresh = gym.make(game_id, max_episode_steps=9)  # never reset: restore_env allows step
    for target in (env, fresh, env):
        restore_env(target, snap)
        assert same(play(target, obs, 50, seed=5), first)
    with pytest.raises(ScenarioError, match="TimeLimit"):
        restore_env(env.unwrapped, snap)
    with pytest.raises(ScenarioError, match="EnvSnapshot"):
        restore_env(env, env.unwrapped.snapshot())


# ------------------------------------------------------------------ Super Mario Bros


@pytest.mark.mario
@pytest.mark.skipif(sys.version_info < (3, 13), reason="the mario extra needs Python >= 3.13")
def test_mario_restore_replays_the_continuation() -> None:
    env = gym.make("cosplay/SuperMario-v0", max_episode_steps=40)
    try:
        obs, info = env.reset(seed=2)
        for _ in range(10):
            obs, _, _, _, info = env.step(1)
        snap = snapshot_env(env)
        first = play(env, obs, 12, seed=4)
        for _ in range(2):
            assert same(record(*restore_env(env, snap)), record(obs, info))
            assert same(play(env, obs, 12, seed=4), first)
        # reset(options={"state": ...}) still loads the same game state, as an episode start
        obs2, info2 = env.reset(options={"state": snap.env})
        assert obs2["text"] == obs["text"] and info2["reward_parts"]["progress"] == 0.0
        assert same(play(env, obs, 12, seed=4), first)
        other = gym.make("cosplay/SuperMario-v0", frame_skip=2).unwrapped
        with pytest.raises(ScenarioError, match="taken with frame_skip=4"):
            other.restore(snap.env)
        other.close()
        with pytest.raises(ScenarioError, match="MarioSnapshot.*got EnvSnapshot"):
            env.unwrapped.restore(snap)
    finally:
        env.close()


# ------------------------------------------------------------------ AEC helpers


def aec_act(env: Any, rng: np.random.Generator) -> None:
    """Step the selected agent with a seeded random legal action (``None`` when it is done)."""
    _, _, terminated, truncated, info = env.last()
    if terminated or truncated:
        env.step(None)
    elif info.get("legal_orders"):  # Diplomacy orders: one random legal order per unit
        env.step("\n".join(str(rng.choice(v)) for v in info["legal_orders"].values()))
    else:
        valid = info["valid_actions"]
        env.step(str(rng.choice(valid)) if valid else "")


def aec_record(env: Any) -> tuple[Any, ...]:
    obs, reward, terminated, truncated, info = env.last()
    return (
        env.agent_selection,
        obs["text"],
        obs["observation"].copy(),
        reward,
        terminated,
        truncated,
        json.dumps(info),
        json.dumps(env.infos),
        json.dumps(env.rewards),
    )


def aec_play(env: Any, steps: int, seed: int) -> list[tuple[Any, ...]]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(steps):
        if not env.agents:
            break
        aec_act(env, rng)
        if env.agents:
            out.append(aec_record(env))
    return out


def fingerprint(snap: Any) -> bytes:
    """The snapshot's content as bytes; the engine game (not picklable) by its state dict."""
    fields = dict(vars(snap))
    game = fields.pop("game", None)
    state = game.get_state() if game else {}
    state.pop("timestamp", None)  # the engine stamps the wall clock on every get_state()
    engine = json.dumps(state, sort_keys=True, default=str)
    return pickle.dumps(fields) + engine.encode()


def aec_check(
    make: Callable[[], Any], prefix_steps: int, steps: int, scribble: Callable[[Any], None]
) -> None:
    """Prefix, snapshot, continuation; restore (raw and through the wrapper) and replay.

    ``scribble`` edits the raw env's game state in place, to show the snapshot shares none.
    """
    env = make()
    env.reset(seed=4)
    rng = np.random.default_rng(40)
    for _ in range(prefix_steps):
        aec_act(env, rng)
    at = aec_record(env)
    snap = env.unwrapped.snapshot()
    frozen = fingerprint(snap)
    first = aec_play(env, steps, seed=6)
    assert len(first) >= 5
    for info in env.infos.values():  # scribble over the env's state: no aliasing
        info["valid_actions"].append("scribbled")
    scribble(env.unwrapped)
    assert fingerprint(snap) == frozen
    for _ in range(2):  # one snapshot, restored twice
        assert env.unwrapped.restore(snap) is None
        assert same(aec_record(env), at)
        assert same(aec_play(env, steps, seed=6), first)
    env.unwrapped.restore(snap)
    wrapped = snapshot_env(env)
    assert wrapped.elapsed_steps == ()
    for target in (env, make()):  # a never-reset env: restore_env satisfies the wrapper
        assert restore_env(target, wrapped) is None
        assert same(aec_record(target), at)
        assert same(aec_play(target, steps, seed=6), first)


# ------------------------------------------------------------------ Avalon


def test_avalon_restore_replays_the_continuation() -> None:
    def scribble(raw: Any) -> None:
        raw.game.messages.clear()
        raw.game.vote_history.clear()
        raw._scores["player_0"] = 99.0

    aec_check(lambda: avalon_v0.env(rounds=1), prefix_steps=14, steps=40, scribble=scribble)


def test_avalon_restores_the_generator_for_the_next_deal() -> None:
    env = avalon_v0.env()
    env.reset(seed=1)
    snap = env.unwrapped.snapshot()
    env.reset()  # unseeded: the next deal comes from the env's generator
    deal = [env.infos[a]["role"] for a in env.agents], env.agent_selection
    env.unwrapped.restore(snap)
    env.reset()
    assert ([env.infos[a]["role"] for a in env.agents], env.agent_selection) == deal


def test_avalon_refuses_other_snapshots_and_an_unreset_env() -> None:
    env = avalon_v0.env(rounds=0)
    with pytest.raises(RuntimeError, match=r"reset\(\)"):
        env.unwrapped.snapshot()
    env.reset(seed=0)
    with pytest.raises(ScenarioError, match=r"taken with rounds=0.*rounds=1"):
        avalon_v0.env(rounds=1).unwrapped.restore(env.unwrapped.snapshot())
    other = gym.make("cosplay/2048-v0").unwrapped
    other.reset(seed=0)
    with pytest.raises(ScenarioError, match="avalon_v0.restore.*AvalonSnapshot"):
        env.unwrapped.restore(other.snapshot())


# ------------------------------------------------------------------ Diplomacy


@pytest.mark.diplomacy
def test_diplomacy_restore_replays_the_continuation() -> None:
    pytest.importorskip("diplomacy")

    def scribble(raw: Any) -> None:
        raw._messages.clear()
        raw._orders.clear()
        raw._units["FRANCE"].clear()
        raw._game.powers["FRANCE"].units.clear()

    # 10 steps: the negotiation round and three powers' orders; the continuation resolves
    # S1901M and plays into F1901M.
    aec_check(lambda: diplomacy_v0.env(max_phases=4), prefix_steps=10, steps=20, scribble=scribble)


@pytest.mark.diplomacy
def test_diplomacy_snapshot_does_not_share_the_engine_game() -> None:
    pytest.importorskip("diplomacy")
    env = diplomacy_v0.env(negotiation_rounds=0)
    with pytest.raises(RuntimeError, match=r"reset\(\)"):
        env.unwrapped.snapshot()
    env.reset(seed=0)
    snap = env.unwrapped.snapshot()
    assert snap.game is not env.unwrapped._game
    assert snap.game.map is env.unwrapped._game.map  # the map is read-only and shared
    for _ in range(7):  # everyone orders: S1901M is resolved on the engine game
        aec_act(env, np.random.default_rng(0))
    assert env.unwrapped._game.get_current_phase() == "F1901M"
    assert snap.game.get_current_phase() == "S1901M"
    env.unwrapped.restore(snap)
    assert env.unwrapped._game.get_current_phase() == "S1901M"
    assert env.infos["austria"]["phase"] == "S1901M"
    with pytest.raises(ScenarioError, match="negotiation_rounds=0.*negotiation_rounds=1"):
        diplomacy_v0.env().unwrapped.restore(snap)
    avalon = avalon_v0.env()
    avalon.reset(seed=0)
    with pytest.raises(ScenarioError, match="DiplomacySnapshot.*got AvalonSnapshot"):
        env.unwrapped.restore(avalon.unwrapped.snapshot())
