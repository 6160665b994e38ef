"""The dashboard's trust boundary: what a request may ask of the server, and how much.

The page is a web page: anything it sends can be hand-crafted (a POST to Dash's
``/_dash-update-component`` needs no browser), and any web site the person visits can
make their browser send requests to a server on 127.0.0.1 (DNS rebinding). So the server
decides, on its side, for every request:

- **what may be chosen** (:class:`Policy`): the scenarios the server offers, registered
  laws and composites, keys of the parameter metadata within their declared ranges. No
  import path (``"module:Class"``) unless the server was started with ``--allow-imports``;
  no file path unless it was started with ``--allow-files DIR``, and then only files
  inside DIR (checked after resolving symbolic links and ``..``);
- **how much work** (:class:`Limits`): simulated time, integration steps, controller
  samples and logged rows of a run, pinned runs per update, runs and total steps of a Monte Carlo study;
- **who is asking** (:func:`host_allowed`, :func:`install_guard`): the ``Host`` header must
  name this server (loopback names, or the address it was bound to, or a name the person
  who started it allowed), and a cross-site ``Origin`` is refused;
- **what comes back on an error** (:func:`one_line`): one line, no filesystem path, no
  traceback (the server's log has the details of an internal error).

Nothing here imports dash or flask (the guard is installed on the Flask app it is given),
so all of it is tested without a server; docs/dashboard.md ("Security model") describes it.
"""

from __future__ import annotations

import dataclasses
import math
import re
import sys
import urllib.parse
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from ehservo.errors import ConfigError

__all__ = [
    "DEFAULT_LIMITS",
    "LOOPBACK_NAMES",
    "Limits",
    "Policy",
    "RunWork",
    "allowed_hosts",
    "host_allowed",
    "install_guard",
    "one_line",
    "redact_paths",
]

#: Names a browser on this machine uses for a loopback-bound server (the Host header's name part).
LOOPBACK_NAMES = ("localhost", "127.0.0.1", "::1")
#: Largest request body [bytes] the server reads: a full page update is ~20 kB; a bigger body is no page's.
MAX_REQUEST_BYTES = 2 * 1024 * 1024
#: Longest error text shown in the page [characters]: one line, however long the cause.
MAX_MESSAGE_CHARS = 400
#: What a redacted filesystem path reads as in a message.
PATH_MARK = "<path>"

# An absolute path (POSIX /a/b, home ~/a, Windows C:\a or \\server\share) or an explicitly
# relative one (./a, ../a) with at least one separator after its first component. The
# look-behind keeps units (m/s^3, 1/s, N/(m/s)) and ratios (Ts/h) intact: there the slash
# follows a letter, digit or bracket.
_PATH = re.compile(
    r"""(?<![\w.\)\]/\\:~-])"""
    r"""(?:[A-Za-z]:[\\/]|\\\\|~[\\/]|\.{1,2}[\\/]|/)"""
    r"""[^\s'"`,;<>|()\[\]]*"""
)


