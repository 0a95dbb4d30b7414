"""Messages that name the right thing, and the smaller hostile inputs (issue 51, classes 7
and 8): a user's policy that raises or will not import, a pool that lists itself, a path
holding a newline, names a shell or Windows would misread, NaN weights, bad env actions,
an empty metrics.csv, sb3_vec_env's and load_policy's arguments."""
from __future__ import annotations

import sys

import numpy as np
import pytest
import torch

from rfdan.errors import RfdanError, file_name


def one_line(res, message: str) -> None:
    assert res.code == 2, (res.code, res.err)
    assert message in res.err and len(res.err.strip().splitlines()) == 1, res.err


def test_a_users_policy_that_raises_is_one_line_naming_their_file(run_cli, tmp_path,
                                                                  monkeypatch):
    (tmp_path / "mypolicy.py").write_text("def act(obs):\n    raise ValueError('boom')\n")
    (tmp_path / "broken.py").write_text("import nothing_here_at_all\n")
    (tmp_path / "typo.py").write_text("x = undefined_name\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for module in ("mypolicy", "broken", "typo"):
        sys.modules.pop(module, None)
    one_line(run_cli("eval", "--controller", "mypolicy:act", "--episodes", 2),
             "mypolicy:act raised ValueError: 'boom' (at mypolicy.py:2)")
    one_line(run_cli("eval", "--controller", "broken:act", "--episodes", 2), "cannot import")
    one_line(run_cli("eval", "--controller", "typo:act", "--episodes", 2),
             "importing typo raised NameError")


def test_a_pool_that_lists_itself_or_another_pool_is_named(run_cli, tmp_path):
    (tmp_path / "self.yaml").write_text("pool:\n- {spec: self.yaml, weight: 1}\n")
    one_line(run_cli("spec", "check", tmp_path / "self.yaml"), "is this pool file itself")
    (tmp_path / "outer.yaml").write_text("pool:\n- {spec: self.yaml, weight: 1}\n")
    one_line(run_cli("spec", "check", tmp_path / "outer.yaml"),
             "is a pool or an episode set, not a spec")


def test_a_newline_in_a_path_stays_one_line(run_cli, tmp_path):
    one_line(run_cli("eval", "--spec", str(tmp_path / "a\nb.yaml")), "a\\nb.yaml")


@pytest.mark.parametrize("name", ["-rf", "NUL.txt", "con", "COM1", "lpt9.yaml"])
def test_names_a_shell_or_windows_would_misread_are_refused(name):
    with pytest.raises(RfdanError):
        file_name(name, "name")
    assert file_name("A-predictive", "name") == "A-predictive"
    assert file_name("console", "name") == "console"  # only the device names themselves


def test_a_model_of_nan_weights_is_refused_where_it_is_loaded(run_cli, tmp_path):
    from rfdan.dan.checkpoint import load_network
    from rfdan.dan.zoo import zoo_path
    data = torch.load(zoo_path("A-predictive"), map_location="cpu", weights_only=True)
    first = next(k for k, v in data["state_dict"].items() if v.is_floating_point())
    data["state_dict"][first] = torch.full_like(data["state_dict"][first], float("nan"))
    torch.save(data, tmp_path / "model.pt")
    with pytest.raises(RfdanError, match="weights hold NaN or infinity"):
        load_network(tmp_path / "model.pt")
    one_line(run_cli("eval", "--controller", tmp_path / "model.pt", "--episodes", 2),
             "weights hold NaN or infinity")


def test_the_agent_report_action_is_checked_at_every_step():
    import gymnasium
    import rfdan.envs  # noqa: F401  (registers the env)
    env = gymnasium.make("rfdan/SpectrumMonitor-v0", report="agent",
                         report_action="dict").unwrapped
    env.reset(seed=0)
    bands = env.observation_space.shape[-1]
    with pytest.raises(RfdanError, match="a dict of look and report"):
        env.step(3)
    with pytest.raises(RfdanError, match="values of type float"):
        env.step({"look": 0, "report": np.full(bands, 0.7)})  # the first step's too
    with pytest.raises(RfdanError, match="report must be"):
        env.step({"look": 0, "report": np.zeros(bands + 1, np.int64)})
    env.step({"look": 0, "report": np.zeros(bands, np.int64)})
    # The flat action (the default): the look, then each band's report.
    env = gymnasium.make("rfdan/SpectrumMonitor-v0", report="agent").unwrapped
    env.reset(seed=0)
    with pytest.raises(RfdanError, match=f"an action is {bands + 1} whole numbers"):
        env.step({"look": 0, "report": np.zeros(bands, np.int64)})
    with pytest.raises(RfdanError, match=f"an action is {bands + 1} whole numbers"):
        env.step(np.zeros(bands, np.int64))
    with pytest.raises(RfdanError, match="looks must be whole numbers"):
        env.step(np.full(bands + 1, 0.5))
    with pytest.raises(RfdanError, match="report must be"):
        env.step(np.r_[0, np.full(bands, 2)])  # 2 is no binary report
    with pytest.raises(RfdanError, match="report_action: must be one of flat, dict"):
        gymnasium.make("rfdan/SpectrumMonitor-v0", report="agent", report_action="tuple")
    env.step(np.zeros(bands + 1, np.int64))


def test_plot_of_an_empty_metrics_csv_is_one_line(run_cli, tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "metrics.csv").write_text("iteration,episodes\n")
    one_line(run_cli("plot", run, "--out", tmp_path / "c.png"), "holds no validation yet")
    assert not (tmp_path / "c.png").exists()


@pytest.mark.parametrize("n_envs, message", [(10 ** 12, "would need"), (True, "whole number"),
                                             (0, "at least 1"), (2.5, "whole number")])
def test_sb3_vec_env_checks_n_envs(n_envs, message):
    from rfdan.envs import sb3_vec_env
    with pytest.raises(RfdanError, match=message):
        sb3_vec_env(n_envs=n_envs)


def test_load_policy_of_no_name_is_one_line():
    from rfdan.zoo import load_policy
    with pytest.raises(RfdanError, match="named by a string"):
        load_policy(None)
