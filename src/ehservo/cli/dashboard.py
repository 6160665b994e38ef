"""``ehservo dashboard [SCENARIO]``: the interactive design dashboard, served on this machine.

Binds 127.0.0.1 by default (the page can run simulations and read scenario files: it is
for the person at this computer) on a free port, or the one given; prints the address and
serves until Ctrl-C. Needs the ``dashboard`` extra. See docs/dashboard.md.
"""

from __future__ import annotations

import argparse
import ipaddress
import socket
import sys
from typing import Any

from ehservo.cli import codes
from ehservo.errors import ConfigError

DEFAULT_HOST = "127.0.0.1"
#: port 0 = let the system choose a free one
DEFAULT_PORT = 0
MAX_PORT = 65535
#: pending connections the socket queues (a browser opens a handful at once)
LISTEN_BACKLOG = 64

EPILOG = f"""\
exit status:
  {codes.OK}    the server was stopped (Ctrl-C or SIGTERM)
  {codes.USAGE}    bad input (scenario, --set, --host, --port in use) or the dashboard extra is missing:
       one line names it; nothing is served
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
    p.set_defaults(func=run)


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
    import logging

    from werkzeug.serving import make_server

    from ehservo.dashboard.application import create_app
    from ehservo.dashboard.model import Model

    model = Model(args.scenario, args.set)  # a bad scenario or --set: one line, nothing served
    # the port is taken before the warm-up run, so a port in use costs one line and no compile
    sock = listening_socket(host, port)
    try:
        print(f"ehservo dashboard: warming up {args.scenario} (compiling or loading its kernel) …", flush=True)
        app = create_app(model=model)
        server = make_server(host, port, app.server, threaded=True, fd=sock.fileno())
    finally:
        sock.close()  # the server holds its own duplicate of the socket
    logging.getLogger("werkzeug").setLevel(logging.WARNING)  # no line per request
    shown = f"[{host}]" if ":" in host else host
    if not ipaddress.ip_address("127.0.0.1" if host == "localhost" else host).is_loopback:
        print(f"ehservo: warning: serving on {host}: anyone who reaches this address can run simulations "
              "(the page has no login)", file=sys.stderr)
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
