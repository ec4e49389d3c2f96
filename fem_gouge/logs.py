"""Quiet FEniCSx just-in-time compilation on stderr.

When dolfinx compiles a form, FFCx builds a C extension through cffi and setuptools' distutils,
which logs every step ("running build_ext", "building 'libffcx_forms_...' extension", the gcc
command lines) at INFO on the *root* logger and sets the root logger's level to INFO on each
build; `import ffcx` has already given the root logger a stderr handler (logging.basicConfig()).
So a first run in an empty cache prints dozens of INFO:root: lines.  quiet_jit_logs(False) drops
records below WARNING logged on the root logger and on the ffcx, UFL and dolfinx loggers,
whatever level the build sets; warnings and errors still show.  quiet_jit_logs(True) takes the
filter away again (the JIT's own logging, as without this module).

    from fem_gouge.logs import quiet_jit_logs
    quiet_jit_logs(verbose=args.verbose)       # once, before anything compiles
"""
from __future__ import annotations

import logging

JIT_LOGGERS = ("", "ffcx", "UFL", "ufl", "dolfinx")   # "": the root logger (distutils' log)


class _BelowWarning(logging.Filter):
    """Drops records below WARNING."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.WARNING


_FILTER = _BelowWarning()


def quiet_jit_logs(verbose: bool = False) -> None:
    """Silence the INFO/DEBUG log lines of FFCx's JIT compilation (verbose False) or let them
    through (verbose True).  Idempotent; call it in every process that may compile forms (the
    sweep's worker processes do)."""
    for name in JIT_LOGGERS:
        logger = logging.getLogger(name)
        logger.removeFilter(_FILTER)
        if not verbose:
            logger.addFilter(_FILTER)
