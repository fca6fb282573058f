# Copyright 2026 The infopath_ros authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
The environment model: truncated-Gaussian basis, sensory function and the region.

Implements SPEC.md §1: ``phi(q) = K(q)^T a`` with the basis (2.28) and the convex
environment ``Q``. Positions are in metres in the ENU world frame (x east, y north).

The basis schema. A scenario's ``environment.basis`` (a grid of centres over the
region's box, ``sigma``, ``rho_trunc``) and the nodes' basis parameters (``region``,
``basis_grid``, ``basis_sigma``, ``basis_rho_trunc``) describe the same basis:
:data:`BASIS_SCHEMA` lists the parameters with their scenario keys, defaults and
limits, :func:`basis_to_params` writes them from a basis, :func:`basis_from_params` builds
the basis back from them. The values are checked once where they enter, by one check
per entry point, both with the limits defined here:

* a scenario file: ``core.scenario.load_scenario`` (its typed readers; the error names
  the scenario key, e.g. ``environment.basis.sigma``, and the value);
* node parameters (a params file, ``--ros-args -p``): each node's declared parameters,
  the schema's ``lo``/``hi``/``check`` (``nodes.basis.BASIS_PARAMS``; the error names the
  node's parameter).

:class:`TruncatedGaussianBasis` itself checks only the shape of its centres: it is built
from values one of the two has checked.
"""

from dataclasses import dataclass

import numpy as np

from .errors import ConfigError

# Size limits of the basis. Decision (SPEC is silent): a value beyond them is a typo, not
# an experiment, and would exhaust memory or time before anything runs. Each robot's
# adaptation keeps an m x m matrix and solves with it every step, so m = MAX_BASIS_SIDE^2
# = 1024 (8 MB per robot). Lengths (sigma, rho_trunc) stay where their squares are normal
# floats (a smaller sigma divides the Gaussian's exponent by 0).
MAX_BASIS_SIDE = 32
MIN_LENGTH, MAX_LENGTH = 1e-9, 1e6


@dataclass(frozen=True)
class Region:
    """
    A convex polygon ``Q`` (vertices counter-clockwise, metres, ENU).

    Parameters
    ----------
    vertices : (k, 2) array_like
        Polygon corners. They are stored counter-clockwise; a clockwise input is
        reversed. At least three corners, non-zero area, strictly convex or with
        collinear corners only.

    """

    vertices: np.ndarray

    def __post_init__(self):
        v = np.asarray(self.vertices, dtype=float)
        if v.ndim != 2 or v.shape[1] != 2 or v.shape[0] < 3:
            raise ConfigError('environment.region', self.vertices,
                              'a region needs at least 3 [x, y] corners')
        if not np.all(np.isfinite(v)):
            raise ConfigError('environment.region', self.vertices, 'corners must be finite')
        area2 = _signed_area2(v)
        if abs(area2) < 1e-12:
            raise ConfigError('environment.region', self.vertices, 'the region has no area')
        if area2 < 0:
            v = v[::-1].copy()
        e = np.roll(v, -1, axis=0) - v
        cross = e[:, 0] * np.roll(e, -1, axis=0)[:, 1] - e[:, 1] * np.roll(e, -1, axis=0)[:, 0]
        if np.any(cross < -1e-12 * np.max(np.abs(e)) ** 2):
            raise ConfigError('environment.region', self.vertices, 'the region must be convex')
        v.setflags(write=False)
        object.__setattr__(self, 'vertices', v)

    @classmethod
    def unit_square(cls):
        """Return the unit square [0, 1]^2, the thesis's environment."""
        return cls(np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]]))

    @property
    def area(self):
        """Area of the polygon [m^2]."""
        return 0.5 * _signed_area2(self.vertices)

    @property
    def bounds(self):
        """Return ``(xmin, ymin, xmax, ymax)`` of the polygon [m]."""
        lo = self.vertices.min(axis=0)
        hi = self.vertices.max(axis=0)
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])

    def halfplanes(self):
        """
        Return the region as ``A q <= b``.

        Returns
        -------
        A : (k, 2) ndarray
            Outward unit normals of the edges.
        b : (k,) ndarray
            Offsets, so that ``A @ q <= b`` for every ``q`` inside.

        """
        # Computed once: the simulator projects the waypoints several times a step.
        cached = self.__dict__.get('_halfplanes')
        if cached is None:
            v = self.vertices
            e = np.roll(v, -1, axis=0) - v
            n = np.column_stack([e[:, 1], -e[:, 0]])
            n /= np.linalg.norm(n, axis=1, keepdims=True)
            b = np.einsum('ij,ij->i', n, v)
            n.setflags(write=False)
            b.setflags(write=False)
            cached = (n, b)
            object.__setattr__(self, '_halfplanes', cached)
        return cached

    def contains(self, points, *, tol=1e-12):
        """Return a boolean mask of the ``(n, 2)`` points inside the region (boundary in)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        a, b = self.halfplanes()
        return np.all(p @ a.T <= b + tol, axis=1)

    def project(self, points):
        """
        Return the closest points of the region to ``points`` (identity inside).

        Waypoints are kept in ``Q``: the control law moves a waypoint towards the
        centroid of its cell, which lies in ``Q`` because ``Q`` is convex, so the
        projection only acts against round-off and against the path-length term.
        """
        p = np.array(points, dtype=float).reshape(-1, 2)
        a, b = self.halfplanes()
        for _ in range(len(b) + 1):
            viol = p @ a.T - b
            worst = np.argmax(viol, axis=1)
            out = viol[np.arange(len(p)), worst] > 0
            if not out.any():
                break
            p[out] -= viol[out, worst[out], None] * a[worst[out]]
        # A point outside a corner needs the corner itself: clip to the nearest vertex
        # wherever the half-plane pass still leaves it outside.
        bad = ~self.contains(p, tol=1e-9)
        if bad.any():
            d = np.linalg.norm(p[bad, None, :] - self.vertices[None], axis=2)
            p[bad] = self.vertices[np.argmin(d, axis=1)]
        return p


def _signed_area2(v):
    x, y = v[:, 0], v[:, 1]
    return float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


@dataclass(frozen=True)
class TruncatedGaussianBasis:
    """
    The basis ``K(q)`` of SPEC §1, equation (2.28).

    ``G_j(q) = exp(-||q - mu_j||^2 / (2 sigma^2)) * norm``, with
    ``norm = 1 / (2 pi sigma^2)`` (the 2-D Gaussian's constant, SPEC §1's named
    choice), and ``K_j = G_j - G_trunc`` inside ``||q - mu_j|| < rho_trunc``, else 0.

    Parameters
    ----------
    centres : (m, 2) array_like
        Centres ``mu_j`` [m], in index order (index ``j`` here is ``j + 1`` in the
        scenario files, which are 1-based like the thesis).
    sigma : float
        Width [m].
    rho_trunc : float
        Truncation radius [m].
    shape : tuple of int, optional
        ``(nx, ny)`` of the grid the centres lie on (:meth:`grid`), None for centres
        given one by one. The nodes' parameters describe a grid basis only.

    ``sigma`` and ``rho_trunc`` are not checked here: they are checked where they enter
    (the module docstring), within ``[MIN_LENGTH, MAX_LENGTH]``.

    """

    centres: np.ndarray
    sigma: float
    rho_trunc: float
    shape: tuple = None

    def __post_init__(self):
        c = np.asarray(self.centres, dtype=float)
        if c.ndim != 2 or c.shape[1] != 2 or len(c) == 0:
            raise ConfigError('environment.basis.centres', self.centres,
                              'need a non-empty list of [x, y]')
        if self.shape is not None:
            if len(self.shape) != 2 or int(self.shape[0]) * int(self.shape[1]) != len(c):
                raise ConfigError('environment.basis.grid', list(self.shape),
                                  f'must be [nx, ny] of the {len(c)} centres')
            object.__setattr__(self, 'shape', (int(self.shape[0]), int(self.shape[1])))
        c.setflags(write=False)
        object.__setattr__(self, 'centres', c)
        object.__setattr__(self, 'sigma', float(self.sigma))
        object.__setattr__(self, 'rho_trunc', float(self.rho_trunc))

    @classmethod
    def grid(cls, region, shape, sigma, rho_trunc):
        """
        Return the thesis's basis: one centre in the middle of each square of a grid.

        Index 1 (0 here) is the bottom-left square (smallest x and y); the index runs
        along x first, then row by row upwards in y. This is the package's fixed
        convention for the 1-based indices of scenario files (SPEC §9 leaves the
        corner open).

        Parameters
        ----------
        region : Region
            Its bounding box is divided into ``shape = (nx, ny)`` squares.
        shape : tuple of int
            ``(nx, ny)``.
        sigma, rho_trunc : float
            As in the class.

        """
        nx, ny = int(shape[0]), int(shape[1])
        xmin, ymin, xmax, ymax = region.bounds
        xs = xmin + (np.arange(nx) + 0.5) * (xmax - xmin) / nx
        ys = ymin + (np.arange(ny) + 0.5) * (ymax - ymin) / ny
        gx, gy = np.meshgrid(xs, ys)          # rows are y, so ravel runs along x first
        return cls(np.column_stack([gx.ravel(), gy.ravel()]), sigma, rho_trunc, (nx, ny))

    @property
    def size(self):
        """Number of basis functions ``m``."""
        return len(self.centres)

    @property
    def norm(self):
        """The Gaussian's normalising constant ``1 / (2 pi sigma^2)``."""
        return 1.0 / (2.0 * np.pi * self.sigma ** 2)

    @property
    def g_trunc(self):
        """``G_trunc``, the Gaussian's value at the truncation radius."""
        return self.norm * np.exp(-self.rho_trunc ** 2 / (2 * self.sigma ** 2))

    def evaluate(self, points):
        """
        Evaluate ``K`` at points.

        Parameters
        ----------
        points : (n, 2) array_like
            Positions [m, ENU].

        Returns
        -------
        (n, m) ndarray
            ``K(q)`` for each point, every entry ``>= 0``.

        """
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        d2 = ((p[:, None, :] - self.centres[None, :, :]) ** 2).sum(axis=2)
        k = self.norm * np.exp(-d2 / (2 * self.sigma ** 2)) - self.g_trunc
        k[d2 >= self.rho_trunc ** 2] = 0.0
        return np.maximum(k, 0.0)

    def evaluate_sparse(self, points):
        """
        Evaluate ``K`` at many points, keeping only the non-zero entries.

        The basis is truncated, so most entries are zero on a fine grid; the cell
        integrals work on the non-zeros only.

        Returns
        -------
        rows, cols : (nnz,) int ndarray
            Point index and basis index of each non-zero.
        values : (nnz,) ndarray
            ``K_cols(points[rows]) > 0``.

        """
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        rows, cols, vals = [], [], []
        r2 = self.rho_trunc ** 2
        for j, mu in enumerate(self.centres):
            d2 = ((p - mu) ** 2).sum(axis=1)
            idx = np.flatnonzero(d2 < r2)
            v = self.norm * np.exp(-d2[idx] / (2 * self.sigma ** 2)) - self.g_trunc
            keep = v > 0
            rows.append(idx[keep])
            cols.append(np.full(int(keep.sum()), j))
            vals.append(v[keep])
        return (np.concatenate(rows).astype(np.int64), np.concatenate(cols).astype(np.int64),
                np.concatenate(vals))


