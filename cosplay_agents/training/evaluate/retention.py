"""``cosplay retention RUN_DIR --tasks ...``: the action adapter's general-reasoning check.

The paper checks that co-evolution does not cost general reasoning (Appendix "Generalization
onto General LLM Reasoning Tasks": Math-500 and MMLU-Pro, base model vs. the trained model).
This module runs that comparison with EleutherAI's lm-eval harness rather than a scorer of our
own: the run's base model (resolved exactly as training resolved it, so the adapter sits on the
weights it was trained on) is scored once with every adapter disabled and once through the
``action_taking`` adapter (the one that answers free text), by lm-eval's Hugging Face model
class, on the same documents.

Everything is offline. Tasks are lm-eval task definitions (built-in or from ``include_path``)
whose data is on this machine: local files (``dataset_path: json`` with ``data_files``) or a
Hugging Face ``datasets`` cache filled beforehand. The hub is switched off for the call, so a
task whose data is not local is an error, never a download.

Intervals (95 %), per task and metric:

- base and adapter scores: Wilson for per-sample 0/1 scores (accuracy, exact match), else a
  Student-t interval over the per-sample scores;
- the drop (score lost by the adapter): a paired Student-t interval over the per-document
  differences, since both models answer the same documents;
- where lm-eval gives no per-sample scores whose mean is the task's score (corpus-level
  metrics; groups that do not pool their documents), ``score +- 1.96 stderr`` from lm-eval's
  own stderr, and for the drop the unpaired ``1.96 sqrt(se_base^2 + se_adapter^2)``, which
  ignores the pairing and is therefore wider. Each row names the method it used.
"""

from __future__ import annotations

import argparse
import importlib.metadata
import json
import os
import sys
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from cosplay_agents.core.adapters import AdapterMap
from cosplay_agents.core.atomic import write_text_atomic
from cosplay_agents.core.config_flags import Flags
from cosplay_agents.training.evaluate.retention_stats import compare
from cosplay_agents.training.optim.models import load_base

__all__ = [
    "HELP",
    "SUBCOMMANDS",
    "RetentionError",
    "configure_retention_parser",
    "evaluate_retention",
    "report_markdown",
    "retention_command",
]

HELP = "score the base model and the trained action adapter on local lm-eval tasks"
#: lm-eval's own default few-shot seed; it seeds the task's private sampler, nothing global.
_FEWSHOT_SEED = 1234


class RetentionError(Exception):
    """A retention check that cannot run as asked (missing run, task, data or extra)."""


def _adapter_folder(
    run: Path, checkpoint: int | str | os.PathLike[str] | None
) -> tuple[Path, Path, str]:
    """The checkpoint, its action adapter's folder and name, checked before anything loads."""
    if not (run / "config.json").is_file():
        raise RetentionError(f"{run} is not a coevolve run (no config.json)")
    cfg = json.loads((run / "config.json").read_text())
    name = AdapterMap.from_mapping(cfg.get("adapters") or {}).adapter_for("action")
    if name is None:
        raise RetentionError(f"{run} has no action adapter (adapters.action is null)")
    if checkpoint is None:
        summary = run / "summary.json"
        if not summary.is_file():
            raise RetentionError(f"{run} has no summary.json: finish the run or give a checkpoint")
        try:
            checkpoint = int(json.loads(summary.read_text())["best"]["iteration"])
        except (ValueError, KeyError, TypeError) as exc:
            raise RetentionError(f"{summary} names no best iteration ({exc!r})") from exc
    if isinstance(checkpoint, int) or str(checkpoint).isdigit():
        folder = run / "checkpoints" / f"iter-{int(checkpoint):04d}"
    else:
        given = Path(checkpoint)
        folder = given if given.is_dir() else run / "checkpoints" / given
    adapters = folder / "adapters"
    sub = adapters / name  # PEFT writes a non-default adapter into a subfolder of its name
    found = sub if sub.is_dir() else adapters
    if not (found / "adapter_config.json").is_file():
        raise RetentionError(f"no checkpoint with adapter {name!r} at {folder}")
    return folder, found, name


