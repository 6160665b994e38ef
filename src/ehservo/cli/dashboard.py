"""``ehservo dashboard [SCENARIO]``: the interactive design dashboard, served on this machine.

Binds 127.0.0.1 by default (the page has no login: it is for the person at this computer)
on a free port, or the one given; prints the address and serves until Ctrl-C. The page may
choose only what the server offers, within per-request limits; the flags here widen that
(docs/dashboard.md, "Security model"). Needs the ``dashboard`` extra.
"""

from __future__ import annotations

import argparse
import ipaddress
import socket
import sys
from typing import Any

from ehservo.cli import codes
from ehservo.dashboard.security import DEFAULT_LIMITS, Limits, Policy, allowed_hosts
from ehservo.errors import ConfigError

DEFAULT_HOST = "127.0.0.1"
#: port 0 = let the system choose a free one
DEFAULT_PORT = 0
MAX_PORT = 65535
#: pending connections the socket queues (a browser opens a handful at once)
LISTEN_BACKLOG = 64

_D = DEFAULT_LIMITS
_LIMITS = (f"--max-sim-time {_D.max_sim_time:g} s, --max-steps {_D.max_steps:,},\n  --max-samples "
           f"{_D.max_samples:,}, --max-rows {_D.max_rows:,}, --max-pins {_D.max_pins}, --max-mc-runs "
           f"{_D.max_mc_runs:,},\n  --max-mc-steps {_D.max_mc_steps:,}")

EPILOG = f"""\
exit status:
  {codes.OK}    the server was stopped (Ctrl-C or SIGTERM)
  {codes.USAGE}    bad input (scenario, --set, --host, --port in use, a limit flag, the scenario over a
       limit) or the dashboard extra is missing: one line names it; nothing is served

security (docs/dashboard.md, "Security model"):
  the page may choose the scenarios the server offers (the one given here and the built-in
  ones), registered laws and composites, and keys of the parameter metadata within their
  ranges; a request naming anything else (an import path, a file, another key) is refused
  in one line. Requests whose Host header is not this server's (DNS rebinding) get 403.
  Limits per request (defaults; each a flag above): {_LIMITS}.
"""


def register(subparsers: Any) -> None:
    p = subparsers.add_parser(
        "dashboard",
        help="interactive design dashboard in the browser (sliders, live plots, Monte Carlo, exports)",
        description="Serve the design dashboard: choose a scenario and controller, turn gains and plant/design "
        "parameters, see the response, diagnostics and metrics after each change; pin runs, run a Monte Carlo, "
        "export the settings as a scenario TOML and the shown signals as CSV.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("scenario", nargs="?", default="paper-nominal",
                   help="the scenario shown first: a built-in name or a scenario TOML file (default paper-nominal)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a key of that scenario, e.g. plant.m=48; repeatable")
    p.add_argument("--host", default=DEFAULT_HOST,
                   help=f"address to bind (default {DEFAULT_HOST}: this machine only; the page has no login)")
    p.add_argument("--port", default=str(DEFAULT_PORT),
                   help="port to listen on (default 0: a free port, printed)")
    p.add_argument("--allow-host", action="append", default=[], metavar="NAME",
                   help="a further name the page may be opened by (the Host header), e.g. the machine's name "
                        "when --host binds another address; repeatable")
    p.add_argument("--allow-imports", action="store_true",
                   help="let the page name a law by import path 'package.module:Class' (the server imports it: "
                        "only where everyone who reaches the page may run code as you)")
    p.add_argument("--allow-files", metavar="DIR", default=None,
                   help="let the page name files (a fuzzy system .fis, an open-loop CSV) inside DIR only")
    d = DEFAULT_LIMITS
    p.add_argument("--max-sim-time", metavar="S", default=None,
                   help=f"most simulated time of one run [s] (default {d.max_sim_time:g})")
    p.add_argument("--max-steps", metavar="N", default=None,
                   help=f"most integration steps (t_end/h) of one run (default {d.max_steps:,})")
    p.add_argument("--max-samples", metavar="N", default=None,
                   help=f"most controller samples (t_end/Ts) of one run (default {d.max_samples:,})")
    p.add_argument("--max-rows", metavar="N", default=None,
                   help=f"most logged rows of one run (default {d.max_rows:,})")
    p.add_argument("--max-pins", metavar="N", default=None,
                   help=f"most pinned runs drawn over the current one (default {d.max_pins})")
    p.add_argument("--max-mc-runs", metavar="N", default=None,
                   help=f"most runs of a Monte Carlo started from the page (default {d.max_mc_runs:,})")
    p.add_argument("--max-mc-steps", metavar="N", default=None,
                   help=f"most integration steps of one such study, runs x steps (default {d.max_mc_steps:,})")
    p.set_defaults(func=run)


