"""Taking a controller out of ehservo: code generation for real-time targets.

- :mod:`ehservo.export.c`: portable C99 for a scenario's configured controller (estimator +
  composite law + saturation + output path), assembled from each unit's own C (the ``.c``
  beside its module), ``ehservo export c`` (docs/c-export.md); its parts, from the bottom:
  :mod:`~ehservo.export.c_model` (the data model), :mod:`~ehservo.export.c_units` (each unit's
  C), :mod:`~ehservo.export.c_export` (what an export is), :mod:`~ehservo.export.c_text` and
  :mod:`~ehservo.export.c_readme` (the files), :mod:`~ehservo.export.c_precision`.
- FMI 2.0 co-simulation FMUs of a scenario's plant and closed loop, ``ehservo export fmu``
  (docs/fmu.md): :mod:`~ehservo.export.fmu_interface` (what every FMU shows, and ``write``),
  :mod:`~ehservo.export.fmu_readme` (the README of both routes); the native FMU of C, the
  default (:mod:`~ehservo.export.fmu_native`, :mod:`~ehservo.export.fmu_native_model`,
  :mod:`~ehservo.export.fmu_native_xml`); the pythonfmu FMU, ``--python``
  (:mod:`~ehservo.export.fmu`).

Submodules are imported on use (``from ehservo.export.c import generate``); importing
this package loads nothing.
"""
