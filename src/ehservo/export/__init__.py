"""Taking a controller out of ehservo: code generation for real-time targets.

- :mod:`ehservo.export.c`: portable C99 for a scenario's configured controller (sensor
  stage + composite law + input saturation), ``ehservo export c`` (docs/c-export.md).
- :mod:`ehservo.export.fmu`: FMI 2.0 co-simulation FMUs of a scenario's plant and closed
  loop, built with pythonfmu, ``ehservo export fmu`` (docs/fmu.md).

Submodules are imported on use (``from ehservo.export.c import generate``); importing
this package loads nothing.
"""
