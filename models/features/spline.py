"""Quintic least-squares splines on fixed knots, the smoother of the vibration chain.

The fit solves the banded normal equations B^T B c = B^T y of the B-spline design matrix B (six
nonzeros per row for a quintic) by a banded Cholesky factorisation, so a fit on thousands of points costs
a few small banded operations; :mod:`models.features.welch` caches the factor of the global fit.

References
----------
Xu et al. (2025), Lubricants 13, 383, section 4.2 (quintic spline smoothing of the PSD).
de Boor, C. (1978). A Practical Guide to Splines. Springer (B-splines, least-squares approximation).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.interpolate import BSpline
from scipy.linalg import cho_solve_banded, cholesky_banded

#: Degree of the spline (quintic).
DEGREE = 5


@dataclass(frozen=True, eq=False)
class SplineFit:
    """A fitted spline: its full knot vector, coefficients and values at the fitted points."""

    knots: NDArray[np.float64]
    coef: NDArray[np.float64]
    values: NDArray[np.float64]


def normal_equations(
    rows: NDArray[np.float64], first: NDArray[np.intp], y: NDArray[np.float64] | None, n_coef: int
) -> tuple[NDArray[np.float64], NDArray[np.float64] | None]:
    """Banded B^T B (upper form for cholesky_banded) and B^T y from the 6 nonzeros of each row."""
    ab = np.zeros((DEGREE + 1, n_coef))
    for d in range(DEGREE + 1):
        band = np.zeros(n_coef)
        for a in range(DEGREE + 1 - d):
            band += np.bincount(first + a, rows[:, a] * rows[:, a + d], minlength=n_coef)
        ab[DEGREE - d, d:] = band[: n_coef - d]
    rhs = None
    if y is not None:
        index = (first[:, None] + np.arange(DEGREE + 1)).ravel()
        rhs = np.asarray(np.bincount(index, (rows * y[:, None]).ravel(), n_coef), dtype=float)
    return ab, rhs


def design_rows(
    x: NDArray[np.float64], knots: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.intp]]:
    """The nonzeros of each row of the design matrix at ``x`` and the index of the first."""
    matrix = BSpline.design_matrix(x, knots, DEGREE)
    return matrix.data.reshape(-1, DEGREE + 1), matrix.indices[:: DEGREE + 1].astype(np.intp)


def evaluate_spline(
    rows: NDArray[np.float64], first: NDArray[np.intp], coef: NDArray[np.float64]
) -> NDArray[np.float64]:
    """The spline of coefficients ``coef`` at the points whose design rows are ``rows``."""
    return np.asarray(np.einsum("ij,ij->i", rows, coef[first[:, None] + np.arange(DEGREE + 1)]), dtype=float)


def lsq_quintic(x: NDArray[np.float64], y: NDArray[np.float64], interior: NDArray[np.float64]) -> SplineFit:
    """Quintic least-squares spline through (x, y) with clamped ends and the given interior knots."""
    knots = np.concatenate([np.full(DEGREE + 1, x[0]), interior, np.full(DEGREE + 1, x[-1])])
    rows, first = design_rows(x, knots)
    n_coef = knots.size - DEGREE - 1
    ab, rhs = normal_equations(rows, first, y, n_coef)
    coef = cho_solve_banded((cholesky_banded(ab), False), rhs)
    return SplineFit(knots, coef, evaluate_spline(rows, first, coef))
