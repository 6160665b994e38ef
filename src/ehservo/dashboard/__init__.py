"""An interactive design dashboard in the browser (Dash): turn a gain, see the response move.

``ehservo dashboard [SCENARIO]`` serves it on 127.0.0.1; in a notebook::

    from ehservo.dashboard import app
    app("paper-nominal").run(jupyter_mode="inline")

Needs the ``dashboard`` extra (``pip install 'ehservo[dashboard]'``). The simulation-free
logic imports without dash: the server's state :mod:`ehservo.dashboard.model` (runs and their
cache, Monte Carlo jobs), built from :mod:`~ehservo.dashboard.controls` (the panel from the
parameter metadata, page values to overrides), :mod:`~ehservo.dashboard.choices` (the
controller, sensing and estimator menus), :mod:`~ehservo.dashboard.settings` (what the page
set, as ``--set`` lines), :mod:`~ehservo.dashboard.runs` (a run as shown, and its exports),
:mod:`~ehservo.dashboard.montecarlo` and :mod:`~ehservo.dashboard.security` (what the untrusted
page may ask). The page is :mod:`~ehservo.dashboard.layout`, its behaviour
:mod:`~ehservo.dashboard.callbacks`, its plots :mod:`~ehservo.dashboard.figures`.
See docs/dashboard.md.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from ehservo.errors import EhservoError

__all__ = ["app", "require_dash"]


def require_dash() -> None:
    """Raise a one-line error naming the extra to install when dash or tomli-w is missing."""
    import importlib.util

    missing = [m for m in ("dash", "tomli_w") if importlib.util.find_spec(m) is None]
    if missing:
        raise EhservoError(f"the dashboard needs {', '.join(missing)}: pip install 'ehservo[dashboard]'")


def app(scenario: str = "paper-nominal", sets: Sequence[str] = (), **kwargs: Any) -> Any:
    """The dashboard as a Dash app for ``scenario`` (with ``--set``-style ``sets``); ``.run(...)`` serves it.

    Keyword arguments go to :func:`ehservo.dashboard.application.create_app`.
    """
    require_dash()
    from ehservo.dashboard.application import create_app

    return create_app(scenario, sets, **kwargs)