# ----------------------------------------------------------------------------- limits
@dataclasses.dataclass(frozen=True)
class Limits:
    """Work one request may ask for; each is a server flag (``ehservo dashboard --help``).

    The defaults admit every built-in scenario many times over (the longest, ident-ramp, is
    4 s of simulated time in 400 000 steps, ~0.15 s of compute) and bound one update to a
    few seconds of one core and a few hundred MB.
    """

    #: simulated time of one run [s] (``--max-sim-time``)
    max_sim_time: float = 60.0
    #: integration steps of one run, t_end/h (``--max-steps``; ~0.35 µs each for a paper run)
    max_steps: int = 2_000_000
    #: controller samples of one run, t_end/Ts (``--max-samples``; a fuzzy law's sample costs ~3 µs)
    max_samples: int = 200_000
    #: logged rows of one run (``--max-rows``): each is plotted and kept in the run cache
    max_rows: int = 100_000
    #: runs pinned over the current one (``--max-pins``); each pin is run again when not cached
    max_pins: int = 6
    #: runs of one Monte Carlo study started from the page (``--max-mc-runs``)
    max_mc_runs: int = 2000
    #: integration steps of one study, runs x steps per run (``--max-mc-steps``; ~35-60 s of one core)
    max_mc_steps: int = 100_000_000

    def __post_init__(self) -> None:
        if not (isinstance(self.max_sim_time, int | float) and not isinstance(self.max_sim_time, bool)
                and math.isfinite(self.max_sim_time) and self.max_sim_time > 0):
            raise ConfigError("--max-sim-time", f"must be a finite number of seconds > 0, got {self.max_sim_time!r}")
        for flag, value in (("--max-steps", self.max_steps), ("--max-samples", self.max_samples),
                            ("--max-rows", self.max_rows),
                            ("--max-pins", self.max_pins), ("--max-mc-runs", self.max_mc_runs),
                            ("--max-mc-steps", self.max_mc_steps)):
            low = 0 if flag == "--max-pins" else 1
            if isinstance(value, bool) or not isinstance(value, int) or not low <= value <= 10**15:
                raise ConfigError(flag, f"must be an integer in [{low}, 1e15], got {value!r}")

    def check_run(self, work: RunWork, what: str = "a run") -> None:
        """Raise ConfigError (naming the key to change and the server flag) if one run is over a limit."""
        if work.t_end > self.max_sim_time:
            raise ConfigError("sim.t_end", f"{work.t_end:g} s of simulated time is over this dashboard's limit of "
                              f"{self.max_sim_time:g} s for {what} (server flag --max-sim-time)")
        if work.steps > self.max_steps:
            raise ConfigError("sim.h", f"{what} of {work.steps:,} integration steps (t_end/h) is over this "
                              f"dashboard's limit of {self.max_steps:,} (server flag --max-steps)")
        if work.samples > self.max_samples:
            raise ConfigError("controller.Ts", f"{what} of {work.samples:,} controller samples (t_end/Ts) is over this "
                              f"dashboard's limit of {self.max_samples:,} (server flag --max-samples)")
        if work.rows > self.max_rows:
            raise ConfigError("sim.log_every", f"{what} logging {work.rows:,} rows is over this dashboard's limit of "
                              f"{self.max_rows:,} (log less often: sim.log_every or controller.Ts; server flag "
                              "--max-rows)")

    def check_pins(self, n: int) -> None:
        if n > self.max_pins:
            raise ConfigError("pin", f"{n} pinned runs is over this dashboard's limit of {self.max_pins}; clear the "
                              "pins (server flag --max-pins)")

    def check_study(self, n_runs: int, work: RunWork) -> None:
        """Raise ConfigError if a Monte Carlo study of ``n_runs`` runs like ``work`` is over a limit."""
        if n_runs > self.max_mc_runs:
            raise ConfigError("--n", f"{n_runs:,} runs is over this dashboard's limit of {self.max_mc_runs:,} per "
                              "study (server flag --max-mc-runs; ehservo montecarlo has no such limit)")
        total = n_runs * work.steps
        if total > self.max_mc_steps:
            raise ConfigError("--n", f"{n_runs:,} runs x {work.steps:,} steps = {total:,} integration steps is over "
                              f"this dashboard's limit of {self.max_mc_steps:,} per study (fewer runs, or server "
                              "flag --max-mc-steps)")


DEFAULT_LIMITS = Limits()


