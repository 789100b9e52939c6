"""A callback run under its node's ``lock``: for state that callbacks of several groups (or an action's
goal threads) touch."""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any


def locked(method: Callable[..., Any]) -> Callable[..., Any]:
    """Decorate a node method so it runs holding ``self.lock`` (a ``threading.RLock``)."""
    @functools.wraps(method)
    def run(self: Any, *args: Any, **kwargs: Any) -> Any:
        with self.lock:
            return method(self, *args, **kwargs)
    return run