def _region_reason(v):
    """Refuse a flat region list that is not x, y pairs (the corners are Region's)."""
    if len(v) % 2:
        return f'region: expected x, y pairs (an even number of entries), got {len(v)}'
    return None


def _grid_reason(v):
    """Refuse a basis grid that is not ``[nx, ny]`` in ``1..MAX_BASIS_SIDE``."""
    if len(v) != 2 or min(v) < 1:
        return f'expected [nx, ny] >= 1, got {list(v)}'
    if max(v) > MAX_BASIS_SIDE:
        return f'expected [nx, ny] <= {MAX_BASIS_SIDE} each (the scenario limit), got {list(v)}'
    return None


@dataclass(frozen=True)
class BasisParam:
    """
    One parameter of the basis schema (module docstring), as plain data.

    Attributes
    ----------
    name : str
        The node parameter, e.g. ``basis_sigma``.
    key : str
        The scenario key it corresponds to, e.g. ``environment.basis.sigma``.
    default : list or float
        The node's default; its type is the parameter's (floats given as floats).
    description : str
        With the unit and the equation.
    lo, hi : float, optional
        Inclusive range of a number.
    check : callable, optional
        ``check(value) -> str or None``: a reason to refuse the value, or None.

    """

    name: str
    key: str
    default: object
    description: str
    lo: object = None
    hi: object = None
    check: object = None


