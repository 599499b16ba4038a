"""Console output of the ``rev2dike`` command: progress bars (tqdm) and the logging set-up.

Progress bars: tqdm (rate and ETA) on stderr, quiet when stderr is not a terminal unless asked
(``REV2DIKE_PROGRESS=0`` hides them, ``=1`` forces them, e.g. in CI logs).

Logging: the package loggers ``rev2dike``, ``rev_sim``, ``surrogate`` and ``dike_fem`` (and their children, e.g.
``dike_fem.seepage``) are configured explicitly; the root logger is left alone, without handlers (third-party
INFO such as matplotlib's font cache stays out of the console). Console levels:

* default: warnings and errors, plus the records a module marks for the console with ``extra=CONSOLE`` (one line
  per result, e.g. one per factor of safety), printed bare (no time stamp) above any progress bar;
* ``-v``: every INFO record, time-stamped; ``-vv``: DEBUG; ``-q``: warnings and errors only.

Log files (``--log-file FILE``, and the ``log.txt`` a command writes into its output folder through
:func:`log_file`) get the full log down to DEBUG, whatever the console shows. Under MPI only rank 0 talks: ranks
> 0 print errors only and write no log file.
"""

from __future__ import annotations

import contextlib
import logging
import os
import sys
from pathlib import Path

from tqdm.auto import tqdm

PACKAGE_LOGGERS = ("rev2dike", "rev_sim", "surrogate", "dike_fem")
CONSOLE = {"console": True}      # ``log.info(msg, extra=CONSOLE)``: shown at the default verbosity too
FORMAT = "%(asctime)s %(levelname)s %(name)s: %(message)s"
DATEFMT = "%H:%M:%S"

_state = {"console_level": logging.INFO, "file_handlers": 0}


def progress(total: int | float | None = None, desc: str = "", unit: str = "it", **kw) -> tqdm:
    """A tqdm bar on stderr. ``REV2DIKE_PROGRESS=0`` hides it, ``=1`` forces it (e.g. in CI logs); hidden on MPI
    ranks > 0."""
    env = os.environ.get("REV2DIKE_PROGRESS")
    disable = (env == "0") or (env is None and not sys.stderr.isatty()) or mpi_rank() > 0
    return tqdm(total=total, desc=desc, unit=unit, disable=disable, dynamic_ncols=True,
                mininterval=0.5, file=sys.stderr, **kw)


def mpi_rank() -> int:
    """This process's MPI rank without initialising MPI: mpi4py's if it is already imported, else the launcher's
    environment (Open MPI, MPICH/Hydra, PMIx, MVAPICH), else 0."""
    mpi = sys.modules.get("mpi4py.MPI")
    if mpi is not None:
        try:
            return int(mpi.COMM_WORLD.rank)
        except Exception:  # noqa: BLE001 - MPI finalized or not usable: fall back to the environment
            pass
    for k in ("OMPI_COMM_WORLD_RANK", "PMIX_RANK", "PMI_RANK", "MV2_COMM_WORLD_RANK"):
        v = os.environ.get(k, "")
        if v.isdigit():
            return int(v)
    return 0


class _ConsoleFormatter(logging.Formatter):
    """Records marked ``console`` print bare at the default verbosity; the rest as ``LEVEL name: message``
    (time-stamped under -v)."""

    def __init__(self, stamped: bool):
        super().__init__(FORMAT if stamped else "%(levelname)s %(name)s: %(message)s", datefmt=DATEFMT)
        self.stamped = stamped

    def format(self, record: logging.LogRecord) -> str:
        if not self.stamped and getattr(record, "console", False) and record.levelno < logging.WARNING:
            return record.getMessage()
        return super().format(record)


class _ConsoleFilter(logging.Filter):
    def __init__(self, level: int, console_records: bool):
        super().__init__()
        self.level, self.console_records = level, console_records

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= self.level or (self.console_records and getattr(record, "console", False)
                                                and record.levelno >= logging.INFO)


class TqdmHandler(logging.StreamHandler):
    """Writes through ``tqdm.write`` (above any open bar) to the current ``sys.stderr``."""

    def __init__(self):
        super().__init__(sys.stderr)

    def emit(self, record: logging.LogRecord) -> None:
        try:
            tqdm.write(self.format(record), file=sys.stderr)
        except Exception:  # noqa: BLE001 - logging must never raise
            self.handleError(record)


def _file_handler(path: str | Path) -> logging.Handler:
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    h = logging.FileHandler(path, mode="w")
    h.setLevel(logging.DEBUG)
    h.setFormatter(logging.Formatter(FORMAT, datefmt="%Y-%m-%d " + DATEFMT))
    h._rev2dike = True   # noqa: SLF001 (ours: removed by the next setup_logging)
    return h


def _set_levels() -> None:
    lvl = logging.DEBUG if _state["file_handlers"] else _state["console_level"]
    for name in PACKAGE_LOGGERS:
        logging.getLogger(name).setLevel(lvl)


def setup_logging(verbose: int = 0, quiet: bool = False, log_file: str | Path | None = None) -> None:
    """Configure the package loggers (:data:`PACKAGE_LOGGERS`) for the command line; see the module docstring.
    Replaces the handlers a previous call installed; the root logger is not touched."""
    rank = mpi_rank()
    if rank > 0:
        level, marked = logging.ERROR, False
    elif quiet:
        level, marked = logging.WARNING, False
    elif verbose <= 0:
        level, marked = logging.WARNING, True
    else:
        level, marked = (logging.INFO if verbose == 1 else logging.DEBUG), False
    console = TqdmHandler()
    console.setLevel(logging.DEBUG)
    console.addFilter(_ConsoleFilter(level, marked))
    console.setFormatter(_ConsoleFormatter(stamped=verbose > 0))
    console._rev2dike = True   # noqa: SLF001
    handlers = [console]
    if log_file and rank == 0:
        handlers.append(_file_handler(log_file))
    _state["console_level"] = logging.INFO if marked else level
    _state["file_handlers"] = sum(1 for h in handlers if isinstance(h, logging.FileHandler))
    for name in PACKAGE_LOGGERS:
        lg = logging.getLogger(name)
        for h in list(lg.handlers):
            if getattr(h, "_rev2dike", False):
                lg.removeHandler(h)
                if isinstance(h, logging.FileHandler):
                    h.close()
        for h in handlers:
            lg.addHandler(h)
        # (propagation stays on: the command line leaves the root logger without handlers, so nothing prints
        # twice, and pytest's caplog, a handler on the root logger, still sees the records)
    _set_levels()


@contextlib.contextmanager
def log_file(path: str | Path):
    """Also write the full log (DEBUG) of the package loggers to ``path`` while inside the block (rank 0 only;
    e.g. ``<out>/log.txt`` of ``rev2dike dike analyze``). Meant for the command line, after :func:`setup_logging`
    (without it the DEBUG records also reach the root logger's handlers); the levels are restored on exit."""
    if mpi_rank() > 0:
        yield None
        return
    h = _file_handler(path)
    before = {name: logging.getLogger(name).level for name in PACKAGE_LOGGERS}
    for name in PACKAGE_LOGGERS:
        logging.getLogger(name).addHandler(h)
        logging.getLogger(name).setLevel(logging.DEBUG)
    _state["file_handlers"] += 1
    try:
        yield Path(path)
    finally:
        for name in PACKAGE_LOGGERS:
            logging.getLogger(name).removeHandler(h)
            logging.getLogger(name).setLevel(before[name])
        h.close()
        _state["file_handlers"] -= 1
