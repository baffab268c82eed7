"""``cosplay retention``: base vs. action adapter through lm-eval, offline, on a local task."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

import pytest

pytestmark = pytest.mark.local

QUESTIONS = [
    ("2 + 2 =", ["3", "4", "5", "22"], 1),
    ("The capital of France is", ["Paris", "Rome", "Berlin", "Madrid"], 0),
    ("Water freezes at", ["100 C", "50 C", "0 C", "10 C"], 2),
    ("The opposite of up is", ["left", "right", "down", "over"], 2),
    ("A week has how many days?", ["5", "6", "7", "8"], 2),
    ("The first letter of the alphabet is", ["a", "b", "c", "z"], 0),
]


@pytest.fixture(autouse=True)
def _offline(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    pytest.importorskip("lm_eval")
    monkeypatch.setenv("HF_DATASETS_OFFLINE", "1")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("HF_DATASETS_CACHE", str(tmp_path / "hf-datasets"))


def _task(root: Path, name: str = "tiny_mc", data: Path | None = None) -> Path:
    """A multiple-choice lm-eval task: one YAML and its local JSONL, under ``root/tasks``."""
    folder = root / "tasks"
    folder.mkdir(exist_ok=True)
    if data is None:
        data = folder / "questions.jsonl"
        rows = [{"question": q, "choices": c, "answer": a} for q, c, a in QUESTIONS]
        data.write_text("".join(json.dumps(r) + "\n" for r in rows))
    (folder / f"{name}.yaml").write_text(
        f"task: {name}\n"
        "dataset_path: json\n"
        f"dataset_kwargs:\n  data_files:\n    test: {data}\n"
        "test_split: test\n"
        "output_type: multiple_choice\n"
        'doc_to_text: "Question: {{question}}\\nAnswer:"\n'
        'doc_to_choice: "{{choices}}"\n'
        "doc_to_target: answer\n"
        "metric_list:\n"
        "  - metric: acc\n    aggregation: mean\n    higher_is_better: true\n"
    )
    return folder


def _run(root: Path, *, scale: float, model: str = "folder") -> Path:
    """A fake coevolve run with a real run's layout; the action adapter's LoRA B ~ N(0, scale)."""
    import torch

    from cosplay_agents.training.optim.adapters import AdapterModel
    from cosplay_agents.training.optim.models import tiny_causal_lm

    run = root / "run"
    base, tok = tiny_causal_lm()
    spec = model
    if model == "folder":
        spec = str(root / "base")
        base.save_pretrained(spec)
        tok.save_pretrained(spec)
        base, tok = tiny_causal_lm()
    am = AdapterModel(base, tok)
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for name, p in am.parameters("action_taking").items():
            # every weight from one seeded generator, whatever the adapters' own init;
            # B = 0 (LoRA's own init of B) makes the adapter the identity
            std = scale if "lora_B" in name else 0.3
            p.copy_(torch.randn(p.shape, generator=gen) * std)
    am.save(run / "checkpoints" / "iter-0001" / "adapters")
    config = {
        "model": spec,
        "dtype": "float32",
        "lora": {"r": 16, "alpha": 32, "dropout": 0.05},
        "adapters": {"action": "action_taking"},
    }
    (run / "config.json").write_text(json.dumps(config))
    (run / "summary.json").write_text(json.dumps({"best": {"iteration": 1}}))
    return run


def _doc(report: dict[str, Any]) -> dict[str, Any]:
    return report["results"]["tiny_mc"]["metrics"]["acc,none"]


def test_base_and_adapter_scored_on_every_sample_with_paired_cis(tmp_path: Path) -> None:
    from cosplay_agents.training.evaluate.retention import evaluate_retention

    run = _run(tmp_path, scale=0.5)
    lines: list[str] = []
    report = evaluate_retention(run, ["tiny_mc"], include_path=_task(tmp_path), log=lines.append)
    assert report["checkpoint"] == "iter-0001" and report["adapter"] == "action_taking"
    assert report["n_samples"]["tiny_mc"] == {"original": 6, "effective": 6}
    row = report["results"]["tiny_mc"]
    assert row["n"] == 6 and row["outputs_changed"] > 0  # the adapter really changed log-probs
    acc = _doc(report)
    for part in ("base", "adapter", "drop"):
        low, high = acc[part]["ci95"]
        assert low <= acc[part]["score"] <= high
    assert acc["base"]["method"] == "wilson" and acc["drop"]["method"] == "paired t"
    assert acc["drop"]["score"] == pytest.approx(acc["base"]["score"] - acc["adapter"]["score"])
    assert acc["base"]["score"] != acc["adapter"]["score"]
    saved = json.loads((run / "retention" / "report.json").read_text())
    assert saved["results"] == json.loads(json.dumps(report["results"]))
    md = (run / "retention" / "report.md").read_text()
    assert "| tiny_mc | acc,none | 6 |" in md and "paired t" in md


def test_zero_adapter_scores_exactly_the_base(tmp_path: Path) -> None:
    """With LoRA B = 0 the adapter is the identity: same outputs, drop exactly 0."""
    from cosplay_agents.training.evaluate.retention import evaluate_retention

    run = _run(tmp_path, scale=0.0, model="tiny")
    report = evaluate_retention(
        run, ["tiny_mc"], include_path=_task(tmp_path), checkpoint=1, log=lambda _: None
    )
    acc = _doc(report)
    assert report["results"]["tiny_mc"]["outputs_changed"] == 0
    assert acc["base"] == acc["adapter"] and acc["drop"]["score"] == 0.0


def test_rerun_is_identical_and_leaves_torch_global_stream_alone(tmp_path: Path) -> None:
    import torch

    from cosplay_agents.training.evaluate.retention import evaluate_retention

    run = _run(tmp_path, scale=0.5, model="tiny")
    folder = _task(tmp_path)
    first = evaluate_retention(run, ["tiny_mc"], include_path=folder, log=lambda _: None)
    state = torch.random.get_rng_state()
    again = evaluate_retention(run, ["tiny_mc"], include_path=folder, log=lambda _: None)
    assert torch.equal(torch.random.get_rng_state(), state)
    assert again == first


@pytest.mark.parametrize("weighted", [True, False])
def test_groups_pool_their_documents_or_fall_back_to_stderr(tmp_path: Path, weighted: bool) -> None:
    """A size-weighted group's score is the mean over its documents: paired. An unweighted
    mean of unequal tasks is not, so its CI comes from lm-eval's (pooled) stderr."""
    from cosplay_agents.training.evaluate.retention import evaluate_retention

    folder = _task(tmp_path, "part_a")
    short = folder / "short.jsonl"
    short.write_text("".join((folder / "questions.jsonl").read_text().splitlines(True)[:2]))
    _task(tmp_path, "part_b", data=short)
    (folder / "both.yaml").write_text(
        "group: both\ntask: [part_a, part_b]\naggregate_metric_list:\n"
        f"  - metric: acc\n    aggregation: mean\n    weight_by_size: {str(weighted).lower()}\n"
    )
    run = _run(tmp_path, scale=0.5, model="tiny")
    report = evaluate_retention(run, ["both"], include_path=folder, log=lambda _: None)
    a, b = (report["results"][t]["metrics"]["acc,none"] for t in ("part_a", "part_b"))
    assert a["base"]["score"] != b["base"]["score"]  # so the two means differ
    group = report["results"]["both"]
    assert group["group"]
    acc = group["metrics"]["acc,none"]
    if weighted:
        assert group["n"] == 8 and acc["drop"]["method"] == "paired t"
    else:
        assert acc["drop"]["method"] == "stderr, unpaired"
        assert all(0.0 <= x <= 1.0 for x in acc["base"]["ci95"] + acc["adapter"]["ci95"])
    rows = (run / "retention" / "samples.jsonl").read_text().splitlines()
    assert len(rows) == 8  # part_a's and part_b's documents, once each (not again for the group)


