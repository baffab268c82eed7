"""Rollouts served by an OpenAI-compatible server: vLLM's LoRA routes, pushes, stale replies.

Everything runs against the package's fake server on 127.0.0.1, which plays vLLM's dynamic
LoRA endpoints (``/v1/load_lora_adapter``, ``/v1/unload_lora_adapter``) with vLLM's messages
and status codes. No GPU and no real vLLM here: what a real server does beyond those shapes
(loading the weights, sampling with them) is not exercised.
"""

from __future__ import annotations

import json
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any

import pytest

from cosplay_agents.llm.fake_server import FakeChatServer


def _post(server: FakeChatServer, route: str, body: dict[str, Any]) -> tuple[int, Any]:
    request = urllib.request.Request(
        f"http://127.0.0.1:{server.port}{route}",
        json.dumps(body).encode(),
        {"Content-Type": "application/json"},
        method="POST",
    )
    try:
        with urllib.request.urlopen(request, timeout=10) as response:
            status, raw, kind = response.status, response.read(), response.headers["Content-Type"]
    except urllib.error.HTTPError as exc:
        status, raw, kind = exc.code, exc.read(), exc.headers["Content-Type"]
    return status, raw.decode() if kind.startswith("text/plain") else json.loads(raw)


def _adapter_folder(root: Path, name: str, rank: int) -> Path:
    folder = root / name
    folder.mkdir()
    (folder / "adapter_config.json").write_text(json.dumps({"r": rank, "peft_type": "LORA"}))
    (folder / "adapter_model.safetensors").write_bytes(b"")
    return folder


def _chat(server: FakeChatServer, model: str) -> tuple[int, Any]:
    return _post(server, "/v1/chat/completions", {"model": model, "messages": [
        {"role": "user", "content": "hi"}]})  # fmt: skip


def test_fake_server_plays_vllms_lora_routes(tmp_path: Path) -> None:
    good = _adapter_folder(tmp_path, "a-v0", rank=8)
    wide = _adapter_folder(tmp_path, "wide", rank=32)
    with FakeChatServer("ok", models=["base"], profile="vllm") as server:
        load = "/v1/load_lora_adapter"
        assert _post(server, load, {"lora_name": "a-v0", "lora_path": str(good)}) == (
            200, "Success: LoRA adapter 'a-v0' added successfully.")  # fmt: skip
        status, body = _post(server, load, {"lora_name": "a-v0", "lora_path": str(good)})
        assert (
            status == 400 and body["message"] == "The lora adapter 'a-v0' has already been loaded."
        )
        status, body = _post(server, load, {"lora_name": "b", "lora_path": str(tmp_path / "no")})
        assert status == 404 and "No adapter found for" in body["message"]
        status, body = _post(server, load, {"lora_name": "w", "lora_path": str(wide)})
        assert (status, body["message"]) == (400, "LoRA rank 32 is greater than max_lora_rank 16.")
        status, body = _post(server, load, {"lora_name": "", "lora_path": str(good)})
        assert status == 400 and body["type"] == "InvalidUserInput"
        status, body = _post(server, load, {"lora_name": "c"})
        assert status == 422 and body["detail"][0]["loc"] == ["body", "lora_path"]
        with urllib.request.urlopen(f"{server.base_url}/models", timeout=10) as response:
            cards = json.loads(response.read())["data"]
        assert cards == [
            {"id": "base", "object": "model", "owned_by": "cosplay"},
            {"id": "a-v0", "object": "model", "owned_by": "vllm", "root": str(good),
             "parent": "base"},
        ]  # fmt: skip
        status, body = _chat(server, "a-v0")
        assert status == 200 and body["model"] == "a-v0"
        server.answer_next_as(lambda asked: asked.replace("v0", "v9"), k=1)
        assert _chat(server, "a-v0")[1]["model"] == "a-v9"
        assert _chat(server, "a-v0")[1]["model"] == "a-v0"  # the hook was for one reply
        status, body = _chat(server, "a-v1")
        assert (status, body["message"]) == (404, "The model `a-v1` does not exist.")
        unload = "/v1/unload_lora_adapter"
        assert _post(server, unload, {"lora_name": "a-v0"}) == (
            200, "Success: LoRA adapter 'a-v0' removed successfully.")  # fmt: skip
        status, body = _post(server, unload, {"lora_name": "a-v0"})
        assert status == 404 and body["message"] == "The lora adapter 'a-v0' cannot be found."
        assert _chat(server, "a-v0")[0] == 404  # unloaded: no longer a model name
        assert server.loras.log == [("load", "a-v0", str(good)), ("unload", "a-v0", None)]
    with FakeChatServer("ok", runtime_lora_updating=False) as server:
        assert _post(server, load, {"lora_name": "a", "lora_path": str(good)}) == (
            404, {"detail": "Not Found"})  # fmt: skip


