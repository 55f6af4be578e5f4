"""``lagav evaluate --backend ray``: the same table as the local run, number for number, and resumable.

The Ray runs start their own local Ray of 2 CPUs (``--workers 2``), as the command does by default;
they need ray (the ``ray`` extra) and are skipped without it.
"""

from __future__ import annotations

import sys

import pytest

from lagav_env.baselines import evaluate as ev

ARGS = ["--policy", "analytic", "--policy", "naive", "--shield", "none", "--shield", "tank", "--set", "N=4",
        "--max-cycles", "80", "--episodes", "2", "--seed", "3", "--quiet"]  # fmt: skip
COMPARED = ("evaluation.md", "evaluation.csv", "episodes.csv")


@pytest.fixture(scope="module")
def installed():
    return pytest.importorskip("ray")


@pytest.fixture
def ray(installed, monkeypatch):
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    assert not installed.is_initialized()
    yield installed
    assert not installed.is_initialized()  # the Ray it started is shut down


@pytest.fixture(scope="module")
def local(installed, tmp_path_factory):
    """The output folder of the local run (one process) and its outputs."""
    out = tmp_path_factory.mktemp("local")
    assert ev.main([*ARGS, "--workers", "1", "--out", str(out)]) == 0
    return out, outputs(out)


def outputs(out):
    return {name: (out / name).read_text() for name in COMPARED}


def test_the_ray_table_is_the_local_table(ray, local, tmp_path, capsys, monkeypatch):
    real, started = ray.init, []
    monkeypatch.setattr(ray, "init", lambda **options: started.append(options) or real(**options))
    out = tmp_path / "ray"
    assert ev.main([*ARGS, "--backend", "ray", "--workers", "2", "--out", str(out)]) == 0
    assert [(o["address"], o["num_cpus"]) for o in started] == [("local", 2)]  # a new local Ray of 2 CPUs
    assert outputs(out) == local[1]
    assert "| circle | tank | naive | 2 |" in capsys.readouterr().out
    assert len((out / ev.JOURNAL).read_text().splitlines()) == 8


def test_a_ray_run_resumes_from_its_journal(ray, local, tmp_path):
    out = tmp_path / "ray"
    out.mkdir()
    journal = out / ev.JOURNAL
    kept = (local[0] / ev.JOURNAL).read_text().splitlines()[::2]  # as if the run had died after these four
    journal.write_text("\n".join(kept) + "\n")
    assert ev.main([*ARGS, "--backend", "ray", "--workers", "2", "--out", str(out), "--resume"]) == 0
    assert outputs(out) == local[1]
    lines = journal.read_text().splitlines()
    assert lines[:4] == kept and len(set(lines)) == 8  # only the four missing episodes were added


def test_without_ray_the_backend_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray fails
    monkeypatch.setattr(ev, "run_all", lambda *a, **k: pytest.fail("episodes ran"))
    assert ev.main([*ARGS, "--backend", "ray", "--out", str(tmp_path / "o")]) == 2
    err = " ".join(capsys.readouterr().err.split())
    assert err == (
        "lagav evaluate: error: --backend ray needs ray, which is not installed: "
        'pip install "lagav_env[ray]" (source checkout: pip install -e ".[ray]")'
    )
    assert not (tmp_path / "o").exists()


def test_a_ray_address_needs_the_ray_backend(tmp_path, capsys):
    assert ev.main([*ARGS, "--ray-address", "auto", "--out", str(tmp_path / "o")]) == 2
    assert "lagav evaluate: error: --ray-address needs --backend ray" in capsys.readouterr().err
    with pytest.raises(ValueError, match=r"unknown backend 'dask'; known: \['local', 'ray'\]"):
        ev.evaluate(["naive"], ["none"], ["circle"], 1, backend="dask")
