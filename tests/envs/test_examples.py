"""The examples of docs/gym.md end to end, at tiny budgets (the docs give the real ones):
examples/sb3_recurrent_ppo.py, examples/sb3_ppo_report.py, examples/cleanrl_dqn.py and
examples/record_video.py (examples/sb3_dqn.py: test_envs.py)."""
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = Path(__file__).parents[2] / "examples"


def run(script, *args):
    out = subprocess.run([sys.executable, str(EXAMPLES / script), *map(str, args)],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    return out.stdout


def test_the_recurrent_ppo_example_runs_and_its_model_scores_in_rfdan_eval(tmp_path, run_cli):
    pytest.importorskip("sb3_contrib")
    out = run("sb3_recurrent_ppo.py", "--timesteps", "2048", "--episodes", "4",
              "--eval-every", "1024", "--out", tmp_path / "m.zip", "--compare", "scan")
    assert "1,024 steps" in out and "saved" in out
    assert [line.split()[0] for line in out.splitlines() if "(late block" in line] == [
        "RecurrentPPO", "scan"]
    result = run_cli("eval", "--controller", tmp_path / "m.zip", "--spec", "A", "--episodes", "4")
    assert result.code == 0, result.err


def test_the_ppo_report_example_trains_on_the_flat_action_and_scores_its_report(tmp_path,
                                                                               run_cli):
    pytest.importorskip("stable_baselines3")
    out = run("sb3_ppo_report.py", "--timesteps", "2048", "--episodes", "4",
              "--out", tmp_path / "m.zip")
    assert "trained PPO (look and report) for 2,048 steps" in out
    assert [line.split()[0] for line in out.splitlines() if "(late block" in line] == [
        "sb3", "scan", "random"]
    result = run_cli("eval", "--controller", tmp_path / "m.zip", "--spec", "A", "--episodes", "4")
    assert result.code == 0, result.err


def test_the_cleanrl_style_dqn_runs_on_the_vector_env():
    pytest.importorskip("gymnasium")
    out = run("cleanrl_dqn.py", "--total-timesteps", "4000", "--learning-starts", "800",
              "--eval-episodes", "4")
    assert "trained for 4,000 steps" in out
    assert [line.split()[0] for line in out.splitlines() if "cumulative IoU" in line] == [
        "cleanrl", "stalest"]


def test_the_video_example_records_a_zoo_agent(tmp_path):
    """examples/record_video.py: a zoo agent's episode as an mp4 (the video extra)."""
    pytest.importorskip("moviepy")
    import subprocess
    import sys
    from pathlib import Path
    script = Path(__file__).parents[2] / "examples" / "record_video.py"
    out = subprocess.run([sys.executable, str(script), "--report", "--out", str(tmp_path / "v")],
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "A-predictive on A, seed 0: episode reward" in out.stdout
    video, = (tmp_path / "v").glob("A-predictive-A-episode-0.mp4")
    assert video.stat().st_size > 1000


def test_the_rl_zoo3_hyperparameters_are_dqns_and_the_examples():
    """examples/rl_zoo3_dqn.yml: DQN's own arguments (rl-zoo3 passes them on), with
    examples/sb3_dqn.py's values; rl-zoo3 itself is not installed here."""
    import inspect
    import re

    import yaml
    dqn = pytest.importorskip("stable_baselines3").DQN
    settings = yaml.safe_load((EXAMPLES / "rl_zoo3_dqn.yml").read_text())
    (env_id, hyper), = settings.items()
    assert env_id == "rfdan/SpectrumMonitor-v0"
    zoo_only = {"n_envs", "n_timesteps", "policy"}  # rl-zoo3's own keys
    assert set(hyper) - zoo_only <= set(inspect.signature(dqn.__init__).parameters)
    script = (EXAMPLES / "sb3_dqn.py").read_text()
    for key, value in hyper.items():
        if key in zoo_only or key == "policy_kwargs":
            continue
        written = re.search(rf"\b{key}=([^,)\s]+)", script).group(1).replace("_", "")
        assert float(written) == float(value), key
