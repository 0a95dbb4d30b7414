"""The paper's experiments (section 4): the grid of cells that runs them (locally or on
Dask), workspaces, budgets and reports, and one runner per table and figure; then
``rfdan reproduce`` (all of them in one report) and the demo.
"""
