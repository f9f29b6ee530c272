"""``looking bench``: benchmarks that print JSON; :func:`machine` says where they ran."""

from __future__ import annotations

from looking.machine import machine

__all__ = ["machine"]