@contextmanager
def _hub_off() -> Iterator[None]:
    """Switch the Hugging Face hub off for the call, then restore the caller's settings.

    The environment variables cover modules imported inside the block; ``datasets`` and
    ``huggingface_hub`` read them once at import, so where they are already loaded (another
    part of the process used them) their flags are set too.
    """
    keys = ("HF_HUB_OFFLINE", "HF_DATASETS_OFFLINE")
    saved_env = {k: os.environ.get(k) for k in keys}
    os.environ.update(dict.fromkeys(keys, "1"))
    flags = [
        (mod, attr)
        for module, attrs in (
            ("huggingface_hub.constants", ("HF_HUB_OFFLINE",)),
            ("datasets.config", ("HF_HUB_OFFLINE", "HF_DATASETS_OFFLINE")),
        )
        if (mod := sys.modules.get(module)) is not None
        for attr in attrs
    ]
    saved_flags = [getattr(mod, attr) for mod, attr in flags]
    for mod, attr in flags:
        setattr(mod, attr, True)
    try:
        yield
    finally:
        for (mod, attr), value in zip(flags, saved_flags, strict=True):
            setattr(mod, attr, value)
        for k, v in saved_env.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _task_manager(tasks: Sequence[str], include_path: str | None) -> Any:
    """An lm-eval TaskManager that knows every name in ``tasks``.

    Indexing lm-eval's ~15 000 built-in task files takes seconds, so tasks that the user's own
    folder defines are looked up there alone; built-ins are indexed only when needed.
    """
    from lm_eval.tasks import TaskManager  # optional `retention` extra, loaded on use

    if include_path is not None:
        own = TaskManager(include_path=include_path, include_defaults=False)
        if all(t in own.all_tasks for t in tasks):
            return own
    manager = TaskManager(include_path=include_path)
    unknown = [t for t in tasks if t not in manager.all_tasks and not Path(t).is_file()]
    if unknown:
        where = f" nor under {include_path}" if include_path else " (give --include-path)"
        raise RetentionError(f"unknown lm-eval task(s) {unknown}: not built in{where}")
    return manager


def _leaf_tasks(task_dict: dict[Any, Any]) -> Iterator[Any]:
    """The Task objects of lm-eval's (nested, group -> members) task dictionary."""
    for value in task_dict.values():
        if isinstance(value, dict):
            yield from _leaf_tasks(value)
        elif hasattr(value, "set_config"):
            yield value


def _load_tasks(manager: Any, tasks: Sequence[str], num_fewshot: int | None) -> Any:
    """Fresh task objects (lm-eval keeps per-run state on them), data read from local files."""
    from lm_eval.tasks import get_task_dict  # optional `retention` extra, loaded on use

    flat = hasattr(manager, "load")  # lm-eval >= 0.4.12; get_task_dict is deprecated there
    try:
        loaded = manager.load(list(tasks)) if flat else get_task_dict(list(tasks), manager)
    except KeyError as exc:  # a group naming a task only the built-ins define
        raise RetentionError(f"cannot resolve {list(tasks)}: {exc}") from exc
    except OSError as exc:  # missing data file, or a hub dataset not in the local cache
        raise RetentionError(
            f"task data is not available locally ({exc}); nothing is downloaded: point the "
            "task at local files (dataset_path: json, data_files) or fill the datasets cache"
        ) from exc
    except ImportError as exc:  # e.g. the math tasks need `pip install 'lm-eval[math]'`
        raise RetentionError(f"a task needs a package that is not installed: {exc}") from exc
    leaves = loaded["tasks"].values() if flat else _leaf_tasks(loaded)
    for task in leaves:  # what lm-eval's simple_evaluate does, minus the global seeding
        if num_fewshot is not None and task.get_config("num_fewshot") != 0:
            task.set_config(key="num_fewshot", value=num_fewshot)
        elif task.get_config("num_fewshot") is None:
            task.set_config(key="num_fewshot", value=0)
        task.set_fewshot_seed(seed=_FEWSHOT_SEED)
    return loaded


