"""What a study row is: its columns (inputs, metrics, flags, diagnostics), its statuses, how each run is executed.

One definition for every study (batch, Monte Carlo, sweep, compare, tune): the columns come
from the registered metrics and diagnostics, so a metric a user registers is a column
everywhere; :class:`RunOptions` says how a run is executed (auto step, the pass criteria).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
from collections.abc import Mapping
from typing import Any

from ehservo.analysis.claims import PassCriteria
from ehservo.analysis.diagnostics import DIAGNOSTIC_COLUMNS
from ehservo.analysis.metrics import METRICS
from ehservo.errors import ConfigError
from ehservo.sim.result import Status, to_jsonable
from ehservo.study.table import Column

STATUS_COMPLETED = Status.COMPLETED.value


STATUS_DIVERGED = Status.DIVERGED.value


STATUS_ERROR = "error"


STATUS_EXCEPTION = "exception"


#: Every status a row can have.
STATUSES = (STATUS_COMPLETED, STATUS_DIVERGED, STATUS_ERROR, STATUS_EXCEPTION)


#: Most rows of one study. The table is built in memory (~60 columns of 8 bytes: 5 GB
#: at this size) and every row is a simulation of milliseconds to seconds, so more is
#: a typo (``--n 1e9``) rather than a plan; split a larger study into several.
MAX_ROWS = 10_000_000


#: auto step: try Ts/(n_sub+1), Ts/(n_sub+2), ... down to Ts/(this multiple of n_sub)
MAX_STEP_REFINEMENT = 16


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How each variant is run.

    Attributes
    ----------
    auto_step:
        If the integrator is unstable at ``sim.h`` on the variant's plant (e.g. a
        stiffer oil), use the largest ``Ts/n`` that is stable instead of an error row,
        and say so in the message (the ``h`` column holds the step used).
    snap_ts:
        Snap ``controller.Ts`` to the nearest multiple of ``sim.h`` instead of an error
        row, and say so in the message (the ``Ts`` column holds the value used).
    criteria:
        Thresholds of the pass flags (defaults: the paper's claims, :mod:`ehservo.analysis.claims`).
    """

    auto_step: bool = False
    snap_ts: bool = False
    criteria: PassCriteria = dataclasses.field(default_factory=PassCriteria)

    def to_config(self) -> dict[str, Any]:
        return {"auto_step": self.auto_step, "snap_ts": self.snap_ts, "criteria": dataclasses.asdict(self.criteria)}

    @classmethod
    def from_config(cls, cfg: Mapping[str, Any], default_auto_step: bool = False) -> RunOptions:
        """Inverse of :meth:`to_config` (e.g. from ``summary.json``)."""
        return cls(
            auto_step=bool(cfg.get("auto_step", default_auto_step)),
            snap_ts=bool(cfg.get("snap_ts", False)),
            criteria=PassCriteria(**cfg.get("criteria", {})),
        )


STATE_COLUMNS: tuple[Column, ...] = (
    Column("h", "s", "integration step used"),
    Column("Ts", "s", "controller sample time used"),
    Column("status", "-", "completed | diverged | error | exception"),
    Column("message", "-", "how the run ended, and any adjustment made to it"),
)


#: Pass flags: 1 = holds, 0 = fails (always 0 for a run that diverged), NaN = does not apply.
FLAG_COLUMNS: tuple[Column, ...] = (
    Column(
        "pass_in_layer", "-", "claim 3: max |S| before the disturbance onset <= the controller's boundary layer phi"
    ),
    Column("pass_steady_state", "-", "claim 1: worst steady-state |e1| <= criteria.ss_limit"),
    Column(
        "pass_recovery", "-",
        "claim 4: settled before the step (pre-step |e1| <= criteria.ss_limit) and recovery_time <= "
        "criteria.recovery_limit (with a disturbance)",
    ),
    Column("pass", "-", "completed and every applicable flag holds"),
)


#: One numeric column per diagnostic code (NaN where it did not fire).
DIAG_COLUMNS: tuple[Column, ...] = tuple(Column(*c) for c in DIAGNOSTIC_COLUMNS)


_STR_OUTPUTS = ("status", "message")


def metric_columns() -> tuple[Column, ...]:
    """One column per registered scalar metric (:data:`ehservo.analysis.metrics.METRICS`), in registry order."""
    return tuple(Column(m.name, m.unit, m.doc) for m in METRICS.values())


def output_columns() -> tuple[Column, ...]:
    """Every output column of a row: state, metrics, pass flags, diagnostics."""
    return STATE_COLUMNS + metric_columns() + FLAG_COLUMNS + DIAG_COLUMNS


def _digest(obj: Any) -> str:
    text = json.dumps(obj, sort_keys=True, default=repr, separators=(",", ":"))
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def summary_json(obj: Mapping[str, Any]) -> str:
    """JSON text of a summary (NaN/inf → null, numpy types converted)."""
    return json.dumps(to_jsonable(obj), indent=2) + "\n"


def check_rows(n: int, key: str) -> None:
    """Refuse a study of more than :data:`MAX_ROWS` rows (ConfigError naming ``key`` and the limit)."""
    if n > MAX_ROWS:
        raise ConfigError(
            key, f"{n:,} runs is more than the {MAX_ROWS:,} one study may have (MAX_ROWS); split it into several"
        )


def _integer(text: Any) -> int | None:
    """``text`` as an integer (``"100"``, ``"1e4"``), or None if it is not one."""
    try:
        return int(str(text))
    except ValueError:
        pass
    try:
        value = float(str(text))
    except ValueError:
        return None
    return int(value) if math.isfinite(value) and value == int(value) else None


def parse_count(text: Any, key: str, minimum: int = 1, maximum: int = MAX_ROWS) -> int:
    """An integer count from the command line (``100``, ``1e4``), within [minimum, maximum].

    Integer-valued numbers in exponent form are accepted because people write them;
    anything else, and values outside the range, are a :class:`ConfigError` naming ``key``.
    """
    value = _integer(text)
    if value is None:
        raise ConfigError(key, f"must be an integer, got {text!r}")
    if value < minimum:
        raise ConfigError(key, f"must be an integer >= {minimum}, got {value}")
    if value > maximum:
        what = " (MAX_ROWS, the most rows of one study)" if maximum == MAX_ROWS else ""
        raise ConfigError(key, f"must be at most {maximum:,}{what}, got {value:,}")
    return value
