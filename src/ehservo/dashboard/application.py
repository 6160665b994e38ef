"""The Dash application: the page of :mod:`ehservo.dashboard.layout` wired by :mod:`ehservo.dashboard.callbacks`."""

from __future__ import annotations

from collections.abc import Sequence

import dash

from ehservo.dashboard import callbacks, layout
from ehservo.dashboard.model import Model

__all__ = ["create_app"]


def create_app(scenario: str = "paper-nominal", sets: Sequence[str] = (), *, model: Model | None = None,
               warm: bool = True) -> dash.Dash:
    """The dashboard as a :class:`dash.Dash` app (serve it with ``app.run(...)``, in a notebook too).

    Parameters
    ----------
    scenario:
        The scenario shown first: a built-in name or a scenario TOML file.
    sets:
        ``key=value`` overrides of that scenario (like ``--set``).
    model:
        The server state to use (default: a new :class:`~ehservo.dashboard.model.Model`).
    warm:
        Run the scenario once now, so the first page view does not wait for the compiled kernel.

    Raises
    ------
    ConfigError
        For a bad scenario or override (one line naming it), before anything is served.
    """
    model = model if model is not None else Model(scenario, sets)
    if warm:
        model.warm()
    app = dash.Dash(__name__, title="ehservo dashboard", serve_locally=True, update_title=None)
    app.index_string = layout.INDEX
    app.layout = layout.page(model)
    callbacks.register(app, model)
    app.ehservo_model = model  # type: ignore[attr-defined]  # for notebooks and tests
    return app
