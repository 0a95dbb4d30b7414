"""Pictures of the spectrum-monitoring environment: a text line, and a scrolling image.

Not a paper concept; it draws section 3.1's loop (look, observe, report) as the paper's
Figure 5 draws an episode: time down, bands across. :class:`EpisodeHistory` keeps what each
copy of an environment looked at and reported; :func:`frame` draws its last ``WINDOW``
steps as three panels side by side, each ``bands`` cells wide, the newest step at the bottom:

- **truth**: a signal white (in the multi-class world, a colour per class);
- **looks**: the window looked at, blue; light blue where it saw a signal;
- **report**: a band reported with its signal (and class) right green, reported where
  there is none (or of the wrong class) red, a signal not reported dark grey.

Cells are ``CELL`` pixels, so 20 bands make a 512 x 256 frame: a size video codecs take
as it is (a multiple of 16), readable in a video player (``RecordVideo``,
``VecVideoRecorder``).
"""
from __future__ import annotations

import numpy as np

WINDOW = 32   # steps shown: the last 32 (at least the last 20 the docs promise)
CELL = 8      # pixels a cell
GAP = 16      # pixels between the panels
BLACK = (0, 0, 0)
LOOK, SEEN = (60, 60, 255), (150, 190, 255)
HIT, FALSE, MISS = (0, 200, 0), (220, 40, 40), (70, 70, 70)
CLASS_COLOURS = np.array([(0, 0, 0), (255, 255, 255), (255, 170, 0), (0, 220, 220),
                          (230, 80, 230)], np.uint8)  # code 0 (none), then classes 1..


class EpisodeHistory:
    """What ``n`` copies looked at and reported, step by step: truth and report codes
    ``(n, steps, F)`` (0 none, else the class, 1 in the binary world), the looked-at bands
    ``(n, steps, F)``, and the last step reported (-1 before any)."""

    def __init__(self, n: int, steps: int, bands: int):
        self.truth = np.zeros((n, steps, bands), np.uint8)
        self.report = np.zeros((n, steps, bands), np.uint8)
        self.looked = np.zeros((n, steps, bands), bool)
        self.last = -1

    def look(self, t: int, sampled: np.ndarray) -> None:
        """The bands looked at in step ``t`` (``(n, F)`` bool)."""
        self.looked[:, t] = sampled

    def reported(self, t: int, truth: np.ndarray, report: np.ndarray) -> None:
        """Step ``t``'s truth and report codes (``(n, F)``)."""
        self.truth[:, t], self.report[:, t], self.last = truth, report, t


def frame(history: EpisodeHistory, copy: int = 0) -> np.ndarray:
    """The three panels of copy ``copy``'s last ``WINDOW`` reported steps: ``(H, W, 3)``
    uint8, ``H = WINDOW * CELL``, ``W = 3 * bands * CELL + 2 * GAP``."""
    _, steps, bands = history.truth.shape
    panels = np.zeros((3, WINDOW, bands, 3), np.uint8)                  # (panel, row, F, rgb)
    last = history.last
    if last >= 0:
        first = max(0, last - WINDOW + 1)
        rows = slice(WINDOW - (last + 1 - first), WINDOW)               # newest at the bottom
        truth = history.truth[copy, first:last + 1]                     # (r, F)
        report = history.report[copy, first:last + 1]
        looked = history.looked[copy, first:last + 1]
        panels[0, rows] = CLASS_COLOURS[np.minimum(truth, len(CLASS_COLOURS) - 1)]
        panels[1, rows][looked] = LOOK
        panels[1, rows][looked & (truth > 0)] = SEEN
        panels[2, rows][(truth > 0) & (report == 0)] = MISS
        panels[2, rows][(report > 0) & (report != truth)] = FALSE
        panels[2, rows][(report > 0) & (report == truth)] = HIT
    cells = np.repeat(np.repeat(panels, CELL, axis=1), CELL, axis=2)    # (3, H, F*CELL, 3)
    gap = np.full((WINDOW * CELL, GAP, 3), 40, np.uint8)                # a dark grey rule
    return np.concatenate([cells[0], gap, cells[1], gap, cells[2]], axis=1)


def ansi_line(step: int, truth: np.ndarray, report: np.ndarray, look: int,
              classes: int) -> str:
    """``step   3  truth ..##..  report ..#...  look 2``: ``#`` (or the class code) where on."""
    def line(codes: np.ndarray) -> str:
        return "".join("." if c == 0 else "#" if not classes else str(c) for c in codes)
    return f"step {step:>3}  truth {line(truth)}  report {line(report)}  look {look}"
