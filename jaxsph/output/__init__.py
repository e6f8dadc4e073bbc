"""Run output.

- :mod:`.gauges`: the gauge table (field name → per-particle function, scale
  to output units, unit) and the gauge readings taken inside the jitted step;
- :mod:`.writer`: :class:`~.writer.RunWriter`, streaming ``result.h5``,
  ``gauges.csv`` and ``energy.csv`` after every chunk (a context manager);
- :mod:`.summary`: ``summary.json`` (provenance, peaks, energy balance,
  damage and fragments);
- :mod:`.plots`: ``gauges.png``, ``damage.png``, ``fragments.png``.
"""