def evaluate_retention(
    run_dir: str | os.PathLike[str],
    tasks: Sequence[str],
    *,
    include_path: str | os.PathLike[str] | None = None,
    checkpoint: int | str | os.PathLike[str] | None = None,
    limit: int | float | None = None,
    batch_size: int | str = 1,
    device: str = "cpu",
    num_fewshot: int | None = None,
    apply_chat_template: bool = False,
    log: Callable[[str], None] = print,
) -> dict[str, Any]:
    """Score the run's base model and its action adapter on ``tasks``; write ``retention/``.

    Args:
        run_dir: a ``cosplay coevolve`` run folder.
        tasks: lm-eval task, group or tag names (or task YAML paths).
        include_path: a folder of the user's own task YAMLs.
        checkpoint: iteration number or checkpoint folder (default: the best iteration).
        limit: first ``limit`` documents per task (a fraction if below 1; a smoke test, not
            the benchmark's score).
        batch_size: lm-eval batch size (an int, or ``"auto"``).
        device: where the model runs (``cpu``, ``cuda``...).
        num_fewshot: few-shot examples (default: each task's own setting, else 0).
        apply_chat_template: format prompts with the tokenizer's chat template.
        log: progress lines.

    Returns:
        The report, also written to ``RUN_DIR/retention/report.json`` and ``report.md``; the
        paired per-document scores go to ``samples.jsonl`` there.

    Raises:
        RetentionError: no such run or checkpoint, an unknown task, task data that is not
            local, or lm-eval not installed.
    """
    run = Path(run_dir)
    tasks = list(tasks)
    if not tasks:
        raise RetentionError("no tasks given")
    folder, adapter_dir, name = _adapter_folder(run, checkpoint)
    cfg = json.loads((run / "config.json").read_text())
    include = None if include_path is None else str(include_path)
    with _hub_off():
        try:
            from lm_eval.evaluator import evaluate  # optional `retention` extra, loaded on use
            from lm_eval.models.huggingface import HFLM  # optional `retention` extra, on use
        except ImportError as exc:
            raise RetentionError(
                f"needs lm-eval: pip install 'cosplay[retention]' ({exc})"
            ) from exc
        import torch  # optional `local` extra (torch), loaded on use
        from peft import PeftModel  # optional `local` extra (torch), loaded on use

        manager = _task_manager(tasks, include)
        task_dicts = [_load_tasks(manager, tasks, num_fewshot) for _ in ("base", "adapter")]
        try:  # the base the adapter was trained on, resolved as training resolves it
            model, tok = load_base(str(cfg["model"]), dtype=str(cfg.get("dtype", "float32")))
        except FileNotFoundError as exc:
            raise RetentionError(str(exc)) from exc
        with torch.random.fork_rng(devices=[]):  # LoRA's init draws: keep the caller's stream
            peft = PeftModel.from_pretrained(model, str(adapter_dir), adapter_name=name)
        peft.to(device).eval()
        lm = HFLM(pretrained=peft, tokenizer=tok, batch_size=batch_size)
        options: dict[str, Any] = {
            "limit": limit,
            "log_samples": True,
            "apply_chat_template": apply_chat_template,
            "fewshot_as_multiturn": apply_chat_template,
        }
        log(f"retention: scoring the base model ({cfg['model']}) on {', '.join(tasks)}")
        with peft.disable_adapter():  # exactly the base weights: GRPO's KL reference
            base = evaluate(lm=lm, task_dict=task_dicts[0], **options)
        log(f"retention: scoring adapter {name!r} of {folder.name}")
        adapted = evaluate(lm=lm, task_dict=task_dicts[1], **options)
    report: dict[str, Any] = {
        "run_dir": str(run),
        "checkpoint": folder.name,
        "adapter": name,
        "model": cfg["model"],
        "dtype": cfg.get("dtype", "float32"),
        "tasks": tasks,
        "include_path": include,
        "limit": limit,
        "num_fewshot": num_fewshot,
        "apply_chat_template": apply_chat_template,
        "lm_eval": importlib.metadata.version("lm_eval"),
        "n_samples": base.get("n-samples", {}),
        "n_shot": base.get("n-shot", {}),
    }
    report["results"], samples = compare(base, adapted)
    if all(row["outputs_changed"] == 0 for row in report["results"].values()):
        log(f"retention: adapter {name!r} changed no output; are its LoRA weights zero?")
    out = run / "retention"
    write_text_atomic(out / "report.json", json.dumps(report, indent=1, sort_keys=True) + "\n")
    write_text_atomic(out / "report.md", report_markdown(report))
    lines = "".join(json.dumps(row, sort_keys=True) + "\n" for row in samples)
    write_text_atomic(out / "samples.jsonl", lines)
    log(f"retention: wrote {out / 'report.md'}, report.json and samples.jsonl")
    return report


