"""The Dash application: the page of :mod:`ehservo.dashboard.layout` wired by :mod:`ehservo.dashboard.callbacks`."""

from __future__ import annotations

from collections.abc import Iterable, Sequence

import dash

from ehservo.dashboard import callbacks, layout
from ehservo.dashboard.model import Model
from ehservo.dashboard.security import Policy, allowed_hosts, install_guard

__all__ = ["create_app"]


def create_app(scenario: str = "paper-nominal", sets: Sequence[str] = (), *, model: Model | None = None,
               warm: bool = True, policy: Policy | None = None, host: str = "127.0.0.1",
               allow_hosts: Iterable[str] = ()) -> dash.Dash:
    """The dashboard as a :class:`dash.Dash` app (serve it with ``app.run(...)``, in a notebook too).

    Parameters
    ----------
    scenario:
        The scenario shown first: a built-in name or a scenario TOML file.
    sets:
        ``key=value`` overrides of that scenario (like ``--set``).
    model:
        The server state to use (default: a new :class:`~ehservo.dashboard.model.Model` with ``policy``).
    warm:
        Run the scenario once now, so the first page view does not wait for the compiled kernel.
    policy:
        What the page may choose and the work limits (default: registered names and metadata
        keys only, the default limits); ignored when ``model`` is given (it has its own).
    host, allow_hosts:
        The address the app is served on and further names it may be reached by: every
        request whose ``Host`` header names anything else (or whose ``Origin`` is another
        site) is refused with 403 (docs/dashboard.md, "Security model").

    Raises
    ------
    ConfigError
        For a bad scenario or override (one line naming it), before anything is served.
    """
    model = model if model is not None else Model(scenario, sets, policy=policy)
    hosts = allowed_hosts(host, allow_hosts)
    if warm:
        model.warm()
    app = dash.Dash(__name__, title="ehservo dashboard", serve_locally=True, update_title=None)
    install_guard(app.server, hosts)
    app.index_string = layout.INDEX
    app.layout = layout.page(model)
    callbacks.register(app, model)
    app.ehservo_model = model  # type: ignore[attr-defined]  # for notebooks and tests
    return app
