"""Bilinear lookup on regular grids stored flat in one float64 array (row-major [i_y, i_x]).

Out-of-range policy: the point is clamped to the grid edge and the returned flag says so
(bit 1: y axis clamped, bit 2: x axis clamped). Callers count the flags and report them.
"""

from __future__ import annotations

from numba import njit


@njit(cache=True)
def _axis(value: float, start: float, step: float, n: int):
    pos = (value - start) / step
    clamped = 0
    if pos < 0.0:
        pos = 0.0
        clamped = 1
    elif pos > n - 1:
        pos = n - 1.0
        clamped = 1
    i = int(pos)
    if i >= n - 1:
        i = n - 2
    return i, pos - i, clamped


@njit(cache=True)
def axis(value: float, start: float, step: float, n: int):
    """(cell index, fraction within the cell, clamped 0/1) of `value` on a regular axis."""
    return _axis(value, start, step, n)


@njit(cache=True)
def interp2(tab, offset: int, y: float, y0: float, dy: float, ny: int, x: float, x0: float, dx: float,
            nx: int):
    """Value at (y, x) of the ny x nx grid starting at tab[offset]; returns (value, clamp_flags)."""
    iy, fy, cy = _axis(y, y0, dy, ny)
    return interp2_row(tab, offset, iy, fy, cy, x, x0, dx, nx)


@njit(cache=True)
def interp2_row(tab, offset: int, iy: int, fy: float, cy: int, x: float, x0: float, dx: float, nx: int):
    """`interp2` with the y axis already located (`axis`): for many x at one y (same arithmetic)."""
    ix, fx, cx = _axis(x, x0, dx, nx)
    return _blend(tab, offset + iy * nx + ix, nx, fx, fy), cy + 2 * cx


@njit(cache=True)
def interp2_three(tab, off_a: int, off_b: int, off_c: int, y: float, y0: float, dy: float, ny: int, x: float,
                  x0: float, dx: float, nx: int):
    """Three tables on the same grid at one point: (a, b, c, clamp_flags); the axes are located once."""
    iy, fy, cy = _axis(y, y0, dy, ny)
    ix, fx, cx = _axis(x, x0, dx, nx)
    rel = iy * nx + ix
    out_a = _blend(tab, off_a + rel, nx, fx, fy)
    out_b = _blend(tab, off_b + rel, nx, fx, fy)
    out_c = _blend(tab, off_c + rel, nx, fx, fy)
    return out_a, out_b, out_c, cy + 2 * cx


@njit(cache=True)
def _blend(tab, base: int, nx: int, fx: float, fy: float) -> float:
    top = tab[base] + (tab[base + 1] - tab[base]) * fx
    bottom = tab[base + nx] + (tab[base + nx + 1] - tab[base + nx]) * fx
    return top + (bottom - top) * fy