def _cell(part: dict[str, Any]) -> str:
    lo, hi = part["ci95"]
    ci = "n/a" if lo is None or hi is None else f"{lo:.3f}, {hi:.3f}"
    return f"{part['score']:.3f} [{ci}]"


def report_markdown(report: dict[str, Any]) -> str:
    """The report as a Markdown table (one row per task and metric)."""
    lines = [
        f"# Retention: {report['checkpoint']}, adapter `{report['adapter']}`",
        "",
        f"Base model `{report['model']}` with every adapter disabled vs. the same base through "
        f"`{report['adapter']}`, scored by lm-eval {report['lm_eval']} on local task data. "
        "Drop = score lost by the adapter (base - adapter for higher-is-better metrics); "
        "brackets are 95 % CIs.",
        "",
        "| task | metric | n | base | adapter | drop | CI of drop | outputs changed |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for task, row in report["results"].items():
        n = row.get("n", "")
        for key, m in row["metrics"].items():
            lines.append(
                f"| {task} | {key} | {m.get('n', n)} | {_cell(m['base'])} | "
                f"{_cell(m['adapter'])} | {_cell(m['drop'])} | {m['drop']['method']} | "
                f"{row['outputs_changed']} |"
            )
    lines += [
        "",
        "CIs: Wilson for 0/1 per-sample scores, Student t otherwise; the drop's is a paired t "
        "over per-document differences; `stderr` rows use lm-eval's stderr (unpaired, wider).",
    ]
    if report["limit"] is not None:
        lines.append(f"Only the first {report['limit']} documents per task (--limit).")
    return "\n".join(lines) + "\n"


def _limit(text: str) -> int | float:
    value = float(text)
    return int(value) if value >= 1 and value.is_integer() else value


def _batch_size(text: str) -> int | str:
    return int(text) if text.isdigit() else text


#: The flags of :func:`evaluate_retention`'s keyword parameters, read from its signature and
#: ``Args:`` (``--num-fewshot`` from ``num_fewshot: int | None = None``). Parameters of more
#: than one type name the function that reads their flag.
_FLAGS = Flags(
    evaluate_retention,
    exclude=("run_dir", "tasks", "log"),
    parsers={"include_path": str, "checkpoint": str, "limit": _limit, "batch_size": _batch_size},
)


def configure_retention_parser(p: argparse.ArgumentParser) -> None:
    """Add the ``retention`` arguments to ``p``."""
    p.add_argument("run_dir", type=Path, help="a 'cosplay coevolve' run folder")
    p.add_argument(
        "--tasks",
        required=True,
        type=lambda s: [t.strip() for t in s.split(",") if t.strip()],
        help="comma-separated lm-eval tasks (e.g. mmlu_pro,minerva_math500 or your own)",
    )
    _FLAGS.add_to(p)
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads")


def retention_command(args: argparse.Namespace) -> int:
    """Run ``cosplay retention``; returns 2 with one line on stderr when it cannot run."""
    try:
        import torch  # optional `local` extra (torch), loaded on use
    except ImportError:
        print(
            "cosplay retention: needs the 'local' and 'retention' extras "
            "(pip install 'cosplay[local,retention]')",
            file=sys.stderr,
        )
        return 2

    torch.set_num_threads(args.threads)
    try:
        report = evaluate_retention(
            args.run_dir,
            args.tasks,
            **_FLAGS.values(args),
            log=lambda line: print(line, file=sys.stderr),
        )
    except RetentionError as exc:
        print(f"cosplay retention: {' '.join(str(exc).split())}", file=sys.stderr)  # one line
        return 2
    print(report_markdown(report), end="")
    return 0


#: ``(name, help, configure, run)`` of the subcommand this module adds to ``cosplay``.
SUBCOMMANDS = (("retention", HELP, configure_retention_parser, retention_command),)
