"""Node loggers in ROS's console format: ``[INFO] [1700000000.123456] [/ns/node]: message``."""
from __future__ import annotations

import logging
import sys
import time

_LEVELS = {"debug": logging.DEBUG, "info": logging.INFO, "warn": logging.WARNING, "warning": logging.WARNING,
           "error": logging.ERROR, "fatal": logging.CRITICAL}


class _RosFormatter(logging.Formatter):
    _names = {logging.WARNING: "WARN", logging.CRITICAL: "FATAL"}

    def format(self, record: logging.LogRecord) -> str:
        level = self._names.get(record.levelno, record.levelname)
        return f"[{level}] [{time.time():.6f}] [{record.name.removeprefix('quattro.node.')}]: {record.getMessage()}"


def node_logger(fqn: str, level: str | None = None) -> logging.Logger:
    """A logger named after the node, printing to stderr; ``level`` from ``--log-level``."""
    logger = logging.getLogger("quattro.node." + fqn.lstrip("/").replace("/", "."))
    if not logger.handlers:
        handler = logging.StreamHandler(sys.stderr)
        handler.setFormatter(_RosFormatter())
        logger.addHandler(handler)
        logger.propagate = False
    if level is not None and level not in _LEVELS:
        raise ValueError(f"--log-level {level!r}: expected one of {sorted(_LEVELS)}")
    logger.setLevel(_LEVELS.get(level or "info"))
    return logger