# -- the pusher and the served backend over the tiny model ---------------------------------


@pytest.fixture(scope="module")
def tiny() -> Any:
    pytest.importorskip("torch")
    from cosplay_agents.training.optim.adapters import AdapterModel, LoraSettings

    return AdapterModel.from_pretrained(
        "tiny", names=("act", "pick"), settings=LoraSettings(r=4, alpha=8)
    )


def _bump(model: Any, adapter: str, by: float) -> None:
    """Change one adapter's weights, as an optimiser step would."""
    import torch

    with torch.no_grad():
        for param in model.parameters(adapter).values():
            param.add_(by)


def _peft_weights(state: dict[str, Any]) -> dict[str, list[float]]:
    return {k: v.flatten().tolist() for k, v in sorted(state.items())}


@pytest.mark.local
def test_pushes_write_peft_folders_and_swap_versions_in_order(tiny: Any, tmp_path: Path) -> None:
    from peft import PeftModel
    from peft.utils import get_peft_model_state_dict

    from cosplay_agents.training.optim.models import load_base
    from cosplay_agents.training.rollout.server import RolloutServer

    with FakeChatServer("ok", models=["tiny"], profile="vllm") as fake:
        server = RolloutServer(fake.base_url.removesuffix("/v1"), tiny, adapter_dir=tmp_path / "ad")
        assert server.url == fake.base_url  # the /v1 is added
        assert server.connect({"act": 0, "pick": 0}) == "tiny"
        _bump(tiny, "act", 0.01)
        assert server.push({"act": 1, "pick": 0}) == ["act-v1"]
        assert server.push({"act": 1, "pick": 0}) == []  # nothing moved, nothing sent
        _bump(tiny, "act", 0.01)
        assert server.push({"act": 2, "pick": 0}) == ["act-v2"]
        root = str(tmp_path / "ad")
        assert fake.loras.log == [
            ("load", "act-v0", f"{root}/act-v0"),
            ("load", "pick-v0", f"{root}/pick-v0"),
            ("unload", "act-v0", None),
            ("load", "act-v1", f"{root}/act-v1"),
            ("unload", "act-v1", None),
            ("load", "act-v2", f"{root}/act-v2"),
        ]
        assert fake.loras.loaded == {"pick-v0": f"{root}/pick-v0", "act-v2": f"{root}/act-v2"}
        # the served version and the one before it stay on disk, older ones go
        assert sorted(p.name for p in (tmp_path / "ad").iterdir()) == ["act-v1", "act-v2",
                                                                        "pick-v0"]  # fmt: skip
        folder = tmp_path / "ad" / "act-v2"
        assert {"adapter_config.json", "adapter_model.safetensors"} <= {
            p.name for p in folder.iterdir()
        }
        assert json.loads((folder / "adapter_config.json").read_text())["r"] == 4
        base, _ = load_base("tiny")
        loaded = PeftModel.from_pretrained(base, str(folder), adapter_name="act")
        assert _peft_weights(get_peft_model_state_dict(loaded, adapter_name="act")) == (
            _peft_weights(get_peft_model_state_dict(tiny.peft, adapter_name="act")))  # fmt: skip
        assert server.drain()["pushed"] == ["act-v0", "pick-v0", "act-v1", "act-v2"]
        server.close()

        # A second run on the same server (a resume) clears this run's names, then loads its own.
        again = RolloutServer(fake.base_url, tiny, adapter_dir=tmp_path / "ad")
        fake.loras.log.clear()
        again.connect({"act": 2, "pick": 0})
        assert sorted(fake.loras.log[:2]) == [
            ("unload", "act-v2", None),
            ("unload", "pick-v0", None),
        ]
        assert [entry[:2] for entry in fake.loras.log[2:]] == [
            ("load", "act-v2"),
            ("load", "pick-v0"),
        ]
        again.close()