@dataclasses.dataclass(frozen=True)
class RunWork:
    """What one run costs, known before it runs: simulated time [s], integration steps, controller samples,
    logged rows."""

    t_end: float
    steps: int
    samples: int
    rows: int

    @classmethod
    def of(cls, sc: Any) -> RunWork:
        """The work of a scenario, counted as the engine counts it (``sim.engine.prepare``), without preparing.

        A combination the engine rejects (Ts not a multiple of h, ...) is counted at the
        nearest grid; the engine's own one-line error comes when the run is built.
        """
        sim = sc.sim
        ts = float(sc.controller.Ts)
        n_sub = max(1, round(ts / sim.h))
        n_samples = max(1, round(sim.t_end / ts))
        steps = n_samples * n_sub
        log_every = sim.log_every or n_sub
        return cls(float(sim.t_end), int(steps), int(n_samples), int(steps // log_every + 1))


# ----------------------------------------------------------------------------- what may be chosen
@dataclasses.dataclass(frozen=True)
class Policy:
    """What the person who started the server allows the page to choose, and the work limits.

    Parameters
    ----------
    allow_imports:
        Accept an import path ``"package.module:Class"`` as the controller (``--allow-imports``):
        the server then imports whatever module a request names. Off by default.
    files_dir:
        Accept file paths (a fuzzy system ``.fis``, an open-loop CSV: fields declared as paths)
        inside this directory only (``--allow-files DIR``). None (default): no file path.
    limits:
        The per-request work limits.
    """

    allow_imports: bool = False
    files_dir: Path | None = None
    limits: Limits = DEFAULT_LIMITS

    def __post_init__(self) -> None:
        if self.files_dir is not None:
            d = Path(self.files_dir)
            try:
                real = d.resolve(strict=True)
            except (OSError, RuntimeError, ValueError):
                raise ConfigError("--allow-files", "must be an existing directory") from None
            if not real.is_dir():
                raise ConfigError("--allow-files", "must be an existing directory")
            object.__setattr__(self, "files_dir", real)

    def check_import(self, name: str, key: str) -> None:
        """Refuse an import path unless imports are allowed (a registered name never reaches here)."""
        if not self.allow_imports:
            raise ConfigError(key, "import paths ('module:Class') are not accepted from the page; choose a registered "
                              "law or composite (the server's --allow-imports flag allows them)")

    def file_value(self, key: str, value: Any) -> str:
        """A file path from the page, checked to lie inside ``files_dir``; returned absolute and resolved."""
        if self.files_dir is None:
            raise ConfigError(key, "file paths are not accepted from the page (the server's --allow-files DIR flag "
                              "allows files inside DIR)")
        if not isinstance(value, str) or not value.strip() or "\x00" in value:
            raise ConfigError(key, "must be the name of a file inside the directory the server allows")
        p = Path(value.strip())
        if not p.is_absolute():
            p = self.files_dir / p
        try:
            real = p.resolve(strict=True)
        except (OSError, RuntimeError, ValueError):
            real = None
        # the same message whether the file is missing or outside: the page learns nothing about other files
        if real is None or not real.is_relative_to(self.files_dir) or not real.is_file():
            raise ConfigError(key, "must be an existing file inside the directory the server allows (--allow-files)")
        return str(real)


# ----------------------------------------------------------------------------- who is asking
def _host_name(value: str) -> str:
    """The name part of a Host header or URL authority, lower case, without port, brackets or a final dot."""
    text = value.strip().lower()
    if text.startswith("["):
        end = text.find("]")
        return text[1:end] if end > 0 else ""
    if text.count(":") == 1:  # name:port (an unbracketed IPv6 address has several colons and no port)
        text = text.split(":", 1)[0]
    return text.rstrip(".")


def allowed_hosts(bound: str, extra: Iterable[str] = ()) -> frozenset[str]:
    """The Host names this server answers: the loopback names, the bound address, and ``extra`` names.

    A wildcard bind (0.0.0.0, ::) admits itself (the address the server prints) but not the
    machine's other addresses and names: whoever binds it names those with ``--allow-host``.
    """
    names = set(LOOPBACK_NAMES)
    b = _host_name(bound)
    if b:
        names.add(b)
    for name in extra:
        n = _host_name(str(name))
        if not n or any(c in str(name) for c in "/\\@ ?#") or not str(name).isprintable():
            raise ConfigError("--allow-host", f"must be a host name or address, got {name!r}")
        names.add(n)
    return frozenset(names)


def host_allowed(header: str | None, allowed: frozenset[str]) -> bool:
    """Whether a request's Host header names this server (a missing header does not)."""
    return bool(header) and _host_name(str(header)) in allowed


def origin_allowed(origin: str | None, allowed: frozenset[str]) -> bool:
    """Whether a request's Origin header is absent (not a cross-site browser request) or this server."""
    if origin is None:
        return True
    parsed = urllib.parse.urlsplit(origin.strip())
    if parsed.scheme not in ("http", "https") or not parsed.netloc:
        return False  # "null" (a sandboxed frame, a file:// page) or anything unparsable
    return _host_name(parsed.netloc) in allowed


def install_guard(server: Any, allowed: frozenset[str]) -> None:
    """Refuse (403, one line) every request to the Flask ``server`` whose Host or Origin is not this server.

    Also caps request bodies at :data:`MAX_REQUEST_BYTES` (413) and answers a request Dash
    cannot read (no callback of that output, a malformed body) with a one-line 400 instead of
    a 500 with a traceback in the log.
    """
    from flask import Response, request
    from werkzeug.exceptions import HTTPException

    server.config["MAX_CONTENT_LENGTH"] = MAX_REQUEST_BYTES

    def check() -> Any:
        if not host_allowed(request.headers.get("Host"), allowed):
            return Response("ehservo dashboard: this Host name is not served here (a DNS-rebinding guard); open the "
                            "address the server printed\n", status=403, mimetype="text/plain")
        if not origin_allowed(request.headers.get("Origin"), allowed):
            return Response("ehservo dashboard: requests from another site are refused\n", status=403,
                            mimetype="text/plain")
        return None

    def unreadable(exc: Exception) -> Any:
        if isinstance(exc, HTTPException):
            if exc.code is None or exc.code < 400:
                return exc  # a redirect of the routing: not an error
            # werkzeug's own page is HTML over several lines; the same status in one line of text
            return Response(f"ehservo dashboard: {exc.code} {exc.name}\n", status=exc.code, mimetype="text/plain")
        # our callbacks catch their own errors (callbacks._guarded); this is Dash refusing the request itself
        print(f"ehservo dashboard: refused a request it cannot read ({type(exc).__name__})", file=sys.stderr,
              flush=True)
        return Response("ehservo dashboard: the request could not be read; reload the page\n", status=400,
                        mimetype="text/plain")

    server.before_request(check)
    server.register_error_handler(Exception, unreadable)


# ----------------------------------------------------------------------------- what comes back
def redact_paths(text: str) -> str:
    """``text`` with every filesystem path (absolute, ``~/``, ``./``, ``../``) replaced by ``<path>``."""
    return _PATH.sub(PATH_MARK, text)


def one_line(message: Any, limit: int = MAX_MESSAGE_CHARS) -> str:
    """An error message as the page shows it: one line of printable text, no path, at most ``limit`` characters."""
    text = "".join(c if c.isprintable() else " " for c in str(message))
    text = re.sub(r"\s+", " ", redact_paths(text)).strip()
    return text if len(text) <= limit else text[: limit - 1] + "…"

