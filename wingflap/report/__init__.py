"""``wingflap report``: the paper reproduced on one page (Markdown + HTML + PNG figures).

    wingflap report [--out DIR] [--stop T] [--quick] [--dist DIR] [--workers N] [--paper PATH]

Writes ``DIR/index.md``, ``DIR/index.html`` (the same content, self-contained: the
stylesheet inline, math as inline SVG, nothing fetched), the PNG figures and
``DIR/report.json`` (every number on the page). Default DIR: ``report/``; the
committed copy is ``docs/report/`` (``wingflap report --out docs/report``).

Modules, one job each:

- :mod:`.signals`: time-series measures (envelope growth rate, stability, settling,
  saturation);
- :mod:`.linear`: what the model's eigenvalues predict for a run, boundaries,
  gain searches, static responses;
- :mod:`.paper` (+ ``paper.toml``): the paper's words, stored as package data and
  checked against the paper with ``--paper``;
- :mod:`.figures` (data) and :mod:`.checks` (the claims as checks), :mod:`.runs`
  (running and measuring, the growth-rate check);
- :mod:`.studies`, :mod:`.comparison`: the setups varied (Figs. 12, 13) and the
  controller comparison;
- :mod:`.section_flutter`, :mod:`.section_figures`, :mod:`.section_comparison`,
  :mod:`.extras`: the page's sections as blocks (:mod:`.doc`);
- :mod:`.render` (+ ``templates/``, :mod:`.mathsvg`): Markdown and HTML through Jinja2;
- :mod:`.cli`: the section list and the work of ``wingflap report`` (its argparse is
  :mod:`wingflap.cli.report`).

Layer (docs/architecture.md): may import the base modules, results, physics, fmi, fmus and
cosim (the figures are co-simulated runs); never ssp, check (its peers) or cli.
"""
from __future__ import annotations

from .cli import SECTIONS, build  # noqa: F401
from .signals import (ENVELOPE_WINDOW_S, FLOOR, STABLE_RATE, envelope, growth_rate,  # noqa: F401
                      is_stable, saturation, settling_time)