#: The basis parameters of the nodes that evaluate ``K`` (SPEC §1, (2.28)).
BASIS_SCHEMA = (
    BasisParam('region', 'environment.region', [0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0, 1.0],
               'Convex region, vertices counter-clockwise x0, y0, x1, y1, ... [m, ENU map]',
               check=_region_reason),
    BasisParam('basis_grid', 'environment.basis.grid', [5, 5], 'Basis centres per side '
               f'(nx, ny) of the region box, 1..{MAX_BASIS_SIDE} each', check=_grid_reason),
    BasisParam('basis_sigma', 'environment.basis.sigma', 0.4,
               'Width of the truncated Gaussians [m] (2.28)', lo=MIN_LENGTH, hi=MAX_LENGTH),
    BasisParam('basis_rho_trunc', 'environment.basis.rho_trunc', 0.2,
               'Truncation radius of the basis [m] (2.28)', lo=MIN_LENGTH, hi=MAX_LENGTH),
)


def basis_to_params(region, basis):
    """
    Return the node parameters (:data:`BASIS_SCHEMA`) of a region and its grid basis.

    Raises
    ------
    ConfigError
        A basis whose centres are not a grid (``basis.shape`` None): the nodes' parameters
        describe a grid only.

    """
    if basis.shape is None:
        raise ConfigError('environment.basis', basis.size,
                          'the nodes take a grid basis (TruncatedGaussianBasis.grid) only')
    return {'region': [float(x) for x in np.asarray(region.vertices, dtype=float).ravel()],
            'basis_grid': [int(g) for g in basis.shape],
            'basis_sigma': float(basis.sigma),
            'basis_rho_trunc': float(basis.rho_trunc)}


