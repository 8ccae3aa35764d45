"""Validation of ROS node parameters (given with ``-p name:=value`` or ``--params-file``), without rclpy.

The nodes declare their parameters with dynamic typing and check every value here, so a bad value gives one line
in the project's ConfigError form, e.g. ``"plant_sim parameters: key 'soc0': got nan, expected a number in
[0.3, 0.9]"``, and an integer where a float is expected (``-p t_end:=100``) is simply accepted.
"""
from __future__ import annotations

import math

from .errors import ConfigError

__all__ = ['NodeParamError', 'number', 'integer', 'string', 'boolean', 'choice']


class NodeParamError(ConfigError):
    """A bad node parameter: ``"<node> parameters: key '<name>': got <value>, expected <what>"``."""

    def __init__(self, node, key, got, expected):
        super().__init__(f'{node} parameters', key, got, expected)


def _rng(lo, hi, lo_open, hi_open):
    if hi == math.inf:
        return f"{'>' if lo_open else '>='} {lo:g}"
    if lo == -math.inf:
        return f"{'<' if hi_open else '<='} {hi:g}"
    return f"in {'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"


def number(node, key, value, lo=-math.inf, hi=math.inf, *, lo_open=False, hi_open=False, unit='',
           what=None) -> float:
    """A finite number (int or float, not bool) within the range; returns it as float."""
    expected = what or f'a finite number {_rng(lo, hi, lo_open, hi_open)}{" " + unit if unit else ""}'
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise NodeParamError(node, key, value, expected)
    v = float(value)
    ok = math.isfinite(v) and (v > lo if lo_open else v >= lo) and (v < hi if hi_open else v <= hi)
    if not ok:
        raise NodeParamError(node, key, value, expected)
    return v


def integer(node, key, value, lo=-(2 ** 63), hi=2 ** 63 - 1, what=None) -> int:
    """An integer (not bool, not a float) within [lo, hi]."""
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise NodeParamError(node, key, value, what or f'an integer in [{lo}, {hi}]')
    return int(value)


def string(node, key, value, what='a string') -> str:
    if not isinstance(value, str):
        raise NodeParamError(node, key, value, what)
    return value


def choice(node, key, value, choices) -> str:
    if not isinstance(value, str) or value not in choices:
        raise NodeParamError(node, key, value, 'one of ' + ', '.join(choices))
    return value


def boolean(node, key, value) -> bool:
    if not isinstance(value, bool):
        raise NodeParamError(node, key, value, 'true or false')
    return value