@pytest.mark.local
@pytest.mark.filterwarnings("ignore::cosplay_agents.llm.planning.ModelMismatchWarning")
def test_stale_replies_are_counted_asked_again_then_refused(tiny: Any, tmp_path: Path) -> None:
    from cosplay_agents.training.optim.grpo_config import GRPOConfig
    from cosplay_agents.training.rollout.served_chat import RolloutServerError, StaleAdapterError
    from cosplay_agents.training.rollout.server import RolloutServer

    messages = [{"role": "user", "content": "move?"}]
    with FakeChatServer("ACTION: 1", models=["tiny"], profile="vllm") as fake:
        server = RolloutServer(fake.base_url, tiny, adapter_dir=tmp_path, stale_retries=1)
        server.connect({"act": 0, "pick": 0})
        server.push({"act": 1, "pick": 0})
        backend = server.backend(GRPOConfig(temperature=0.9, max_new_tokens=12), 512)
        fake.reset_log()
        result = backend.chat(messages, adapter="act", temperature=0.0, max_tokens=99, seed=5)
        assert (result.text, result.model, result.adapter) == ("ACTION: 1", "act-v1", "act")
        (sent,) = [r["body"] for r in fake.requests]
        assert (sent["model"], sent["temperature"], sent["top_p"], sent["max_tokens"]) == (
            "act-v1", 0.9, 1.0, 12)  # the trainer's sampling, not the caller's  # fmt: skip
        assert sent["seed"] == 5

        fake.answer_next_as("act-v0", k=1)  # one stale reply: refused, asked again, served
        assert backend.chat(messages, adapter="act").model == "act-v1"
        assert server.replies.stale == 1
        fake.answer_next_as("act-v0", k=2)  # stale again on the retry: the run must stop
        with pytest.raises(
            StaleAdapterError, match="2 replies in a row came from the older 'act-v0'"
        ):
            backend.chat(messages, adapter="act")
        assert server.replies.stale == 3
        fake.answer_next_as("someone-else", k=1)  # not a version of ours: no retry
        with pytest.raises(RolloutServerError, match="the reply came from 'someone-else'"):
            backend.chat(messages, adapter="act")
        assert backend.chat(messages).model == "tiny"  # the base model, no adapter
        row = server.drain()
        assert row["stale_replies"] == 3
        assert row["calls"] == {"act-v1": 2, "tiny": 1}
        assert server.drain()["calls"] == {}  # drained
        with pytest.raises(RolloutServerError, match="has not been pushed"):
            backend.chat(messages, adapter="nope")
        server.close()


@pytest.mark.local
def test_a_server_without_runtime_lora_updating_is_a_clear_error(tiny: Any, tmp_path: Path) -> None:
    from cosplay_agents.training.rollout.served_chat import RolloutServerError
    from cosplay_agents.training.rollout.server import RolloutServer

    hint = "VLLM_ALLOW_RUNTIME_LORA_UPDATING=True"
    with FakeChatServer("ok", models=["tiny"], runtime_lora_updating=False) as fake:
        server = RolloutServer(fake.base_url, tiny, adapter_dir=tmp_path / "a")
        with pytest.raises(RolloutServerError, match=f"HTTP 404 .Not Found.*{hint}"):
            server.connect({"act": 0, "pick": 0})
    with FakeChatServer("ok", models=["tiny"]) as fake:
        server = RolloutServer(fake.base_url, tiny, adapter_dir=tmp_path / "b")
        server.connect({"act": 0, "pick": 0})
        fake.fail_next(405, body={"detail": "Method Not Allowed"})
        with pytest.raises(RolloutServerError, match=f"HTTP 405.*{hint}"):
            server.push({"act": 1, "pick": 0})
        server.close()
    with FakeChatServer("ok", models=["tiny"], max_lora_rank=2) as fake:
        server = RolloutServer(fake.base_url, tiny, adapter_dir=tmp_path / "c", server_dir="/srv/x")
        with pytest.raises(RolloutServerError, match="from '/srv/x/act-v0'.*HTTP 404.*No adapter"):
            server.connect({"act": 0, "pick": 0})  # the server cannot see /srv/x here
        server = RolloutServer(fake.base_url, tiny, adapter_dir=tmp_path / "c")
        with pytest.raises(RolloutServerError, match="LoRA rank 4 is greater than max_lora_rank 2"):
            server.connect({"act": 0, "pick": 0})


