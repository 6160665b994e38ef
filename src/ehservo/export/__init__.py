"""Taking a controller out of ehservo: code generation for real-time targets.

- :mod:`ehservo.export.c`: portable C99 for a scenario's configured controller (estimator +
  composite law + saturation + output path), assembled from each unit's own C (the ``.c``
  beside its module), ``ehservo export c`` (docs/c-export.md); its parts, from the bottom:
  :mod:`~ehservo.export.c_model` (the data model), :mod:`~ehservo.export.c_units` (each unit's
  C), :mod:`~ehservo.export.c_export` (what an export is), :mod:`~ehservo.export.c_text` and
  :mod:`~ehservo.export.c_readme` (the files), :mod:`~ehservo.export.c_precision`.
- :mod:`ehservo.export.fmu`: FMI 2.0 co-simulation FMUs of a scenario's plant and closed
  loop, built with pythonfmu, ``ehservo export fmu`` (docs/fmu.md).

Submodules are imported on use (``from ehservo.export.c import generate``); importing
this package loads nothing.
"""
