"""The grid runner: many independent cells, on this machine or a Dask cluster.

Not a paper concept, and free of the paper: every table and figure of the paper is a grid
of independent training-and-test runs, but nothing here knows which. It imports only the
house's plumbing (``errors``, ``atomic``, ``log``, ``stop``, ``limits``); the experiments
build on it.

Reading order: ``settings.py`` (what a grid is asked to do, one frozen value),
``cells.py`` (a cell, and what runs it in a worker), ``backend.py`` (the interface a
backend offers and the outcomes it yields), ``runner.py`` (:class:`Grid`: read back, run,
retry, interrupt), ``local.py`` and ``dask.py`` (the two backends), ``kept.py`` (finished
cells in a folder to commit).
"""
from rfdan.grid.cells import Cell, cell_log, result_path
from rfdan.grid.runner import Grid
from rfdan.grid.settings import BACKENDS, GridSettings, usable_cores

__all__ = ["BACKENDS", "Cell", "Grid", "GridSettings", "cell_log", "result_path", "usable_cores"]