# -- a short coevolve run on 2048 with the tiny model, its rollouts served by the fake ----------


def _script(messages: list[dict[str, Any]], body: dict[str, Any]) -> str:
    """Usable replies of the decision agent (skill choice, then intention and action)."""
    system = str(messages[0].get("content", "")) if messages else ""
    if "next strategy" in system:
        return "REASONING: fine\nSKILL: 1"
    return "INTENTION: [MERGE] merge toward the corner\nACTION: 1"


@pytest.fixture(scope="module")
def served_run(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    pytest.importorskip("torch")
    from cosplay_agents.training.loop import CoevolveConfig, coevolve
    from cosplay_agents.training.optim.adapters import LoraSettings

    run_dir = tmp_path_factory.mktemp("served-run")
    lines: list[str] = []
    with FakeChatServer(_script, models=["tiny"], profile="vllm") as fake:
        cfg = CoevolveConfig(
            game="2048", run_dir=run_dir, model="tiny", iterations=2, episodes_per_iteration=2,
            checkpoint_interval=5, group_size=3, group_states=3, lookahead=1, max_steps=3,
            validation_seeds=(100_000,), eval_seeds=(200_000,), sft_episodes=1, sft_epochs=1,
            lora=LoraSettings(r=4, alpha=8), rollout_server=fake.base_url,
        )  # fmt: skip
        summary = coevolve(cfg, log=lines.append)
        asked = [r["body"]["model"] for r in fake.requests if r["path"] == "/v1/chat/completions"]
        return {
            "dir": run_dir, "summary": summary, "lines": lines, "url": fake.base_url,
            "log": list(fake.loras.log), "loaded": dict(fake.loras.loaded), "asked": asked,
        }  # fmt: skip


def _calls_by_iteration(run_dir: Path) -> dict[int, list[dict[str, Any]]]:
    from cosplay_agents.core.records import DecisionRecord
    from cosplay_agents.core.trajectory import read_mcap

    out: dict[int, list[dict[str, Any]]] = {}
    for folder in sorted((run_dir / "rollouts").glob("iter-*")):
        it = int(folder.name.removeprefix("iter-"))
        for path in sorted(folder.glob("iter*.mcap")):
            for step in read_mcap(path).steps:
                record = DecisionRecord.from_extras(step.extras)
                assert record is not None
                out.setdefault(it, []).extend(c.as_dict() for c in record.calls)
    return out


@pytest.mark.local
@pytest.mark.slow
def test_coevolve_rollouts_are_served_and_adapters_pushed_after_each_step(
    served_run: dict[str, Any],
) -> None:
    from cosplay_agents.training.rollout.served_chat import parse_served_name

    run_dir, log = served_run["dir"], served_run["log"]
    config = json.loads((run_dir / "config.json").read_text())
    assert config["rollout_server"] == served_run["url"]
    assert f"rollout server {served_run['url']}: base model 'tiny'" in served_run["lines"]
    metrics = json.loads((run_dir / "metrics.json").read_text())
    # the trainer's versions, iteration by iteration, from the GRPO step stats
    versions = dict.fromkeys(["skill_retrieval", "action_taking", "segmentation", "contract",
                              "curator"], 0)  # fmt: skip
    assert metrics[0]["rollout_server"]["pushed"] == [f"{a}-v0" for a in versions]
    served_before = {0: dict(versions)}
    for row in metrics[1:]:
        it, before = row["iteration"], dict(versions)
        for adapter, stats in row["grpo"].items():
            if isinstance(stats, dict) and "version" in stats:
                versions[adapter] = stats["version"]
        moved = sorted(f"{a}-v{v}" for a, v in versions.items() if v != before[a])
        server = row["rollout_server"]
        assert sorted(server["pushed"]) == moved, it  # pushed after the step, every change
        assert server["serving"] == {a: f"{a}-v{v}" for a, v in sorted(versions.items())}
        assert server["stale_replies"] == 0 and server["base_model"] == "tiny"
        assert sum(server["calls"].values()) > row["decisions"]  # rollouts + validation
        served_before[it] = before
    assert versions["action_taking"] == 2  # this seeded run steps the action adapter twice
    # unload/load in order: each new version replaces the one before it, never two at once
    trained = [e for e in log if e[0] == "load"][: 5 + sum(versions.values())]
    by_adapter: dict[str, list[int]] = {}
    for _kind, name, _path in trained:
        adapter, version = parse_served_name(name)  # type: ignore[misc]
        by_adapter.setdefault(adapter, []).append(version)
    assert by_adapter == {a: list(range(v + 1)) for a, v in versions.items()}
    for i, (kind, name, _path) in enumerate(log):
        adapter, version = parse_served_name(name)  # type: ignore[misc]
        if kind == "load" and i >= 5:
            assert log[i - 1][0] == "unload" and parse_served_name(log[i - 1][1])[0] == adapter
    # every rollout call was played by the server with the version current at that time
    for it, calls in _calls_by_iteration(run_dir).items():
        if it == 0:
            continue  # the cold start's scripted teacher
        assert calls and all(c.get("training") is None for c in calls)  # no local sampling
        expected = {f"{a}-v{v}" for a, v in served_before[it].items()}
        assert {c["model"] for c in calls} <= expected, it
        assert {c["model"] for c in calls} <= set(served_run["asked"])


@pytest.mark.local
@pytest.mark.slow
def test_the_best_iterations_adapters_play_the_evaluation_from_peft_folders(
    served_run: dict[str, Any],
) -> None:
    import torch
    from peft.utils import load_peft_weights

    run_dir, summary = served_run["dir"], served_run["summary"]
    best = run_dir / "checkpoints" / f"iter-{summary['best']['iteration']:04d}"
    versions = json.loads((best / "state.json").read_text())["versions"]
    serving = {a: f"{a}-v{v}" for a, v in sorted(versions.items())}
    assert summary["rollout_server"]["serving"] == serving
    assert served_run["loaded"] == {
        name: str(run_dir / "served-adapters" / name) for name in serving.values()
    }
    assert summary["rollout_server"]["calls"]  # the evaluation episode was served
    for adapter, name in serving.items():
        folder = run_dir / "served-adapters" / name
        assert json.loads((folder / "adapter_config.json").read_text())["peft_type"] == "LORA"
        pushed = load_peft_weights(str(folder), device="cpu")
        kept = load_peft_weights(str(best / "adapters" / adapter), device="cpu")
        assert sorted(pushed) == sorted(kept)
        assert all(torch.equal(pushed[k], kept[k]) for k in kept), adapter


def test_the_coevolve_command_takes_the_rollout_server_flags(tmp_path: Path) -> None:
    pytest.importorskip("torch")
    from run_helpers import coevolve_parser

    from cosplay_agents.training.cli import _build_config, coevolve_command

    parser = coevolve_parser()
    flags = ["--rollout-server", "http://gpu-box:8000/v1", "--adapter-dir", str(tmp_path / "a"),
             "--adapter-dir-on-server", "/mnt/ad", "--stale-retries", "0"]  # fmt: skip
    args = parser.parse_args(["--game", "2048", "--run-dir", str(tmp_path), *flags])
    cfg = _build_config(args, {})
    assert (cfg.rollout_server, cfg.adapter_dir, cfg.adapter_dir_on_server, cfg.stale_retries) == (
        "http://gpu-box:8000/v1", tmp_path / "a", "/mnt/ad", 0)  # fmt: skip
    bad = parser.parse_args(
        ["--game", "2048", "--rollout-server", "gpu-box:8000", "--threads", "1"]
    )
    assert coevolve_command(bad) == 2  # a clear error before any model is built
    orphan = parser.parse_args(["--game", "2048", "--adapter-dir", "x", "--threads", "1"])
    assert coevolve_command(orphan) == 2
