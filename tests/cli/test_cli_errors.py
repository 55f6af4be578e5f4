"""Every error a user can cause on the command line: one line on stderr, exit 2, before any work.

Most run in-process through ``lagav_env.cli.main`` with the work itself patched to fail, so that a
check that came too late fails the test; two go through the real entry point in a subprocess.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
import sys
import time

import pytest

import lagav_env
from lagav_env import cli
from lagav_env.baselines import evaluate as ev

TINY_TOML = """
[env]
scenario = "circle"
overrides = { N = 3, max_cycles = 40 }
[ppo]
n_steps = 32
batch_size = 48
[run]
total_timesteps = 96
"""


def lagav(capsys, *argv: str) -> tuple[int, str, str]:
    """``lagav argv`` in-process: (exit code, stdout, stderr); argparse's exits included."""
    try:
        code = cli.main(list(argv))
    except SystemExit as exit_:
        code = exit_.code
    out, err = capsys.readouterr()
    return code, out, err


def needs_train() -> None:
    """Skip unless the train extra is installed (lagav train, model:PATH)."""
    pytest.importorskip("stable_baselines3")


def one_line(err: str) -> str:
    assert "Traceback" not in err, err
    assert err.endswith("\n") and err.count("\n") == 1, err
    return err


@pytest.fixture
def no_work(monkeypatch):
    """Make every long piece of work fail the test if it starts."""

    def work(*args, **kwargs):
        raise AssertionError("the work started before the check")

    import lagav_env.reproduce

    monkeypatch.setattr(lagav_env.reproduce, "reproduce", work)
    monkeypatch.setattr(ev, "evaluate", work)
    monkeypatch.setattr(lagav_env, "parallel_env", work)
    try:
        import lagav_env.training.train as train
    except ImportError:
        return
    monkeypatch.setattr(train, "train", work)


# -- output paths ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "out", "message"),
    [
        ("evaluate", "file", "is a file; an output folder is needed"),
        ("evaluate", "file/run", "file is a file, not a folder"),
        ("reproduce", "file", "is a file; an output folder is needed"),
        ("reproduce", "file/sub/run", "file is a file, not a folder"),
        ("train", "file", "is a file; an output folder is needed"),
        ("train", "file/run", "file is a file, not a folder"),
        ("video", "folder.gif", "is a folder; an output file is needed"),
        ("video", "file/x.gif", "file is a file, not a folder"),
    ],
)
def test_a_bad_out_is_refused_before_the_work(command, out, message, tmp_path, capsys, no_work):
    (tmp_path / "file").write_text("not a folder")
    (tmp_path / "folder.gif").mkdir()
    argv = [command]
    if command == "train":
        needs_train()
        (tmp_path / "c.toml").write_text(TINY_TOML)
        argv.append(str(tmp_path / "c.toml"))
    code, stdout, err = lagav(capsys, *argv, "--out", str(tmp_path / out))
    assert code == 2 and stdout == ""
    assert one_line(err).startswith(f"lagav {command}: error: --out {tmp_path / out}") and message in err
    assert (tmp_path / "file").read_text() == "not a folder"


def test_video_out_needs_a_gif_or_mp4_suffix(tmp_path, capsys, no_work):
    code, _, err = lagav(capsys, "video", "--out", str(tmp_path / "x.png"))
    assert code == 2 and "the suffix must be .gif or .mp4" in one_line(err)


def test_train_refuses_an_existing_run_without_resume(tmp_path, capsys, monkeypatch):
    needs_train()
    import lagav_env.training.train as train

    def build(*args, **kwargs):
        raise AssertionError("the environments were built before the check")

    monkeypatch.setattr(train, "make_vec_env", build)
    (tmp_path / "c.toml").write_text(TINY_TOML)
    run = tmp_path / "run"
    run.mkdir()
    (run / "config.json").write_text("{}")
    code, _, err = lagav(capsys, "train", str(tmp_path / "c.toml"), "--out", str(run))
    assert code == 2 and "already holds a run; pass --resume" in one_line(err)