def _number(flag: str, text: Any, integer: bool) -> Any:
    """A limit flag's value: an integer (1e6 accepted when it is whole) or a finite number."""
    import math

    try:
        value = float(str(text).strip().replace("_", ""))
    except ValueError:
        value = math.nan
    if not math.isfinite(value) or (integer and not value.is_integer()) or abs(value) > 1e15:
        kind = "an integer" if integer else "a finite number"
        raise ConfigError(flag, f"must be {kind}, got {text!r}")
    return int(value) if integer else value


def policy_of(args: argparse.Namespace) -> Policy:
    """The trust policy and limits the flags ask for (a bad flag: ConfigError naming it)."""
    from pathlib import Path

    limits: dict[str, Any] = {}
    for name, integer in (("max_sim_time", False), ("max_steps", True), ("max_samples", True), ("max_rows", True),
                          ("max_pins", True), ("max_mc_runs", True), ("max_mc_steps", True)):
        text = getattr(args, name, None)
        if text is not None:
            limits[name] = _number("--" + name.replace("_", "-"), text, integer)
    files = getattr(args, "allow_files", None)
    return Policy(allow_imports=bool(getattr(args, "allow_imports", False)),
                  files_dir=Path(files) if files is not None else None, limits=Limits(**limits))


def parse_port(text: str) -> int:
    try:
        port = int(str(text).strip())
    except ValueError:
        raise ConfigError("--port", f"must be an integer in [0, {MAX_PORT}] (0 = a free port), got {text!r}") from None
    if not 0 <= port <= MAX_PORT:
        raise ConfigError("--port", f"must be an integer in [0, {MAX_PORT}] (0 = a free port), got {port}")
    return port


def check_host(host: str) -> str:
    try:
        ipaddress.ip_address(host)
    except ValueError:
        if host != "localhost":
            raise ConfigError("--host", f"must be an IP address (e.g. {DEFAULT_HOST}) or localhost, got {host!r}") \
                from None
    return host


def listening_socket(host: str, port: int) -> socket.socket:
    """A socket bound to host:port and listening (port 0: a free one); ConfigError if it cannot be had."""
    sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as every HTTP server: restart at once
        sock.bind((host, port))
        sock.listen(LISTEN_BACKLOG)
    except OSError as exc:
        sock.close()
        raise ConfigError("--port", f"cannot listen on {host}:{port} ({exc.strerror or exc}); give another port, "
                          "or 0 for a free one") from None
    return sock


def run(args: argparse.Namespace) -> int:
    from ehservo.dashboard import require_dash

    require_dash()
    port = parse_port(args.port)
    host = check_host(args.host)
    policy = policy_of(args)
    allow_hosts = tuple(args.allow_host)
    allowed_hosts(host, allow_hosts)  # a bad --allow-host: one line before the scenario is loaded
    import logging

    from werkzeug.serving import make_server

    from ehservo.dashboard.application import create_app
    from ehservo.dashboard.model import Model

    model = Model(args.scenario, args.set, policy=policy)  # a bad scenario, --set or limit: one line
    # the port is taken before the warm-up run, so a port in use costs one line and no compile
    sock = listening_socket(host, port)
    try:
        print(f"ehservo dashboard: warming up {args.scenario} (compiling or loading its kernel) …", flush=True)
        app = create_app(model=model, host=host, allow_hosts=allow_hosts)
        server = make_server(host, port, app.server, threaded=True, fd=sock.fileno())
    finally:
        sock.close()  # the server holds its own duplicate of the socket
    logging.getLogger("werkzeug").setLevel(logging.WARNING)  # no line per request
    shown = f"[{host}]" if ":" in host else host
    if not ipaddress.ip_address("127.0.0.1" if host == "localhost" else host).is_loopback:
        print(f"ehservo: warning: serving on {host}: anyone who reaches this address can run simulations "
              "within the limits (the page has no login); it answers only requests naming "
              f"{', '.join(sorted(allowed_hosts(host, allow_hosts)))} (--allow-host adds names)", file=sys.stderr)
    if policy.allow_imports:
        print("ehservo: warning: --allow-imports: a request may make this server import any module it can find",
              file=sys.stderr)
    if policy.files_dir is not None:
        print(f"ehservo: warning: --allow-files: a request may read files inside {policy.files_dir}",
              file=sys.stderr)
    print(f"ehservo dashboard: serving {args.scenario} at http://{shown}:{server.socket.getsockname()[1]}/ "
          "(Ctrl-C stops)",
          flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("ehservo dashboard: stopped", flush=True)
    finally:
        server.server_close()
    return codes.OK
