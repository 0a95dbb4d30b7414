"""The paper's experiments (section 4): workspaces, budgets and reports, and one runner per
table and figure, each a grid of cells run by ``rfdan/grid/``; then ``rfdan reproduce``
(all of them in one report) and the demo.
"""
