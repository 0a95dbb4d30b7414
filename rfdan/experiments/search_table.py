"""How a report's controllers search: the search diagnostics as one table (issue 48).

Not a paper metric. Section 4.2 introduces the information-gain reward to help an agent
explore, and section 4.3 says the hand-coded controller "takes a long time to reduce
uncertainty"; these columns let a report answer both from what each evaluation already
carries (``rfdan/control/search.py``'s ``search`` block and the block-IoU curve):

- **coverage**: the share of bands looked at at least once in an episode;
- **found**: the share of the signal pairs present that were detected at least once;
- **first seen**: the mean step of each found pair's first detection;
- **with 1 / 2 / 3 signals**: cumulative IoU over the episodes that held that many pairs
  (an agent that stops searching once it tracks a pair scores well with one pair only);
- **early block IoU**: the mean block IoU over steps 0..19, and the first step at which the
  block-IoU curve (mean over seeds) reaches 0.6 after its lowest point ("never" if it does
  not): an episode's first steps score high while no signal has started yet (an empty union
  scores 1), so the time to reduce uncertainty is counted from the curve's trough.

Each figure is the mean over the seeds' results; "–" where no result has it (cells made
before the diagnostics existed, or an episode set of stored states, which has no pairs).
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from rfdan.experiments.report import markdown_table, mean_curve

EARLY_STEPS = 20    # steps 0..19: the start of an episode, before any search has ended
EARLY_LEVEL = 0.6   # the block IoU whose first step is reported
MOST_SIGNALS = 3    # the split's columns: 1..3 pairs (Table 1's and section 4.2's range)


def _mean(values: list[float | None]) -> float | None:
    kept = [v for v in values if v is not None]
    return float(np.mean(kept)) if kept else None


def search_figures(results: Sequence[Mapping[str, Any]]) -> dict[str, Any]:
    """The figures of one row: means over ``results`` (one evaluation's JSON per seed)."""
    searches = [r.get("search") or {} for r in results]
    by_signals = {str(n): _mean([s.get("by_signals", {}).get(str(n), {}).get("cumulative_iou")
                                 for s in searches]) for n in range(1, MOST_SIGNALS + 1)}
    curve = mean_curve(results) if results and all("block_iou" in r for r in results) else []
    trough = int(np.argmin(curve)) if curve else 0  # before it: signals not yet started
    reached = next((t for t, v in enumerate(curve) if t >= trough and v >= EARLY_LEVEL), None)
    return {"band_coverage": _mean([r.get("band_coverage") for r in results]),
            "signals_found": _mean([s.get("signals_found") for s in searches]),
            "first_detection_mean": _mean([s.get("first_detection_mean") for s in searches]),
            "cumulative_iou_by_signals": by_signals,
            "early_block_iou": float(np.mean(curve[:EARLY_STEPS])) if curve else None,
            "first_step_at_level": reached, "level": EARLY_LEVEL}


def _text(value: float | None, form: str) -> str:
    return "–" if value is None else format(value, form)


def search_table(rows: Mapping[str, Sequence[Mapping[str, Any]]]) -> str:
    """A markdown table of :func:`search_figures` for each row's results."""
    lines = []
    for label, results in rows.items():
        f = search_figures(results)
        split = " / ".join(_text(f["cumulative_iou_by_signals"][str(n)], ".3f")
                           for n in range(1, MOST_SIGNALS + 1))
        when = ("–" if f["early_block_iou"] is None else
                "never" if f["first_step_at_level"] is None else str(f["first_step_at_level"]))
        lines.append([label, _text(f["band_coverage"], ".0%"), _text(f["signals_found"], ".0%"),
                      _text(f["first_detection_mean"], ".1f"), split,
                      _text(f["early_block_iou"], ".3f"), when])
    return markdown_table(
        ["controller", "coverage", "found", "first seen (step)",
         f"cumulative IoU with 1 / 2 / {MOST_SIGNALS} signals",
         f"block IoU, steps 0..{EARLY_STEPS - 1}", f"first step at {EARLY_LEVEL} after the trough"], lines)


SEARCH_NOTE = ("How they search (`rfdan/experiments/search_table.py`): the share of bands "
               "looked at, the share of signal pairs found, the mean step of a pair's first "
               "detection, cumulative IoU split by the number of pairs an episode held, and "
               f"block IoU over the first {EARLY_STEPS} steps with the first step at which it "
               f"reaches {EARLY_LEVEL} after its lowest point; means over seeds, \"–\" where a result has no such "
               "figure.")
