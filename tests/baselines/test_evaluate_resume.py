"""``lagav evaluate`` killed mid-way (SIGKILL, Ctrl-C) resumes to the table of an uninterrupted run."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from lagav_env.baselines import evaluate as ev

# 2 policies x 3 episodes on circle N = 4: analytic takes ~150 steps, naive ~60
ARGS = ["--policy", "analytic", "--policy", "naive", "--set", "N=4", "--episodes", "3", "--seed", "2",
        "--quiet"]  # fmt: skip
TOTAL = 6
COMPARED = ("evaluation.md", "evaluation.csv", "episodes.csv")


def lines(path):
    return path.read_text().splitlines()


def outputs(out):
    return {name: (out / name).read_text() for name in COMPARED}


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The outputs of the uninterrupted run."""
    out = tmp_path_factory.mktemp("reference")
    assert ev.main([*ARGS, "--workers", "1", "--out", str(out)]) == 0
    assert len(lines(out / ev.JOURNAL)) == TOTAL
    return outputs(out)


def start(out, workers):
    """``lagav evaluate`` as a process of its own session (so that a kill reaches its workers too)."""
    argv = [sys.executable, "-m", "lagav_env.baselines.evaluate", *ARGS, "--workers", str(workers)]
    return subprocess.Popen([*argv, "--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)  # fmt: skip


def wait_for_records(proc, journal, count=2):
    """Until ``journal`` holds ``count`` finished episodes (or the process ends)."""
    deadline = time.monotonic() + 120
    while proc.poll() is None and time.monotonic() < deadline:
        if journal.exists() and journal.read_bytes().count(b"\n") >= count:
            return
        time.sleep(0.02)
    pytest.fail(f"{journal} did not reach {count} episodes (exit {proc.poll()})")


def resume(out, monkeypatch):
    """Resume in this process; the number of episodes it ran."""
    real, calls = ev.run_episode, []
    monkeypatch.setattr(ev, "run_episode", lambda task: calls.append(task) or real(task))
    assert ev.main([*ARGS, "--workers", "1", "--out", str(out), "--resume"]) == 0
    return len(calls)


def assert_journal_complete(journal):
    records = [json.loads(line) for line in lines(journal)]
    keys = {(r["policy"], r["seed"]) for r in records}
    assert keys == {(p, s) for p in ("analytic", "naive") for s in (2, 3, 4)} and len(records) == TOTAL


def test_a_killed_run_resumes_to_the_uninterrupted_table(tmp_path, reference, monkeypatch):
    out = tmp_path / "ev"
    proc = start(out, workers=1)
    wait_for_records(proc, out / ev.JOURNAL)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.communicate(timeout=60)
    assert proc.returncode == -signal.SIGKILL
    recorded = len(lines(out / ev.JOURNAL))
    assert 2 <= recorded < TOTAL  # killed mid-way
    assert not (out / "evaluation.md").exists()
    assert resume(out, monkeypatch) == TOTAL - recorded
    assert outputs(out) == reference
    assert_journal_complete(out / ev.JOURNAL)
    assert not [p.name for p in out.iterdir() if p.name.endswith(".tmp")]


def test_ctrl_c_says_what_it_kept_and_the_run_resumes_to_the_uninterrupted_table(
    tmp_path, reference, monkeypatch
):
    out = tmp_path / "ev"
    proc = start(out, workers=2)
    wait_for_records(proc, out / ev.JOURNAL)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    recorded = len(lines(out / ev.JOURNAL))
    assert 2 <= recorded < TOTAL
    kept = len(lines(out / "episodes.csv")) - 1
    assert kept in (recorded, recorded - 1)  # Ctrl-C may fall between the journal's line and the table
    message = " ".join(err.split())
    assert f"lagav evaluate: interrupted; {kept} of {TOTAL} episodes finished; wrote them to" in message
    assert message.endswith("add --resume to finish the run")
    assert "interrupted after" in (out / "evaluation.md").read_text()
    assert resume(out, monkeypatch) == TOTAL - recorded
    assert outputs(out) == reference
    assert_journal_complete(out / ev.JOURNAL)


SMALL = ["--policy", "naive", "--set", "N=3", "--max-cycles", "20", "--episodes", "3", "--workers", "1",
         "--quiet"]  # fmt: skip


def test_a_torn_last_line_is_dropped_and_its_episode_run_again(tmp_path, monkeypatch):
    out = tmp_path / "ev"
    assert ev.main([*SMALL, "--out", str(out)]) == 0
    whole = outputs(out)
    journal = out / ev.JOURNAL
    first, second, third = lines(journal)
    journal.write_text(f"{first}\n{third}\n{second[: len(second) // 2]}")  # a kill in mid-write
    assert resume_small(out, monkeypatch) == 1
    assert outputs(out) == whole
    assert sorted(lines(journal)) == sorted([first, second, third])


def resume_small(out, monkeypatch, *extra):
    real, calls = ev.run_episode, []
    monkeypatch.setattr(ev, "run_episode", lambda task: calls.append(task) or real(task))
    assert ev.main([*SMALL, "--out", str(out), "--resume", *extra]) == 0
    return len(calls)


def test_resume_reuses_recorded_episodes_of_a_larger_run(tmp_path, monkeypatch):
    out = tmp_path / "ev"
    assert ev.main([*SMALL, "--out", str(out)]) == 0
    assert resume_small(out, monkeypatch, "--episodes", "2") == 0  # the later --episodes wins
    assert len(lines(out / "episodes.csv")) == 3
    assert resume_small(out, monkeypatch, "--episodes", "4") == 1


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (["--set", "N=4"], "naive seed 0 run with --set N=3, but this run has --set N=4; resume with"),
        (["--max-cycles", "30"], "run with --max-cycles 20, but this run has --max-cycles 30"),
    ],
)
def test_resume_refuses_episodes_run_with_other_settings(tmp_path, capsys, change, message):
    out = tmp_path / "ev"
    assert ev.main([*SMALL, "--out", str(out)]) == 0
    before = outputs(out)
    capsys.readouterr()
    assert ev.main([*SMALL, "--out", str(out), "--resume", *change]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert err.startswith(f"lagav evaluate: error: --resume: {out / ev.JOURNAL} holds circle / none / naive")
    assert message in err
    assert outputs(out) == before


def test_resume_needs_a_journal_and_refuses_a_damaged_one(tmp_path, capsys):
    out = tmp_path / "ev"
    assert ev.main([*SMALL, "--out", str(out), "--resume"]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert f"--resume: {out} holds no evaluation to resume (episodes.jsonl is missing)" in err
    assert not out.exists()
    out.mkdir()
    (out / ev.JOURNAL).write_text('{"scenario": "circle"}\nnot json\n')
    assert ev.main([*SMALL, "--out", str(out), "--resume"]) == 2
    assert f"--resume: line 1 of {out / ev.JOURNAL} is not an episode record" in capsys.readouterr().err


def test_outputs_are_replaced_whole_or_not_at_all(tmp_path, monkeypatch):
    rows, episodes = ev.evaluate(["naive"], ["none"], ["circle"], 1, overrides={"N": 3}, max_cycles=5,
                                 progress=False)  # fmt: skip
    ev.write_outputs(rows, episodes, tmp_path, "# first")
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}

    def broken(rows, path):
        path.write_bytes(b"half a png")
        raise OSError("disk full")

    monkeypatch.setattr(ev, "plot", broken)
    with pytest.raises(OSError, match="disk full"):
        ev.write_outputs(rows, episodes, tmp_path, "# second")
    after = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert after.keys() == before.keys()  # no temporary file left behind
    assert after["evaluation.png"] == before["evaluation.png"]
    assert after["evaluation.md"].startswith(b"# second")  # written before the plot failed
