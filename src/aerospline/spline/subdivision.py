"""Subdivision of a spline piece at an arc length (Sec. 6.3, App. D) and its error.

A piece r(tau) on knots t is cut at arc length s_cut into two pieces on the *same* knot vector
(same degree, same number of control points), so every subdivided piece can go down the same
fixed-size message and share the parameter range of Sec. 6.3.

Two modes, both linear in the original curve's samples, so each is one precomputed matrix
(:func:`subdivision_operator`) applied inside one compiled kernel:

* ``SubdivisionMode.PAPER`` — App. D exactly: 12 samples per part at equally spaced original
  parameters (0..tau_cut, tau_cut..tau_max), interpolated at the new parameters
  [0, 0.3408, 0.872, 1.605, 2.5, 3.5, 4.5, 5.5, 6.395, 7.128, 7.6585, 8] (the maxima of the
  basis functions, Fig. A.1): P' = (N')^-1 Q (Eq. D.4). Position only, so heading and bank jump
  at the junction.
* ``SubdivisionMode.SMOOTH`` (default; beyond the paper) — each new piece's first and last three
  control points come from the original's position, first and second derivative at the part's
  ends (rescaled to the new parameter speed), which makes position, heading and curvature (so
  bank) continuous across the cut by construction; the interior control points are the least
  squares fit to 16 interior samples (2 per span; 12 to 64 samples change the error by under
  1 %), each assigned the new parameter proportional to its original one.

Sampling: ``Sampling.PARAMETER`` (samples equally spaced in the original parameter, the
paper's choice) or ``Sampling.ARC_LENGTH`` (equally spaced in arc length, the new parameter
proportional to arc length). PARAMETER is the default: on planner-like pieces it is as accurate
or more accurate in both modes (the affine re-parameterisation keeps the original's polynomial
structure, which the new quartic reproduces well, whereas the arc-length map adds the
non-polynomial tau(s)), and it needs no Newton inversion per sample, so a cut stays a
microsecond kernel. Measured on 24 fitted 1.2 km pieces with 150 m turns, 5 cuts each (120
cuts): max / median deviation SMOOTH+PARAMETER 1.58 / 0.19 m, SMOOTH+ARC_LENGTH 3.52 / 0.34 m,
PAPER+PARAMETER 4.63 / 0.78 m with heading jumps up to 6.7 deg and bank jumps up to 6.2 deg
(SMOOTH: 0 to 1e-12), PAPER+ARC_LENGTH 4.71 / 0.84 m.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from aerospline.errors import InputError
from aerospline.spline import _subdivide_kernels as _sk
from aerospline.spline import arclength as _arc
from aerospline.spline import basis as _basis
from aerospline.spline.knots import _knots
from aerospline.spline.trajectory import SplinePiece
from aerospline.units import G_MPS2, wrap_pi

#: The interpolation parameters of App. D for 12 quartic points on [0, 8] (the paper's values).
APP_D_PARAMS = np.array([0.0, 0.3408, 0.872, 1.605, 2.5, 3.5, 4.5, 5.5, 6.395, 7.128, 7.6585,
                         8.0])
APP_D_PARAMS.setflags(write=False)

#: Interior samples per part fitted by least squares in SMOOTH mode.
SMOOTH_SAMPLES = 16

#: Airspeed used to turn a curvature jump into a bank jump when none is given, m/s.
DEFAULT_SPEED_MPS = 22.0


class SubdivisionMode(enum.Enum):
    """How the two new pieces are computed."""

    PAPER = "paper"  # App. D: interpolate 12 samples at the basis maxima
    SMOOTH = "smooth"  # C2 end constraints + least squares on more samples


class Sampling(enum.Enum):
    """Where the original curve is sampled, and which new parameter each sample gets."""

    PARAMETER = "parameter"  # equally spaced in the original parameter (the paper)
    ARC_LENGTH = "arc_length"  # equally spaced in arc length


DEFAULT_MODE = SubdivisionMode.SMOOTH
DEFAULT_SAMPLING = Sampling.PARAMETER


# -- operators (precomputed once per knot vector) ------------------------------------------------
def interpolation_params(knots, degree: int) -> np.ndarray:
    """Parameters where each basis function peaks (App. D, Fig. A.1).

    For the paper's knot vector (12 points, quartic) these are the paper's rounded values
    :data:`APP_D_PARAMS`; for other clamped knots they are computed (the argmax of each basis
    function by golden-section search on its support).

    >>> interpolation_params(np.array(_knots(4, 12)), 4)[:3].tolist()
    [0.0, 0.3408, 0.872]
    """
    t = np.asarray(knots, dtype=float)
    return _interpolation_params(t.tobytes(), int(degree)).copy()


@lru_cache(maxsize=32)
def _interpolation_params(knots_bytes: bytes, degree: int) -> np.ndarray:
    t = np.frombuffer(knots_bytes)
    n_ctrl = t.size - degree - 1
    if degree == 4 and n_ctrl == 12 and np.array_equal(t, _knots(4, 12)):
        return APP_D_PARAMS
    out = np.empty(n_ctrl)
    g = 0.6180339887498949
    for m in range(n_ctrl):
        lo, hi = float(t[m]), float(t[m + degree + 1])
        if m == 0 or m == n_ctrl - 1:
            out[m] = lo if m == 0 else hi
            continue

        def f(x, m=m):
            return _basis.design_matrix(np.array([x]), t, degree)[0, m]

        a, b = lo, hi
        for _ in range(80):
            c, d = b - g * (b - a), a + g * (b - a)
            if f(c) > f(d):
                b = d
            else:
                a = c
        out[m] = 0.5 * (a + b)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class SubdivisionOperator:
    """The linear map from one part's samples to its control points.

    ``frac`` (K,): sample positions as fractions of the part (in parameter or arc length);
    ``matrix`` (n_ctrl, K + 2 n_deriv): control points = matrix @ [samples; end data], where the
    end data (n_deriv = 3) are position, first and second derivative at the part's start and
    end in the new parameter; ``u_range``: the new parameter range t[-1] - t[0].
    """

    frac: np.ndarray
    matrix: np.ndarray
    n_deriv: int
    u_range: float


def subdivision_operator(knots, degree: int, mode: SubdivisionMode = DEFAULT_MODE,
                         n_samples: int = SMOOTH_SAMPLES) -> SubdivisionOperator:
    """The precomputed operator of ``mode`` for a knot vector (cached per knot vector).

    PAPER: ``matrix`` is (N')^-1 (Eq. D.4), N' the basis at :func:`interpolation_params`.
    SMOOTH: the first and last three control points solve the end conditions exactly; the rest
    are the least-squares fit to ``n_samples`` interior samples (normal equations of App. C
    through a pseudo-inverse of the free columns).
    """
    t = np.ascontiguousarray(knots, dtype=float)
    return _operator(t.tobytes(), int(degree), mode, int(n_samples))


@lru_cache(maxsize=64)
def _operator(knots_bytes: bytes, degree: int, mode: SubdivisionMode,
              n_samples: int) -> SubdivisionOperator:
    t = np.frombuffer(knots_bytes).copy()
    n_ctrl = t.size - degree - 1
    u0, u1 = float(t[0]), float(t[-1])
    if mode is SubdivisionMode.PAPER:
        u = _interpolation_params(knots_bytes, degree)
        n_prime = _basis.design_matrix(u, t, degree)
        matrix = np.linalg.inv(n_prime)
        frac = np.linspace(0.0, 1.0, n_ctrl)
        n_deriv = 0
    else:
        frac = np.arange(1, n_samples + 1) / (n_samples + 1.0)
        u = u0 + (u1 - u0) * frac
        ends = np.array([u0, u1])
        cons = np.vstack([np.vstack([_basis.design_matrix(ends[e:e + 1], t, degree, nu)
                                     for nu in range(3)]) for e in range(2)])  # (6, n_ctrl)
        fixed = np.r_[0:3, n_ctrl - 3:n_ctrl]
        free = np.r_[3:n_ctrl - 3]
        c_ff_inv = np.linalg.inv(cons[:, fixed])  # end conditions touch only the fixed points
        b = _basis.design_matrix(u, t, degree)
        b_free_pinv = np.linalg.pinv(b[:, free])
        matrix = np.zeros((n_ctrl, n_samples + 6))
        matrix[fixed, n_samples:] = c_ff_inv
        matrix[np.ix_(free, np.arange(n_samples))] = b_free_pinv
        matrix[free, n_samples:] = -b_free_pinv @ b[:, fixed] @ c_ff_inv
        n_deriv = 3
    for a in (frac, matrix):
        a.setflags(write=False)
    return SubdivisionOperator(np.ascontiguousarray(frac), np.ascontiguousarray(matrix),
                               n_deriv, u1 - u0)


_new = object.__new__


def _trusted(degree: int, knots: np.ndarray, control_points_ne_m: np.ndarray) -> SplinePiece:
    """SplinePiece._trusted without the classmethod call: this path is timed in microseconds."""
    obj = _new(SplinePiece)
    obj.degree = degree
    obj.knots = knots
    obj.control_points_ne_m = control_points_ne_m
    return obj


# -- the cut -----------------------------------------------------------------------------------
def subdivide(piece: SplinePiece, cut_length_m: float, *,
              mode: SubdivisionMode = DEFAULT_MODE,
              sampling: Sampling = DEFAULT_SAMPLING) -> tuple[SplinePiece, SplinePiece]:
    """Cut ``piece`` at arc length ``cut_length_m`` into two pieces on its knot vector (Sec. 6.3).

    Parameters
    ----------
    piece : SplinePiece
        The original piece (any clamped knots; SMOOTH needs degree >= 2 and >= 6 points).
    cut_length_m : float
        Arc length of the cut from the piece's start, in (0, piece.length_m), m.
    mode, sampling : keyword-only
        See :class:`SubdivisionMode` and :class:`Sampling`.

    Returns
    -------
    (first, second) : the part from the start to the cut and from the cut to the end, each with
    ``piece``'s degree, knots and number of control points.

    Notes
    -----
    The cut parameter tau_cut (Newton on the arc-length table, Eq. B.3), the samples and the
    matrix products run in one compiled call (:func:`_subdivide_kernels.subdivide_kernel`).
    Measure the result with :func:`subdivision_error`.

    >>> import numpy as np
    >>> from aerospline.spline import SplinePiece, clamped_uniform_knots
    >>> ctrl = np.c_[np.linspace(0.0, 1100.0, 12), np.zeros(12)]
    >>> line = SplinePiece(4, clamped_uniform_knots(), ctrl)
    >>> a, b = subdivide(line, 300.0)
    >>> round(a.length_m, 6), round(b.length_m, 6)
    (300.0, 800.0)
    """
    # the checked kernel arguments live on the piece (SplinePiece keeps a __dict__ for its
    # cached tables), so repeated cuts of one piece skip every check and lookup; the last
    # (mode, sampling) is compared by identity because hashing an Enum costs more than the cut
    try:
        last = piece.__dict__.get("_subdivide_last")
    except AttributeError:  # not a SplinePiece
        raise InputError(f"piece: must be a SplinePiece, got {type(piece).__name__}") from None
    if last is not None and last[0] is mode and last[1] is sampling:
        buf, total, shape = last[2]
    else:
        d = piece.__dict__
        args = d.setdefault("_subdivide_args", {}).get((mode, sampling))
        if args is None:
            args = d["_subdivide_args"][mode, sampling] = _prepare(piece, mode, sampling)
        d["_subdivide_last"] = (mode, sampling, args)
        buf, total, shape = args
    if type(cut_length_m) is not float:
        ok = isinstance(cut_length_m, (int, float, np.floating, np.integer)) and not \
            isinstance(cut_length_m, bool)
        cut_length_m = float(cut_length_m) if ok else cut_length_m
        total = total if ok else -1.0  # fails the range test below with the same message
    if not (total > 0.0 and 0.0 < cut_length_m < total):
        raise InputError(f"cut_length_m: must be a number in (0, {piece.length_m!r}) m "
                         f"(the piece's length), got {cut_length_m!r}")
    out = np.empty(shape)
    _sk.subdivide_packed(buf, cut_length_m, out)
    knots, degree = piece.knots, piece.degree
    return _trusted(degree, knots, out[0]), _trusted(degree, knots, out[1])


def _prepare(piece, mode, sampling):
    """Check ``piece``, ``mode`` and ``sampling`` once and gather the kernel's arguments."""
    if not isinstance(piece, SplinePiece):
        raise InputError(f"piece: must be a SplinePiece, got {type(piece).__name__}")
    if not isinstance(mode, SubdivisionMode):
        raise InputError(f"mode: must be a SubdivisionMode, got {mode!r}")
    if not isinstance(sampling, Sampling):
        raise InputError(f"sampling: must be a Sampling, got {sampling!r}")
    if mode is SubdivisionMode.SMOOTH and not (piece.degree >= 2 and piece.n_control >= 6):
        raise InputError(f"piece: SMOOTH subdivision needs degree >= 2 and >= 6 control points, "
                         f"got degree {piece.degree} with {piece.n_control}")
    op = subdivision_operator(piece.knots, piece.degree, mode)
    coeffs, breaks = piece._pp
    buf = _sk.pack(np.ascontiguousarray(coeffs), np.ascontiguousarray(breaks), piece._arc_table,
                   _arc.INVERSE_TOL_M, op.frac, op.matrix, op.n_deriv,
                   sampling is Sampling.ARC_LENGTH, op.u_range)
    return buf, piece.length_m, (2,) + piece.control_points_ne_m.shape


# -- the error of a cut ------------------------------------------------------------------------
@dataclass(frozen=True)
class SubdivisionError:
    """How far a subdivision strays from the original, and how it joins at the cut.

    max_deviation_m : (2,) tuple
        For each new piece, the largest distance (m) between it and the original part it
        replaces, both ways (the Hausdorff distance of the two curves; distance to the curve,
        not at matching parameters).
    position_jump_m, heading_jump_rad, curvature_jump_1pm, bank_jump_rad : float
        Absolute jumps at the junction between the first piece's end and the second's start;
        bank = atan(V^2 kappa / g) (Eq. 12) at ``speed_mps``.
    """

    max_deviation_m: tuple[float, float]
    position_jump_m: float
    heading_jump_rad: float
    curvature_jump_1pm: float
    bank_jump_rad: float
    speed_mps: float

    @property
    def max_m(self) -> float:
        """The larger of the two pieces' deviations, m."""
        return max(self.max_deviation_m)


def _heading_curvature(piece: SplinePiece, tau: float) -> tuple[np.ndarray, float, float]:
    d = piece.derivatives(np.array([tau]), 2)[0]
    (x1, y1), (x2, y2) = d[1], d[2]
    sp = math.hypot(x1, y1)
    return d[0], math.atan2(y1, x1), (x1 * y2 - y1 * x2) / sp ** 3


def subdivision_error(original: SplinePiece, cut_length_m: float,
                      parts: tuple[SplinePiece, SplinePiece], *,
                      speed_mps: float = DEFAULT_SPEED_MPS,
                      samples_per_span: int = 32) -> SubdivisionError:
    """Maximum deviation of each part from the original and the jumps at the junction (Sec. 6.3).

    Dense sampling (``samples_per_span`` per knot span of each curve) with every local maximum
    refined by golden-section search, and each foot point refined on the other curve.
    """
    if not (isinstance(speed_mps, (int, float, np.floating)) and math.isfinite(speed_mps)
            and speed_mps > 0):
        raise InputError(f"speed_mps: must be a finite number > 0, got {speed_mps!r}")
    if len(parts) != 2:
        raise InputError(f"parts: must be the two pieces of one cut, got {len(parts)}")
    tau_cut = float(original.param_at_length(cut_length_m)[0])
    ranges = ((original.tau_min, tau_cut), (tau_cut, original.tau_max))
    c0, b0 = original._pp
    n_spans = b0.size - 1
    dev = []
    for part, (lo, hi) in zip(parts, ranges, strict=True):
        c1, b1 = part._pp
        t_new = np.linspace(part.tau_min, part.tau_max, (b1.size - 1) * samples_per_span + 1)
        t_old = np.linspace(lo, hi, n_spans * samples_per_span + 1)
        d_new, _ = _sk.max_distance(c1, b1, t_new, c0, b0, t_old)
        d_old, _ = _sk.max_distance(c0, b0, t_old, c1, b1, t_new)
        dev.append(float(max(d_new, d_old)))
    p1, psi1, k1 = _heading_curvature(parts[0], parts[0].tau_max)
    p2, psi2, k2 = _heading_curvature(parts[1], parts[1].tau_min)
    v2g = speed_mps ** 2 / G_MPS2
    return SubdivisionError(
        max_deviation_m=(dev[0], dev[1]),
        position_jump_m=float(np.hypot(*(p2 - p1))),
        heading_jump_rad=float(abs(wrap_pi(psi2 - psi1))),
        curvature_jump_1pm=float(abs(k2 - k1)),
        bank_jump_rad=float(abs(math.atan(v2g * k2) - math.atan(v2g * k1))),
        speed_mps=float(speed_mps),
    )
