"""Synthetic trajectories with planted skills, known boundaries and known effects."""

from __future__ import annotations

import numpy as np

from cosplay_agents.core.trajectory import Step, Trajectory

#: Planted skills: intention tag, actions, and effects as (int key, +1/-1) and (bool key, value).
PLANTED: dict[str, dict] = {
    "harvest": {"tag": "COLLECT", "actions": ["left", "down"], "ints": {"wood": 1, "energy": -1}},
    "trade": {"tag": "OPTIMIZE", "actions": ["right"], "ints": {"gold": 1, "wood": -1}},
    "feast": {"tag": "SURVIVE", "actions": ["up", "down"], "ints": {"energy": 1, "gold": -1}},
    "forge": {
        "tag": "BUILD",
        "actions": ["up", "right"],
        "ints": {"tools": 1},
        "bools": {"forge_hot": True},
    },
    "cool": {
        "tag": "DEFEND",
        "actions": ["left"],
        "bools": {"forge_hot": False},
        "ints": {"ice": -1},
    },
}

#: Expected contracts (signed literals) for every planted skill.
EXPECTED: dict[str, frozenset[str]] = {
    "harvest": frozenset({"+wood:up", "+energy:down"}),
    "trade": frozenset({"+gold:up", "+wood:down"}),
    "feast": frozenset({"+energy:up", "+gold:down"}),
    "forge": frozenset({"+tools:up", "+forge_hot"}),
    "cool": frozenset({"-forge_hot", "+ice:down"}),
}


def make_trajectory(
    seed: int,
    length: int = 200,
    noise: float = 0.02,
    tag_noise: float = 0.05,
    intentions: bool = True,
    game: str = "synthetic",
) -> tuple[Trajectory, list[str], list[int]]:
    """One trajectory, the planted label of every step, and the planted boundaries."""
    rng = np.random.default_rng(seed)
    state: dict[str, bool | int | str] = {
        "wood": 10,
        "energy": 10,
        "gold": 10,
        "tools": 0,
        "ice": 50,
        "forge_hot": False,
        "weather": "dry",
        "tick": False,
    }
    names = list(PLANTED)
    steps: list[Step] = []
    labels: list[str] = []
    bounds: list[int] = []
    t = 0
    prev = ""
    while t < length:
        if state["forge_hot"]:
            name = "cool"
        else:
            choices = [n for n in names if n not in ("cool", prev)]
            name = str(rng.choice(choices))
        prev = name
        spec = PLANTED[name]
        dur = int(rng.integers(5, 13))
        if t:
            bounds.append(t)
        for i in range(dur):
            if t >= length:
                break
            tag = spec["tag"]
            if rng.random() < tag_noise:
                tag = str(rng.choice(["EXPLORE", "SETUP"]))
            extras = {"intention": f"[{tag}] doing {name}"} if intentions else {}
            action = str(rng.choice(spec["actions"])) if rng.random() > 0.1 else "noop"
            last = i == dur - 1
            reward = 1.0 if last and name in ("trade", "forge") else 0.0
            steps.append(
                Step(
                    t=t,
                    agent="player",
                    text=f"t={t}",
                    action=0,
                    action_name=action,
                    reward=reward,
                    predicates=dict(state),
                    extras=extras,
                )
            )
            labels.append(name)
            # the transition caused by this action
            state["tick"] = not state["tick"]
            if rng.random() < noise:
                state["weather"] = "wet" if state["weather"] == "dry" else "dry"
            if last:
                for key, sign in spec.get("ints", {}).items():
                    state[key] = int(state[key]) + sign * int(rng.integers(1, 4))
                for key, value in spec.get("bools", {}).items():
                    state[key] = value
            t += 1
    traj = Trajectory(
        episode_id=f"synth-{seed}",
        game=game,
        seed=seed,
        agents={"player": "synth"},
        steps=steps,
        meta={"final_predicates": dict(state)},
    )
    return traj, labels, bounds