def _cli(args: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    from cosplay_agents.cli import main

    code = main(["retention", *args, "--threads", "1"])
    return code, capsys.readouterr().err


def test_cli_missing_run_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    code, err = _cli([str(tmp_path / "nope"), "--tasks", "tiny_mc"], capsys)
    assert code == 2 and "no config.json" in err


def test_cli_missing_checkpoint_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = _run(tmp_path, scale=0.0, model="tiny")
    code, err = _cli([str(run), "--tasks", "tiny_mc", "--checkpoint", "7"], capsys)
    assert code == 2 and "iter-0007" in err


def test_cli_unknown_task_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = _run(tmp_path, scale=0.0, model="tiny")
    folder = _task(tmp_path)
    code, err = _cli([str(run), "--tasks", "no_such_task", "--include-path", str(folder)], capsys)
    assert code == 2 and "unknown lm-eval task" in err and "no_such_task" in err


def test_cli_missing_task_data_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run = _run(tmp_path, scale=0.0, model="tiny")
    folder = _task(tmp_path, data=tmp_path / "absent.jsonl")
    code, err = _cli([str(run), "--tasks", "tiny_mc", "--include-path", str(folder)], capsys)
    assert code == 2 and "not available locally" in err and "absent.jsonl" in err


def test_cli_without_lm_eval_names_the_extra(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    run = _run(tmp_path, scale=0.0, model="tiny")
    for name in [m for m in sys.modules if m == "lm_eval" or m.startswith("lm_eval.")]:
        monkeypatch.delitem(sys.modules, name)  # restored after the test
    monkeypatch.setitem(sys.modules, "lm_eval", None)  # import lm_eval -> ImportError
    code, err = _cli([str(run), "--tasks", "tiny_mc"], capsys)
    assert code == 2 and "cosplay[retention]" in err


def test_cli_prints_the_report(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from cosplay_agents.cli import main

    run = _run(tmp_path, scale=0.5, model="tiny")
    folder = _task(tmp_path)
    args = ["retention", str(run), "--tasks", "tiny_mc", "--include-path", str(folder)]
    code = main([*args, "--threads", "1"])
    out = capsys.readouterr().out
    assert code == 0 and out.startswith("# Retention: iter-0001")
