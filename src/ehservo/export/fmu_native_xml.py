"""The native FMU's model description and zip (``ehservo export fmu``, the default).

:func:`generate` is the entry point: it validates the scenario as ``ehservo run`` does, writes the
C (:mod:`ehservo.export.fmu_native`), compiles it here and packs each FMU, with the README of
:mod:`ehservo.export.fmu_readme`; :func:`ehservo.export.fmu_interface.write` writes the result
(all files or none).
"""

from __future__ import annotations

import io
import zipfile
from typing import TYPE_CHECKING
from xml.etree.ElementTree import Element, SubElement, indent, tostring

from ehservo.export.fmu_interface import CLOSED_LOOP, KINDS, PLANT, FMUExport, FMUVariable, fmi_unit
from ehservo.export.fmu_native import PLATFORM, NativeFMU, build_binary, generate_sources
from ehservo.export.fmu_readme import finish

if TYPE_CHECKING:
    from ehservo.scenario import Scenario

__all__ = ["generate", "model_description", "pack"]

#: what a host of the native FMU needs (README.md)
HOST = (
    "Nothing but an FMI 2.0 co-simulation importer: the FMU holds a Linux x86-64 binary",
    "(`binaries/linux64/`) compiled from the C in `sources/`, with the plant's parameters, the controller and",
    "its tables compiled in. No Python, no file outside the FMU. For another platform compile `sources/*.c`",
    "(C99, `-lm`, no fused multiply-add contraction: `-ffp-contract=off`) into a shared library named after",
    "the model identifier.",
)

#: a fixed time stamp for every zip member: the same export gives the same bytes
_ZIP_TIME = (2020, 1, 1, 0, 0, 0)


def model_description(sc: Scenario, fmu: NativeFMU) -> bytes:
    """The FMI 2.0 modelDescription.xml of ``fmu`` (value reference = position in the interface)."""
    from ehservo import __version__

    k = KINDS[fmu.kind]
    root = Element("fmiModelDescription", {
        "fmiVersion": "2.0", "modelName": f"{k.model_identifier}",
        "guid": fmu.guid,
        "description": f"ehservo {__version__}: {k.what} of scenario '{sc.name}' (sim.h = {sc.sim.h:g} s, "
                       f"{sc.sim.method}; controller Ts = {sc.controller.Ts:g} s), native C: no Python at run time",
        "author": "ehservo export fmu", "version": __version__, "generationTool": f"ehservo {__version__}",
        "variableNamingConvention": "flat", "numberOfEventIndicators": "0"})
    cs = SubElement(root, "CoSimulation", {
        "modelIdentifier": fmu.model_identifier, "needsExecutionTool": "false",
        "canHandleVariableCommunicationStepSize": "true", "canInterpolateInputs": "false",
        "maxOutputDerivativeOrder": "0", "canRunAsynchronuously": "false",
        "canBeInstantiatedOnlyOncePerProcess": "false",
        "canNotUseMemoryManagementFunctions": "false", "canGetAndSetFMUstate": "true",
        "canSerializeFMUstate": "true", "providesDirectionalDerivative": "false"})
    files = SubElement(cs, "SourceFiles")
    for name in sorted(n for n in fmu.sources if n.endswith(".c")):
        SubElement(files, "File", {"name": name})
    units = SubElement(root, "UnitDefinitions")
    for u in sorted({fmi_unit(v.unit) for v in fmu.variables}):
        SubElement(units, "Unit", {"name": u})
    cats = SubElement(root, "LogCategories")
    SubElement(cats, "Category", {"name": "logStatusError", "description": "a failed call, with its reason"})
    SubElement(root, "DefaultExperiment", {"startTime": "0.0", "stopTime": repr(float(sc.sim.t_end)),
                                           "stepSize": repr(float(sc.controller.Ts))})
    mv = SubElement(root, "ModelVariables")
    index = {v.name: i + 1 for i, v in enumerate(fmu.variables)}
    for vr, v in enumerate(fmu.variables):
        attrs = {"name": v.name, "valueReference": str(vr), "description": v.description, "causality": v.causality}
        real: dict[str, str] = {"unit": fmi_unit(v.unit)}
        if v.causality == "parameter":
            attrs.update(variability="fixed", initial="exact")
        else:
            attrs["variability"] = "continuous"
        if v.causality in ("parameter", "input"):
            real["start"] = repr(float(v.start if v.start is not None else 0.0))  # reads back exactly
        if v.lo is not None:
            real["min"] = repr(float(v.lo))
        if v.hi is not None:
            real["max"] = repr(float(v.hi))
        sv = SubElement(mv, "ScalarVariable", attrs)
        SubElement(sv, "Real", real)
    ms = SubElement(root, "ModelStructure")
    outputs = [v for v in fmu.variables if v.causality == "output"]
    node = SubElement(ms, "Outputs")
    for v in outputs:
        SubElement(node, "Unknown", {"index": str(index[v.name]),
                                     "dependencies": " ".join(str(index[d]) for d in v.depends_on)})
    init = SubElement(ms, "InitialUnknowns")  # outputs are "calculated": FMI 2.0 lists them here
    for v in outputs:
        SubElement(init, "Unknown", {"index": str(index[v.name])})
    indent(root)
    return b'<?xml version="1.0" encoding="UTF-8"?>\n' + tostring(root, encoding="unicode").encode() + b"\n"


def pack(sc: Scenario, fmu: NativeFMU, binary: bytes) -> bytes:
    """The .fmu (zip): modelDescription.xml, binaries/linux64/<id>.so, sources/."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        def add(name: str, data: bytes, mode: int = 0o644) -> None:
            info = zipfile.ZipInfo(name, _ZIP_TIME)
            info.external_attr = mode << 16
            info.compress_type = zipfile.ZIP_DEFLATED
            z.writestr(info, data)

        add("modelDescription.xml", model_description(sc, fmu))
        add(f"binaries/{PLATFORM}/{fmu.model_identifier}.so", binary, 0o755)
        for name, text in sorted(fmu.sources.items()):
            add(f"sources/{name}", text.encode())
    return buf.getvalue()


def generate(sc: Scenario, *, closed_loop: bool = False, cc: str | None = None) -> FMUExport:
    """The native plant FMU of ``sc`` (and its closed-loop FMU), with a README and scenario.json.

    Everything is validated first, as ``ehservo run`` validates it (the step check on the plant's
    modes, the controller's compilation and its C); bad input raises :class:`ConfigError` naming the key.
    """
    from ehservo.sim.stability import check_step

    check_step(sc.plant_model, sc.plant.vector(), sc.sim.h, sc.sim.tableau)
    kinds = [PLANT, CLOSED_LOOP] if closed_loop else [PLANT]
    fmus: dict[str, bytes] = {}
    interfaces: dict[str, tuple[FMUVariable, ...]] = {}
    for kind in kinds:
        fmu = generate_sources(sc, kind)
        fmus[KINDS[kind].file] = pack(sc, fmu, build_binary(fmu, cc))
        interfaces[kind] = fmu.variables
    return finish(sc, fmus, interfaces, built="**native C**",
                  scenario_json="the resolved scenario the FMUs were made from", host=HOST)
