"""The scaling benchmark's quick mode and its overhead run work end to end and report every row.

The figures of a quick run mean little (a few episodes on a shared machine); the full run's are
in docs/scale.md. What a quick run does pin: every executor row is there, the LLM agent makes
exactly one call per decision with this script (so the ideal is C / L), each run
played exactly the episodes it should, and the fake server process counted its connections.
The overhead run (``--overhead``; docs/scale.md and docs/harness.md have its measured figures)
pins that it still runs against today's runner and that its steady rate is read from the
decisions of the measured run only.
"""

from __future__ import annotations

import http.client
import importlib.util
import json
import subprocess
import sys
from pathlib import Path
from urllib.parse import urlsplit

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "benchmarks" / "scaling.py"


def _module():
    spec = importlib.util.spec_from_file_location("scaling_benchmark", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_server_process_answers_the_script_and_counts_connections() -> None:
    scaling = _module()
    server = scaling.ServerProcess(0.0)
    try:
        url = urlsplit(server.url)
        body = json.dumps({"model": "fake-model", "messages": [{"role": "user", "content": "x"}]})
        replies = []
        for _ in range(2):  # two clients, three requests each over one kept-alive connection
            conn = http.client.HTTPConnection(url.hostname, url.port, timeout=30)
            for _ in range(3):
                conn.request("POST", f"{url.path}/chat/completions", body=body,
                             headers={"Content-Type": "application/json"})  # fmt: skip
                replies.append(json.loads(conn.getresponse().read()))
            conn.close()
        first, second = server.stats(), server.stats()
    finally:
        server.close()
    assert {r["choices"][0]["message"]["content"] for r in replies} == {scaling.SCRIPT}
    assert first["connections"] == second["connections"] == 2
    assert 0 < first["cpu_s"] <= second["cpu_s"]
    assert len(first["arrivals"]) == 6 and second["arrivals"] == []  # handed over once
    assert scaling.steady_rate(first["arrivals"]) > 0


def _run(tmp_path: Path, *args: str) -> tuple[dict, str]:
    out = tmp_path / "scaling.json"
    proc = subprocess.run(
        [sys.executable, str(SCRIPT), "--quick", "--out", str(out), *args],
        capture_output=True, text=True, cwd=ROOT, timeout=600, check=True,
    )  # fmt: skip
    return json.loads(out.read_text()), proc.stdout


def _check_common(results: dict, stdout: str, labels: list[str]) -> None:
    # quick: 2048 and candy, two seeds each, random + scripted: 8 records, 7 gaps between them
    assert [r["executor"] for r in results["episodes"]] == labels
    assert all(r["episodes"] == 7 and r["episodes_per_s"] > 0 for r in results["episodes"])
    assert results["diplomacy_suite"] == "smoke"
    # the smoke entry seats austria and france, two seeds: 4 episodes, 3 gaps between them
    assert all(r["episodes"] == 3 for r in results["diplomacy"])
    assert all(0 < r["seconds_per_episode"] for r in results["diplomacy"])
    assert all(0 < r["played_s"] for r in results["diplomacy"])
    llm_labels = [label for label in labels if label != "ray x1"]
    rows = results["llm"]
    assert [(r["executor"], r["concurrency"]) for r in rows] == [
        (label, c) for c in (1, 8) for label in llm_labels
    ]
    for row in rows:
        # two rounds of C episodes, 4 decisions each, one call per decision
        assert row["decisions"] == 8 * row["concurrency"]
        assert row["calls_per_decision"] == 1.0
        assert row["ideal"] == pytest.approx(row["concurrency"] / results["latency"])
        assert row["ratio"] == pytest.approx(row["decisions_per_s"] / row["ideal"])
        assert row["server_cpu_s"] > 0
        # kept-alive connections: one per episode slot (one run), and the preflight's
        assert row["concurrency"] <= row["connections"] <= 2 * row["concurrency"] + 4
    for heading in ("episodes/s, smoke suite", "Diplomacy (smoke suite's entry", "LLM agent"):
        assert heading in stdout


@pytest.mark.slow
def test_quick_mode_local(tmp_path: Path) -> None:
    results, stdout = _run(tmp_path, "--executors", "local")
    _check_common(results, stdout, ["local"])
    assert results["worker_starts"] == []
    assert "overhead_s" not in results["diplomacy"][0]  # nothing to compare the local run to


@pytest.mark.slow
def test_quick_mode_with_ray(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    results, stdout = _run(tmp_path)
    _check_common(results, stdout, ["local", "ray x1", "ray x2"])
    # every Ray run's worker start was timed apart: 2 (episodes), 1 (diplomacy), 2 (LLM)
    assert len(results["worker_starts"]) == 5
    assert all(s > 0 for s in results["worker_starts"])
    ray_row = results["diplomacy"][1]
    assert ray_row["executor"] == "ray x1"
    local_row = results["diplomacy"][0]
    assert ray_row["overhead_s"] == pytest.approx(
        ray_row["seconds_per_episode"] - local_row["seconds_per_episode"]
    )
    assert ray_row["overhead_share"] == pytest.approx(
        ray_row["overhead_s"] / local_row["seconds_per_episode"]
    )
    assert "vs_one_worker" in results["episodes"][2] and "Ray worker start per run" in stdout


def test_the_overhead_run_prints_a_row_per_concurrency() -> None:
    out = subprocess.run(
        [sys.executable, str(SCRIPT), "--overhead", "--concurrency", "1", "4", "--steps", "5",
         "--latency", "0.01"],
        cwd=ROOT, capture_output=True, text=True, timeout=300, check=True,
    ).stdout  # fmt: skip
    rows = [line.split() for line in out.splitlines() if line.split()[:1] in (["1"], ["4"])]
    assert [row[0] for row in rows] == ["1", "4"]
    for row in rows:
        ratio, steady = float(row[3].rstrip("%")), float(row[6].rstrip("%"))
        assert 0 < ratio <= 101 and 0 < steady <= 110  # the ideal is C / L; timers overshoot
