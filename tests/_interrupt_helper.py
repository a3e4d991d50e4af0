"""Run ``fts-gym`` and signal this very process at a chosen moment of training (used by the interrupt tests).

Usage: ``python tests/_interrupt_helper.py MOMENT SIGNAL fts-gym-arguments...`` where
``MOMENT`` is ``checkpoint<K>`` (when the K-th checkpoint is about to be written, so
``checkpoint1`` is before the first checkpoint) or ``final`` (the final ``model.zip``
is written, its statistics and ``state.json`` not yet), and ``SIGNAL`` is ``SIGINT``
or ``SIGKILL``. Hooking the write functions makes the moment exact, where a timer
would race the training.
"""

from __future__ import annotations

import os
import signal
import sys
import time
from pathlib import Path
from typing import Any

import fts_gym.training.rundir as rundir
import fts_gym.training.session as session


def _signal_self(sig: int) -> None:
    os.kill(os.getpid(), sig)
    time.sleep(30)  # SIGINT raises KeyboardInterrupt here; SIGKILL never returns
    raise AssertionError("the signal did not stop the process")


def install(moment: str, sig: int) -> None:
    """Patch the write step named by ``moment`` to send ``sig`` to this process."""
    if moment.startswith("checkpoint"):
        target = int(moment.removeprefix("checkpoint"))
        calls = {"n": 0}
        original = session.save_checkpoint

        def hooked(*args: Any, **kwargs: Any) -> Any:
            calls["n"] += 1
            if calls["n"] == target:
                _signal_self(sig)
            return original(*args, **kwargs)

        session.save_checkpoint = hooked  # type: ignore[assignment]
    elif moment == "final":
        write = rundir.atomic_write_bytes

        def hooked_write(path: Any, data: bytes) -> Any:
            result = write(path, data)
            if Path(path).name == "model.zip" and Path(path).parent.name.startswith("seed_"):
                _signal_self(sig)
            return result

        rundir.atomic_write_bytes = hooked_write  # type: ignore[assignment]
    else:
        raise SystemExit(f"unknown moment {moment!r}")


if __name__ == "__main__":
    install(sys.argv[1], getattr(signal, sys.argv[2]))
    from fts_gym.cli import main

    sys.exit(main(sys.argv[3:]))
