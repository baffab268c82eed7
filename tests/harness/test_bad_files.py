"""Resume and report survive any bad file in a run folder.

A record that is not UTF-8, truncated, missing a field or not an object, and a trajectory that
is missing, corrupt or another episode's: each is reported in one line naming the file, moved
into ``bad/``, and its episode is rerun, so the folder ends exactly as an uninterrupted run's.
The report lists bad records and never raises.
"""

import shutil
import subprocess
import sys

import pytest

from cosplay_agents.core.atomic import FILE_MODE
from cosplay_agents.core.trajectory import read_mcap
from cosplay_agents.harness.report.build import build_report
from cosplay_agents.harness.run.records import (
    BadRecord,
    iter_records,
    read_record,
    record_path,
    trajectory_path,
)
from cosplay_agents.harness.run.runner import run_suite
from cosplay_agents.harness.suite.load import parse_suite

SUITE = parse_suite(
    {
        "name": "bad",
        "agents": ["random"],
        "concurrency": 2,
        "games": {"2048": {"episodes": 7, "max_steps": 6}},
    }
)
IDS = [spec.episode_id for spec in SUITE.episodes()]


def _records(run_dir):
    return {
        r["episode_id"]: {k: v for k, v in r.items() if k != "wall_seconds"}
        for r in iter_records(run_dir)
    }


@pytest.fixture(scope="module")
def clean_run(tmp_path_factory):
    run_dir = tmp_path_factory.mktemp("clean")
    run_suite(SUITE, run_dir)
    return run_dir


def _corrupt(run_dir):
    """Damage six episodes' files, one way each; returns the damaged paths."""
    rec = [record_path(run_dir, i) for i in IDS]
    mcap = [trajectory_path(run_dir, i) for i in IDS]
    rec[0].write_bytes(rec[0].read_bytes()[:40] + b"\xff\xfe" + rec[0].read_bytes()[42:])
    rec[1].write_bytes(rec[1].read_bytes()[: len(rec[1].read_bytes()) // 2])
    rec[2].write_text(rec[2].read_text().replace('"return"', '"retrun"'))
    rec[3].write_text("[1, 2, 3]\n")
    mcap[4].unlink()
    mcap[5].write_bytes(b"\x89MCAP0\r\n" + b"garbage" * 40)
    shutil.copy(mcap[0], mcap[6])  # readable, but another episode's steps
    return [rec[0], rec[1], rec[2], rec[3], mcap[4], mcap[5], mcap[6]]


def test_read_record_names_what_is_wrong(clean_run, tmp_path):
    shutil.copytree(clean_run, tmp_path / "r")
    run_dir = tmp_path / "r"
    _corrupt(run_dir)
    reasons = []
    for i in IDS[:4]:
        with pytest.raises(BadRecord) as info:
            read_record(record_path(run_dir, i))
        assert str(info.value).startswith(f"bad record {record_path(run_dir, i)}: ")
        reasons.append(info.value.reason)
    assert reasons[0] == "not UTF-8 (byte 0xff at offset 40)"
    assert reasons[1].startswith("truncated (line ")
    assert reasons[2] == "missing field 'return'"
    assert reasons[3] == "not a JSON object (a list)"
    assert read_record(run_dir / "records" / "nothing.json") is None


def test_resume_moves_bad_files_aside_and_reruns_exactly_those(clean_run, tmp_path):
    shutil.copytree(clean_run, tmp_path / "r")
    run_dir = tmp_path / "r"
    damaged = _corrupt(run_dir)
    messages = []
    summary = run_suite(SUITE, run_dir, notify=messages.append)
    assert summary.ran == 7 and summary.resumed == 0 and summary.failed == 0
    lines = [m for m in messages if m.startswith("bad ")]
    assert len(lines) == 7
    for path, line in zip(damaged, lines, strict=True):
        assert str(path) in line and line.endswith("rerunning the episode")
    moved = sorted(p.name for p in (run_dir / "records" / "bad").iterdir())
    assert moved == sorted(f"{i}.json.bad" for i in IDS[:4])
    moved = sorted(p.name for p in (run_dir / "trajectories" / "bad").iterdir())
    assert moved == sorted(f"{i}.mcap.bad" for i in IDS[5:7])  # the deleted one is just rerun
    assert _records(run_dir) == _records(clean_run)
    for i in IDS:
        assert read_mcap(trajectory_path(run_dir, i)) == read_mcap(trajectory_path(clean_run, i))
    messages.clear()
    again = run_suite(SUITE, run_dir, notify=messages.append)
    assert again.ran == 0 and again.resumed == 7
    assert not [m for m in messages if m.startswith("bad ")]


def test_report_lists_bad_records_and_goes_on(clean_run, tmp_path):
    shutil.copytree(clean_run, tmp_path / "r")
    run_dir = tmp_path / "r"
    _corrupt(run_dir)
    (run_dir / "skipped.json").write_bytes(b"\xff")
    report = build_report(run_dir, plots=False, formats=("md",))
    assert len(report.bad_records) == 5  # four records, and skipped.json
    assert report.tables["summary"].rows[0][1]["episodes"] == 3.0
    text = report.markdown()
    for i in IDS[:4]:
        assert str(record_path(run_dir, i)) in text
    result = subprocess.run(
        [sys.executable, "-m", "cosplay_agents.cli", "report", str(run_dir), "--no-plots"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 0, result.stderr
    assert "Traceback" not in result.stderr
    bad_lines = [line for line in result.stderr.splitlines() if "bad record" in line]
    assert len(bad_lines) == 4


def test_records_and_trajectories_have_the_mode_of_any_output(clean_run):
    record = record_path(clean_run, IDS[0]).stat().st_mode & 0o777
    mcap = trajectory_path(clean_run, IDS[0]).stat().st_mode & 0o777
    assert record == mcap == FILE_MODE


def test_record_with_a_number_too_long_to_read_is_bad(clean_run, tmp_path):
    path = tmp_path / "records" / f"{IDS[0]}.json"
    path.parent.mkdir()
    text = record_path(clean_run, IDS[0]).read_text()
    path.write_text(text.replace('"seed": 0', '"seed": ' + "9" * 5000))
    with pytest.raises(BadRecord) as info:
        read_record(path)
    assert info.value.reason.startswith("unreadable number (Exceeds the limit (4300 digits)")
