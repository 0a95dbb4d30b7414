"""The grid runner (rfdan/grid/): read-back, completion order, faults, both backends."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import grid_cells
import pytest

from rfdan.errors import Interrupted, RfdanError
from rfdan.grid.cells import Cell, code_version, result_path, set_threads
from rfdan.grid import Grid


def squares(n: int, pause: float = 0.0) -> list[Cell]:
    return [Cell(f"square-{x}", grid_cells.square, {"x": x, "pause": pause}) for x in range(n)]


def test_cells_run_once_and_are_read_back(tmp_path):
    lines: list[str] = []
    grid = Grid(jobs=1, log=lines.append)
    results = grid.run(tmp_path, squares(3))
    assert {n: r["square"] for n, r in results.items()} == {"square-0": 0, "square-1": 1,
                                                             "square-2": 4}
    assert json.loads(result_path(tmp_path, "square-2").read_text())["square"] == 4
    assert results["square-0"]["pid"] == os.getpid()  # jobs == 1: in this process
    assert any("3/3 done" in line for line in lines)
    (tmp_path / "made" / "1.txt").unlink()
    lines.clear()
    again = grid.run(tmp_path, squares(4))  # three read back, one new
    assert again["square-1"] == results["square-1"] and again["square-3"]["square"] == 9
    assert not (tmp_path / "made" / "1.txt").exists()  # not rerun
    assert [line for line in lines if "started" in line] == [
        line for line in lines if "started square-3" in line]


def test_a_report_says_how_many_cells_it_ran_and_read_back(tmp_path):
    """The wall time a table prints covers the cells that invocation ran; it says so."""
    from rfdan.experiments.report import InvocationClock, invocation_text
    first = Grid(jobs=1, log=lambda line: None)
    clock = InvocationClock(first)
    first.run(tmp_path, squares(2))
    first.run(tmp_path, squares(2))  # its own cells, read back: not "an earlier invocation"
    assert clock.text().endswith("and ran 2 cells.")
    later = Grid(jobs=1, log=lambda line: None)  # a second invocation on the same folder
    clock = InvocationClock(later)
    later.run(tmp_path, squares(3))
    assert (len(later.ran), len(later.read_back)) == (1, 2)
    assert clock.text().endswith("and ran 1 cell; 2 cells finished by an earlier invocation "
                                 "were read back (their time is not in that figure).")
    assert invocation_text(317.4, 0, 1) == ("This invocation took 317 s and ran 0 cells; 1 cell "
                                            "finished by an earlier invocation was read back "
                                            "(their time is not in that figure).")


def test_grid_options_are_checked():
    with pytest.raises(RfdanError, match="--backend: unknown backend 'slurm'"):
        Grid(backend="slurm")
    with pytest.raises(RfdanError, match="--jobs: must be at least 1"):
        Grid(jobs=0)
    with pytest.raises(RfdanError, match="--address: only with --backend dask"):
        Grid(address="tcp://127.0.0.1:8786")
    with pytest.raises(ValueError, match="cell names repeat"):
        Grid(jobs=1).run("/tmp", [squares(1)[0], squares(1)[0]])
    for bad in (0, -5, float("nan"), float("inf")):
        with pytest.raises(RfdanError, match="--wait-for-workers: must be a positive number"):
            Grid(backend="dask", wait_for_workers=bad)


def test_jobs_default_to_the_cores_this_process_may_use():
    import os
    mine = os.sched_getaffinity(0)                   # Linux, as here and in CI
    try:
        os.sched_setaffinity(0, {min(mine)})         # as a SLURM job of one core sees it
        assert Grid().jobs == 1
    finally:
        os.sched_setaffinity(0, mine)
    assert Grid().jobs == len(mine)


@pytest.mark.slow
def test_local_pool_gathers_as_cells_complete(tmp_path):
    lines: list[str] = []
    cells = [Cell("slow", grid_cells.square, {"x": 5, "pause": 3.0}), *squares(3)]
    results = Grid(jobs=2, log=lines.append).run(tmp_path, cells)
    assert results["slow"]["square"] == 25 and len(results) == 4
    assert results["slow"]["pid"] != os.getpid()
    finished = [line.split("finished ")[1].split()[0] for line in lines if "finished" in line]
    assert finished[-1] == "slow" and len(finished) == 4  # submitted first, done last
    assert all("running" in line and "waiting" in line for line in lines[1:])


def test_local_workers_compile_numba_when_the_main_module_imported_it(tmp_path):
    # A fresh checkout compiles every kernel in the workers; numba then re-reads NUMBA_*
    # and refuses a thread count changed after its threads started. The worker's main
    # module (the `rfdan` script) has imported numba before the pool's initializer runs.
    script = tmp_path / "main.py"
    script.write_text(
        "import numba, sys\n"
        "from rfdan.grid.cells import Cell\n"
        "from rfdan.grid import Grid\n"
        "import grid_cells\n"
        "if __name__ == '__main__':\n"
        "    result = Grid(jobs=2).run(sys.argv[1], [Cell('c', grid_cells.compiles, {})])\n"
        "    print(result['c']['twice'])\n")
    env = {**os.environ, "NUMBA_NUM_THREADS": "2",
           "PYTHONPATH": os.pathsep.join([os.path.dirname(grid_cells.__file__),
                                         os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, str(script), str(tmp_path / "grid")], env=env,
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split()[-1] == "42"


def test_a_cells_threads_reach_a_torch_imported_after_they_were_set():
    """set_threads does not import torch (seconds in every fresh worker): a torch the cell
    imports later takes the count from OMP_NUM_THREADS. One thread: not the default of a
    machine of two cores or more (as CI's; torch caps the variable at the cores)."""
    code = ("import sys\nfrom rfdan.grid.cells import set_threads\nset_threads(1)\n"
            "assert 'torch' not in sys.modules\nimport torch\nprint(torch.get_num_threads())")
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    done = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0 and done.stdout.split() == ["1"], (done.stdout, done.stderr[-2000:])


def test_a_cells_threads_reach_a_torch_imported_before_they_were_set():
    # Numba's first set_num_threads starts its OpenMP pool, and in a pytest process that
    # put torch's count back to the cores (torch set first: 2 here, not 1). set_threads
    # sets numba first. Once numba's pool runs (an earlier test in this worker may have
    # started it) the order no longer matters, and this passes either way.
    import torch
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        set_threads(1)
        assert torch.get_num_threads() == 1
    finally:
        torch.set_num_threads(before)


@pytest.mark.slow
def test_local_pool_survives_a_killed_worker_and_resumes_its_cell(tmp_path):
    lines: list[str] = []
    requeued = tmp_path / "stopped-requeued"

    def log(line: str) -> None:
        lines.append(line)
        if "stopped again" in line:
            requeued.touch()

    # "killed" dies only once the grid has taken back "stopped" (else the pool could break
    # first and lose its result, and "stopped" would run again as lost, not interrupted).
    cells = [Cell("killed", grid_cells.killed_once,
                  {"name": "killed", "kill_at": 5, "wait_for": str(requeued)}),
             Cell("stopped", grid_cells.interrupted_once, {"name": "stopped"}), *squares(3, 0.2)]
    with Grid(jobs=2, log=log) as grid:
        results = grid.run(tmp_path / "first", cells)
        assert set(results) == {"killed", "stopped", "square-0", "square-1", "square-2"}
        assert results["stopped"]["resumed_from"] == "half"
        assert any("stopped again: interrupted after 1 of 2 steps" in line for line in lines)
        assert results["killed"]["runs"] == 2 and results["killed"]["resumed_at"] == 5
        assert any("killed again: a worker died" in line for line in lines)
        # The open grid keeps its (rebuilt) pool between runs: at most its two workers
        # over both runs (a pool made again would add new ones; on a loaded machine one
        # worker may take every cell of a run while the other still starts).
        pids = {r["pid"] for run in ("second", "third")
                for r in grid.run(tmp_path / run, squares(4, 0.2)).values()}
        assert 1 <= len(pids) <= 2 and os.getpid() not in pids


def test_a_cell_lost_beside_the_one_that_killed_the_pool_is_not_charged(tmp_path):
    # Both start together; the pool breaks under both. Only a death alone is charged, so
    # with no retries the innocent cell still finishes and only the killer fails.
    cells = [Cell("doomed", grid_cells.always_killed), *squares(1, 0.5)]
    with pytest.raises(RfdanError, match=r"1 of 2 cells failed \(doomed: its worker died 1 times\)"):
        Grid(jobs=2, retries=0, log=lambda line: None).run(tmp_path, cells)
    assert result_path(tmp_path, "square-0").is_file()


@pytest.mark.slow
def test_a_cell_killed_every_time_is_given_up_and_the_rest_finish(tmp_path):
    cells = [Cell("doomed", grid_cells.always_killed), *squares(2)]
    with pytest.raises(RfdanError, match="1 of 3 cells failed .doomed: its worker died 2 times"):
        Grid(jobs=2, retries=1, log=lambda line: None).run(tmp_path, cells)
    assert result_path(tmp_path, "square-1").is_file()


@pytest.mark.slow
def test_a_cell_that_raises_fails_alone(tmp_path):
    cells = [Cell("broken", grid_cells.fails), *squares(2)]
    with pytest.raises(RfdanError, match="broken: ValueError: this cell is broken"):
        Grid(jobs=2, log=lambda line: None).run(tmp_path, cells)
    assert result_path(tmp_path, "square-0").is_file() and result_path(tmp_path, "square-1").is_file()
    assert not result_path(tmp_path, "broken").exists()


def test_a_cell_interrupted_in_this_process_stops_the_grid_with_the_grids_way_on(tmp_path):
    # jobs == 1: a training cell's own message would say "rfdan train --resume ..."; in a
    # grid the same command is the way on, and it resumes that cell.
    cells = [*squares(1), Cell("stopped", grid_cells.interrupted_once, {"name": "stopped"}),
             *squares(2)[1:]]
    grid = Grid(jobs=1, log=lambda line: None)
    with pytest.raises(Interrupted) as stopped:
        grid.run(tmp_path, cells)
    message = str(stopped.value)
    assert message.startswith("grid: interrupted after 1 of 3 cells, in stopped (interrupted "
                              "after 1 of 2 steps; it continues from its checkpoint)")
    assert message.endswith("run the command again to continue") and "train --resume" not in message
    assert not result_path(tmp_path, "square-1").exists()
    results = grid.run(tmp_path, cells)
    assert results["stopped"]["resumed_from"] == "half" and results["square-1"]["square"] == 1


# -- Dask ------------------------------------------------------------------------------
distributed = pytest.importorskip("distributed")


@pytest.mark.slow
def test_dask_local_cluster_runs_the_grid_through_a_killed_worker(tmp_path):
    lines: list[str] = []
    cells = [Cell("killed", grid_cells.killed_once, {"name": "killed"}),
             Cell("stopped", grid_cells.interrupted_once, {"name": "stopped"}), *squares(3, 0.2)]
    results = Grid(backend="dask", jobs=2, log=lines.append).run(tmp_path, cells)
    assert set(results) == {"killed", "stopped", "square-0", "square-1", "square-2"}
    assert results["killed"]["runs"] == 2 and results["killed"]["resumed_at"] == 2
    assert results["stopped"]["resumed_from"] == "half"
    assert results["square-0"]["pid"] != os.getpid()
    assert any("5/5 done" in line for line in lines)
    # Where to watch it, or why there is nothing to watch (bokeh is not in the dev extra).
    assert any(line.startswith(("grid: Dask dashboard at http", "grid: no Dask dashboard"))
               for line in lines), lines


@pytest.mark.slow
def test_a_cell_on_a_retired_dask_worker_saves_and_resumes_elsewhere(tmp_path):
    """A worker asked to stop (as adapt or --lifetime retire it) has its cell save a
    checkpoint; the rerun elsewhere starts only after that save and resumes from it."""
    import threading
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        outcome: dict = {}
        grid = Grid(backend="dask", address=cluster.scheduler_address, log=lambda line: None)
        cells = [Cell("long", grid_cells.stops_when_asked, {"name": "long"})]
        runner = threading.Thread(target=lambda: outcome.update(grid.run(tmp_path, cells)))
        runner.start()
        started = tmp_path / "long.started"
        deadline = time.monotonic() + 60
        while not started.is_file() and time.monotonic() < deadline:
            time.sleep(0.05)
        pid = int(started.read_text())
        worker = next(w for w, p in client.run(os.getpid).items() if p == pid)
        client.retire_workers([worker], close_workers=True)
        runner.join(60)
    assert not runner.is_alive()
    result = outcome["long"]
    assert result["resumed"]["pid"] == pid != result["pid"]  # saved by the first, run by another
    assert "is closing" in result["resumed"]["why"] and result["resumed"]["ticks"] > 0
    assert result["started"] >= result["resumed"]["saved"]  # only after the save


@pytest.mark.slow
def test_dask_refuses_workers_of_another_rfdan(tmp_path):
    from distributed import Client, LocalCluster
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        client.run(lambda: setattr(__import__("rfdan.grid.cells", fromlist=["cells"]),
                                   "_CODE_VERSION", "0.0.1+other"))
        with pytest.raises(RfdanError, match=r"1 worker\(s\) run another rfdan .*0.0.1\+other; "
                                             rf"this client: {code_version().replace('+', '.')}"):
            Grid(backend="dask", address=cluster.scheduler_address,
                 log=lambda line: None).run(tmp_path, squares(1))
    assert not result_path(tmp_path, "square-0").exists()


def test_dask_unreachable_address_is_one_line(tmp_path):
    start = time.perf_counter()
    with pytest.raises(RfdanError, match="--address: no Dask scheduler answered at "
                                         "tcp://127.0.0.1:1 within 2 s"):
        Grid(backend="dask", address="tcp://127.0.0.1:1", connect_timeout=2,
             log=lambda line: None).run(tmp_path, squares(1))
    assert time.perf_counter() - start < 10


def test_a_scheduler_no_worker_joins_is_one_line_after_the_wait(tmp_path):
    from distributed import LocalCluster
    with LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster:
        start = time.perf_counter()
        with pytest.raises(RfdanError, match=r"has no workers \(none joined within 1.5 s; "
                                             r"--wait-for-workers waits longer\)"):
            Grid(backend="dask", address=cluster.scheduler_address, wait_for_workers=1.5,
                 log=lambda line: None).run(tmp_path, squares(1))
        assert 1.4 < time.perf_counter() - start < 15
    assert not result_path(tmp_path, "square-0").exists()


def test_dask_without_the_extra_is_one_line(tmp_path, monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "distributed", None)
    with pytest.raises(RfdanError, match=r"needs the cluster extra .*rfdan\[cluster\]"):
        Grid(backend="dask", log=lambda line: None).run(tmp_path, squares(1))


@pytest.mark.slow
def test_ctrl_c_to_a_grid_prints_no_idle_workers_tracebacks(tmp_path):
    # Ctrl-C reaches the whole process group: the idle worker ignores it (the client
    # stops it), so the terminal shows the grid's line, not a KeyboardInterrupt per worker.
    script = tmp_path / "main.py"
    script.write_text(
        "import sys\n"
        "from rfdan.errors import Interrupted\n"
        "from rfdan.grid.cells import Cell\n"
        "from rfdan.grid import Grid\n"
        "import grid_cells\n"
        "if __name__ == '__main__':\n"
        "    try:\n"
        "        Grid(jobs=2).run(sys.argv[1], [Cell('slow', grid_cells.square,\n"
        "                                            {'x': 1, 'pause': 60})])\n"
        "    except Interrupted as exc:\n"
        "        print('interrupted:', exc, file=sys.stderr)\n")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([os.path.dirname(grid_cells.__file__),
                                                        os.environ.get("PYTHONPATH", "")])}
    process = subprocess.Popen([sys.executable, str(script), str(tmp_path / "grid")], env=env,
                               stderr=subprocess.PIPE, text=True, start_new_session=True)
    time.sleep(6)  # the pool's two workers started, one running the cell
    os.killpg(process.pid, signal.SIGINT)
    err = process.communicate(timeout=60)[1]
    assert "Traceback" not in err and "KeyboardInterrupt" not in err, err
    assert "interrupted:" in err