def basis_from_params(region, basis_grid, basis_sigma, basis_rho_trunc):
    """
    Return ``(Region, TruncatedGaussianBasis)`` from the node parameters of the schema.

    ``region`` is the flat ``x0, y0, x1, y1, ...`` list; the values are the checked ones
    of :data:`BASIS_SCHEMA` (module docstring). :func:`basis_to_params` is the inverse.
    """
    reg = Region(np.asarray(region, dtype=float).reshape(-1, 2))
    return reg, TruncatedGaussianBasis.grid(reg, list(basis_grid), basis_sigma,
                                            basis_rho_trunc)


def weights_from_mapping(mapping, m, *, key='environment.weights'):
    """
    Turn a 1-based ``{index: value}`` mapping into the parameter vector ``a``.

    Parameters
    ----------
    mapping : dict
        1-based basis index -> ``a(j) >= 0``; missing indices are 0.
    m : int
        Number of basis functions.

    Returns
    -------
    (m,) ndarray

    """
    if not isinstance(mapping, dict):
        raise ConfigError(key, mapping, 'must be a mapping {1-based index: value}')
    a = np.zeros(m)
    for k, v in mapping.items():
        if isinstance(k, bool) or not isinstance(k, (int, np.integer)):
            raise ConfigError(f'{key}.{k}', k, 'basis indices must be integers')
        if not 1 <= k <= m:
            raise ConfigError(f'{key}.{k}', k, f'basis index must be in 1..{m}')
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            raise ConfigError(f'{key}.{k}', v, 'weight must be a finite number')
        if v < 0:
            raise ConfigError(f'{key}.{k}', v, 'weights must be >= 0 (Assumption 1)')
        a[k - 1] = float(v)
    return a