# -- missing optional extras ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("module", "argv", "extra", "also"),
    [
        ("matplotlib", ["reproduce"], "render", "--no-figures"),
        ("matplotlib", ["evaluate", "--policy", "naive"], "render", "evaluation.png"),
        ("imageio", ["video"], "render", "lagav video"),
        ("pyrvo", ["evaluate"], "baselines", "--policy"),  # the default policies include orca
        ("pyrvo", ["video", "--policy", "orca"], "baselines", "policy 'orca'"),
        ("stable_baselines3", ["train", "c.toml"], "train", "lagav train"),
        ("torch", ["evaluate", "--policy", "model:runs/x"], "train", "policy 'model:runs/x'"),
    ],
)
def test_a_missing_extra_is_named_with_its_install_line(
    module, argv, extra, also, tmp_path, capsys, monkeypatch, no_work
):
    monkeypatch.setitem(sys.modules, module, None)  # import module fails as if not installed
    code, _, err = lagav(capsys, *argv, *([] if argv[0] == "video" else ["--out", str(tmp_path / "o")]))
    assert code == 2
    assert f" {module}, which is not installed" in one_line(err) and also in err
    assert f'pip install "lagav_env[{extra}]"' in err and f'pip install -e ".[{extra}]"' in err
    assert not (tmp_path / "o").exists()


# -- bad values ----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["certify", "--alpha", "nan"], "alpha must be a finite number > 0, 'table', 'certified' or"),
        (["certify", "--alpha", "inf"], "alpha must be a finite number > 0"),
        (["reproduce", "--duration", "-1"], "--duration: must be a finite number > 0, got '-1'"),
        (["reproduce", "--dt", "nan"], "--dt: must be a finite number > 0"),
        (["evaluate", "--episodes", "-3"], "--episodes: must be an integer >= 1, got '-3'"),
        (["evaluate", "--scenario", "maze"], "unknown scenario 'maze'; known: ['circle'"),
        (["evaluate", "--policy", "ppo"], "unknown policy 'ppo'"),
        (["evaluate", "--policy", "model:nowhere/run"], "no trained model at nowhere/run"),
        (["video", "--scenario", "maze"], "--scenario: invalid choice: 'maze'"),
        (["video", "--fps", "0"], "--fps: must be an integer >= 1, got '0'"),
        (["video", "--every", "-2"], "--every: must be an integer >= 1"),
        (["certify", "--layout", "no/such.json"], "--layout no/such.json: No such file or directory"),
        (["reproduce", "--frobnicate"], "unrecognized arguments: --frobnicate"),
    ],
)
def test_bad_values_are_one_line(argv, message, tmp_path, capsys, monkeypatch):
    if "model:" in argv[-1]:
        needs_train()
    monkeypatch.setattr(ev, "run_all", lambda *a, **k: pytest.fail("episodes ran"))
    out = [] if argv[0] == "certify" else ["--out", str(tmp_path / "o")]
    code, stdout, err = lagav(capsys, *argv, *out)
    assert code == 2 and message in one_line(err) and stdout == ""
    assert not (tmp_path / "o").exists()


def test_an_unknown_set_key_is_one_line(tmp_path, capsys):
    code, _, err = lagav(capsys, "video", "--set", "colour=red", "--out", str(tmp_path / "v.gif"))
    assert code == 2 and "unknown option(s) ['colour']" in one_line(err)
    assert not (tmp_path / "v.gif").exists()


def test_a_bad_train_config_is_one_line(tmp_path, capsys):
    needs_train()
    (tmp_path / "bad.toml").write_text("[ppo\nx = ")
    code, _, err = lagav(capsys, "train", str(tmp_path / "bad.toml"), "--out", str(tmp_path / "run"))
    assert code == 2 and "is not valid TOML" in one_line(err)
    code, _, err = lagav(capsys, "train", str(tmp_path / "no.toml"), "--out", str(tmp_path / "run"))
    assert code == 2 and "cannot read the configuration" in one_line(err)


def test_the_python_api_messages_say_what_is_allowed():
    with pytest.raises(ValueError, match=r"alpha must be a finite number > 0, got nan"):
        lagav_env.AgentParams(lagav_env.DoubleIntegrator(mass=1.0), mu=1.0, kappa=2.0, alpha=float("nan"))


# -- certify, --version, help ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("variant", "code", "verdict"),
    [
        ("paper", 1, "verdict: NOT covered by Prop. 4.3"),
        ("certified", 0, "verdict: collision-free by Prop. 4.3"),
    ],
)
def test_certify_exits_1_unless_the_start_is_covered(variant, code, verdict, capsys):
    got, out, err = lagav(capsys, "certify", "--variant", variant)
    assert got == code and err == "" and verdict in out
    got, out, _ = lagav(capsys, "certify", "--variant", variant, "--json")
    assert got == code and json.loads(out)["collision_free"] == (code == 0)


def test_version(capsys):
    code, out, _ = lagav(capsys, "--version")
    assert code == 0 and out == f"lagav_env {lagav_env.__version__}\n"


