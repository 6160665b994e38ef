"""The result of one simulation: named signals with units, and where they came from.

A :class:`Result` is frozen. It carries the typed :class:`~ehservo.scenario.Scenario` it
came from (``result.scenario``); its ``meta`` holds the resolved configuration of that
scenario, the package version and the run's status, so any figure made from it can be
regenerated. Saved results are written atomically: each file appears complete or not at
all.
"""

from __future__ import annotations

import contextlib
import dataclasses
import datetime
import enum
import io
import json
import os
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ehservo.errors import ConfigError


class Status(enum.StrEnum):
    """How a run ended; the value is the readable message stem."""

    COMPLETED = "completed"
    DIVERGED = "diverged"


@dataclasses.dataclass(frozen=True, eq=False)
class Result:
    """Signals of one run (1-D arrays of equal length, first one ``t`` [s]) and provenance.

    Attributes
    ----------
    signals:
        Name → values, in SI units.
    units:
        Name → unit string.
    meta:
        Resolved configuration, version, status, message.
    """

    signals: Mapping[str, np.ndarray]
    units: Mapping[str, str]
    meta: Mapping[str, Any]
    scenario: Any = None

    @classmethod
    def create(
        cls,
        signals: Mapping[str, np.ndarray],
        units: Mapping[str, str],
        scenario: Any,
        status: Status,
        message: str,
        extra_meta: Mapping[str, Any] | None = None,
    ) -> Result:
        """A result of ``scenario`` with its provenance (version, time, resolved configuration)."""
        from ehservo import __version__

        meta = {
            "ehservo_version": __version__,
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "status": status.value,
            "message": message,
            "config": scenario.resolved_config() if scenario is not None else {},
            **dict(extra_meta or {}),
        }
        return cls(signals=dict(signals), units=dict(units), meta=meta, scenario=scenario)

    @property
    def t(self) -> np.ndarray:
        """Time [s]."""
        return self.signals["t"]

    @property
    def status(self) -> Status:
        return Status(self.meta["status"])

    @property
    def ok(self) -> bool:
        return self.status is Status.COMPLETED

    @property
    def message(self) -> str:
        return str(self.meta.get("message", ""))

    @property
    def names(self) -> list[str]:
        return list(self.signals)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.signals[name]
        except KeyError:
            raise KeyError(f"no signal {name!r}; available: {', '.join(self.signals)}") from None

    def __contains__(self, name: object) -> bool:
        return name in self.signals

    def __iter__(self) -> Iterator[str]:
        return iter(self.signals)

    def to_dataframe(self) -> Any:
        """The signals as a pandas DataFrame (columns named ``"x [m]"``; pandas must be installed)."""
        import pandas as pd

        return pd.DataFrame({f"{k} [{self.units[k]}]": v for k, v in self.signals.items()})

    # -- files ------------------------------------------------------------------
    def csv_text(self) -> str:
        header = ",".join(f"{k} [{self.units[k]}]" for k in self.signals)
        data = np.column_stack([np.asarray(v, float) for v in self.signals.values()])
        buf = io.StringIO()
        np.savetxt(buf, data, delimiter=",", header=header, comments="", fmt="%.10g")
        return buf.getvalue()

    def save(self, out_dir: str | Path, metrics: Mapping[str, Any] | None = None) -> Path:
        """Write ``signals.csv`` and ``run.json`` (configuration, version, status, metrics) into ``out_dir``."""
        out = Path(out_dir)
        record = dict(self.meta)
        if metrics is not None:
            record["metrics"] = dict(metrics)
        record["units"] = dict(self.units)
        write_files_atomically(
            out,
            {
                "signals.csv": self.csv_text(),
                "run.json": json.dumps(to_jsonable(record), indent=2, sort_keys=False) + "\n",
            },
        )
        return out

    @classmethod
    def load(cls, out_dir: str | Path) -> Result:
        """Read a result written by :meth:`save`."""
        out = Path(out_dir)
        try:
            meta = json.loads((out / "run.json").read_text(encoding="utf-8"))
            with (out / "signals.csv").open(encoding="utf-8") as fh:
                header = fh.readline().strip().split(",")
            data = np.loadtxt(out / "signals.csv", delimiter=",", skiprows=1, ndmin=2)
        except (OSError, ValueError) as exc:
            raise ConfigError(str(out), f"not a saved ehservo result: {exc}") from None
        names = [h.split(" [")[0] for h in header]
        units = {n: h.split(" [", 1)[1].rstrip("]") if " [" in h else "-" for n, h in zip(names, header)}
        signals = {n: data[:, i].copy() for i, n in enumerate(names)}
        meta.pop("units", None)
        return cls(signals=signals, units=units, meta=meta)


def to_jsonable(obj: Any) -> Any:
    """Convert numpy scalars/arrays, enums and paths so ``json.dumps`` accepts them (NaN → null)."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return to_jsonable(obj.tolist())
    if isinstance(obj, enum.Enum):
        return obj.value
    if isinstance(obj, Path):
        return str(obj)
    if isinstance(obj, (np.floating, float)):
        f = float(obj)
        return f if np.isfinite(f) else None
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.bool_):
        return bool(obj)
    return obj


def write_files_atomically(out_dir: Path, files: Mapping[str, str | bytes]) -> None:
    """Write several files into ``out_dir`` so that each is complete or absent.

    Every file is first written to a temporary file in the same directory and then
    renamed over its target (``os.replace`` is atomic on one file system). If any
    write fails, the temporary files are removed and no target is touched.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    temps: list[tuple[str, Path]] = []
    try:
        for name, content in files.items():
            fd, tmp_name = tempfile.mkstemp(prefix=f".{name}.", suffix=".tmp", dir=out_dir)
            with os.fdopen(fd, "wb") as fh:
                fh.write(content.encode("utf-8") if isinstance(content, str) else content)
                fh.flush()
                os.fsync(fh.fileno())
            temps.append((name, Path(tmp_name)))
        for name, tmp in temps:
            os.replace(tmp, out_dir / name)
    finally:
        for _, tmp in temps:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
