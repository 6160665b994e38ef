"""What a C export is: the files of one generated controller, its units and the layout of its structs.

The record :func:`ehservo.export.c.generate` returns and that the text writers
(:mod:`ehservo.export.c_text`, :mod:`ehservo.export.c_readme`), the loader
(:class:`ehservo.export.c.CController`) and the native FMU (:mod:`ehservo.export.fmu_native_model`) read.
"""

from __future__ import annotations

import dataclasses

from ehservo.export.c_model import CStruct
from ehservo.export.c_units import Unit

__all__ = ["CExport"]


@dataclasses.dataclass(frozen=True)
class CExport:
    """A generated controller: its files, units and the layout of its structs (for :func:`ctypes_types`).

    ``units``: the estimator, then the laws in summation order; ``out_names``: unit member
    -> the output member of each of its signals (a signal name another unit already uses is
    qualified as ``<unit>_<name>``); ``output_path``: (DAC step [V], DAC range [V], delay
    [samples]) of the scenario's rig.
    """

    prefix: str
    files: dict[str, str]
    structs: tuple[CStruct, ...]
    units: tuple[Unit, ...]
    outputs: tuple[tuple[str, str, str], ...]
    out_names: dict[str, tuple[str, ...]]
    needed: dict[str, str]
    Ts: float
    u_max: float
    output_path: tuple[float, float, float]
    scenario_name: str
    precision: str = "double"

    @property
    def laws(self) -> tuple[Unit, ...]:
        return self.units[1:]

    @property
    def estimator(self) -> Unit:
        return self.units[0]

    @property
    def library_sources(self) -> tuple[str, str]:
        """The two files that make the library (``<prefix>.c``, ``<prefix>_params.c``)."""
        return f"{self.prefix}.c", f"{self.prefix}_params.c"
