"""The paper's artefacts, in order: the one list every experiment command reads.

Not a paper concept but the paper's results section as data. ``rfdan reproduce`` runs the
artefacts it names (``all``: every one with ``in_reproduce``) in this order, the order of
the paper's numbering, tables and then figures; ``rfdan table NUMBER`` runs the one whose
``table`` is NUMBER; ``rfdan kept-report`` writes the sections of those with a ``kept``
section; ``docs/make_results.py`` renders the results page's tables with their
``render``. Adding a table: a new module with its cells, runner and ``ARTEFACT``, and one
line here (``docs/extending.md``).
"""
from __future__ import annotations

from rfdan.experiments import (
    figure6,
    figure7_8,
    reconstruction,
    table2,
    table3,
    table4,
    table4_settings,
)
from rfdan.experiments.artefact import Artefact

ARTEFACTS: tuple[Artefact, ...] = (
    table2.ARTEFACT,
    table3.ARTEFACT,
    table4.ARTEFACT,
    table4_settings.ARTEFACT,
    reconstruction.ARTEFACT,
    figure6.ARTEFACT,
    figure7_8.FIGURE7,
    figure7_8.FIGURE8,
)