def test_no_help_shows_rest_markup(capsys):
    commands = ["reproduce", "video", "evaluate", "certify"]
    try:
        import lagav_env.training.train  # noqa: F401  (lagav train -h needs the train extra)
    except ImportError:
        pass
    else:
        commands.append("train")
    helps = {}
    for command in ["", *commands]:
        code, helps[command], _ = lagav(capsys, *([command] if command else []), "-h")
        assert code == 0, command
    with pytest.raises(SystemExit):
        ev.main(["-h"])  # python -m lagav_env.baselines.evaluate
    helps["python -m evaluate"] = capsys.readouterr().out
    for name, text in helps.items():
        assert text.startswith("usage:"), name
        assert "``" not in text and not re.search(r":(func|mod|class|data):`", text), name
    video = " ".join(helps["video"].split())
    assert "circle, crossing, custom" in video and "naive" in video and "model:PATH" in video
    assert "exit status: 0 if the certificate covers the start" in " ".join(helps["certify"].split())
    assert "--version" in helps[""]
    assert "| max requested u/mu |" in ev.markdown_table([])


# -- Ctrl-C ----------------------------------------------------------------------------------------


def test_an_interrupted_evaluation_writes_the_finished_episodes(tmp_path, capsys, monkeypatch):
    real, calls = ev.run_episode, []

    def run_episode(task):
        calls.append(task)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return real(task)

    monkeypatch.setattr(ev, "run_episode", run_episode)
    out = tmp_path / "ev"
    argv = ["evaluate", "--policy", "naive", "--set", "N=3", "--max-cycles", "5", "--episodes", "4"]
    code, _, err = lagav(capsys, *argv, "--workers", "1", "--quiet", "--out", str(out))
    assert code == 130
    assert "interrupted; 2 of 4 episodes finished; wrote them to" in one_line(err)
    assert "interrupted after 2 of 4 episodes" in (out / "evaluation.md").read_text()
    assert len((out / "episodes.csv").read_text().splitlines()) == 3


def test_an_interrupted_reproduce_says_nothing_was_written(tmp_path, capsys, monkeypatch):
    import lagav_env.reproduce

    def reproduce(out, *args, **kwargs):
        out.mkdir(parents=True)
        raise KeyboardInterrupt

    monkeypatch.setattr(lagav_env.reproduce, "reproduce", reproduce)
    code, _, err = lagav(capsys, "reproduce", "--no-figures", "--out", str(tmp_path / "rep"))
    assert code == 130 and "lagav reproduce: interrupted; nothing was written" in one_line(err)
    assert not (tmp_path / "rep").exists()  # the empty folder it made is gone


def test_an_interrupted_training_names_its_checkpoint_and_the_resume_line(tmp_path, capsys, monkeypatch):
    needs_train()
    import lagav_env.training.train as train

    run = tmp_path / "run"

    def interrupted(config, out, **kwargs):
        (out / "checkpoints" / "step_000000000096").mkdir(parents=True)
        (out / "checkpoints" / "step_000000000096" / "state.json").write_text('{"timesteps": 96}')
        (out / "checkpoints" / "latest").write_text("step_000000000096")
        (out / "config.json").write_text("{}")
        raise KeyboardInterrupt

    monkeypatch.setattr(train, "train", interrupted)
    (tmp_path / "c.toml").write_text(TINY_TOML)
    code, _, err = lagav(capsys, "train", str(tmp_path / "c.toml"), "--out", str(run))
    assert code == 130 and "(96 timesteps); continue with: lagav train --out" in one_line(err)
    assert err.rstrip().endswith(f"{run} --resume")


# -- the real entry point ---------------------------------------------------------------------------


def test_the_real_entry_point_prints_no_traceback(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("")
    done = subprocess.run(
        [sys.executable, "-m", "lagav_env.cli", "evaluate", "--out", str(blocker)],
        capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert done.returncode == 2 and one_line(done.stderr).startswith("lagav evaluate: error: --out")
    done = subprocess.run([sys.executable, "-m", "lagav_env.cli", "certify"], capture_output=True, text=True,
                          timeout=120)  # fmt: skip
    assert done.returncode == 1 and done.stderr == ""


def test_ctrl_c_stops_the_real_entry_point_in_one_line(tmp_path):
    out = tmp_path / "rep"
    proc = subprocess.Popen(
        [sys.executable, "-m", "lagav_env.cli", "reproduce", "--quiet", "--no-figures", "--out", str(out)],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 120
    while not out.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)  # the folder appears just before the simulation starts
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    assert one_line(err) == "lagav reproduce: interrupted; nothing was written\n"
    assert not out.exists()
