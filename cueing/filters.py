"""Continuous transfer functions, their discrete (Tustin) form, and fast causal filtering.

A transfer function is held as zeros, poles and gain in s (:class:`ZPK`). Discretisation uses
the bilinear transform (optionally prewarped) into second-order sections. Filtering is causal,
forward in time only; the stepping form (:class:`FilterBank`) advances filters one sample at a
time for closed loops written in plain Python. This module does not use scipy.signal (whose import alone
takes most of a compile's time); the tests check it against scipy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
ComplexArray = NDArray[np.complex128]


@dataclass(frozen=True)
class ZPK:
    """A continuous-time transfer function ``k * prod(s - z) / prod(s - p)``.

    Attributes
    ----------
    zeros : (m,) ndarray of complex
        Zeros [rad/s].
    poles : (n,) ndarray of complex
        Poles [rad/s]; n >= m (proper).
    gain : float
        Gain k.
    """

    zeros: ComplexArray
    poles: ComplexArray
    gain: float

    def __post_init__(self) -> None:
        z = np.asarray(self.zeros, dtype=np.complex128).reshape(-1)
        p = np.asarray(self.poles, dtype=np.complex128).reshape(-1)
        if z.size > p.size:
            raise ValueError("transfer function must be proper (no more zeros than poles)")
        object.__setattr__(self, "zeros", z)
        object.__setattr__(self, "poles", p)
        object.__setattr__(self, "gain", float(self.gain))

    def __call__(self, s: ComplexArray) -> ComplexArray:
        """Evaluate at complex frequencies ``s``."""
        s = np.asarray(s, dtype=np.complex128)
        num = np.prod(s[..., None] - self.zeros, axis=-1) if self.zeros.size else np.ones_like(s)
        den = np.prod(s[..., None] - self.poles, axis=-1) if self.poles.size else np.ones_like(s)
        return self.gain * num / den

    def freqresp(self, w_rad_s: FloatArray) -> ComplexArray:
        """Frequency response at angular frequencies ``w`` [rad/s].

        Parameters
        ----------
        w_rad_s : (k,) ndarray
            Angular frequencies [rad/s].

        Returns
        -------
        H : (k,) ndarray of complex
            ``H(j w)``.
        """
        return self(1j * np.asarray(w_rad_s, dtype=np.float64))

    def __mul__(self, other: ZPK) -> ZPK:
        return ZPK(np.concatenate([self.zeros, other.zeros]), np.concatenate([self.poles, other.poles]),
                   self.gain * other.gain)

    def scaled(self, factor: float) -> ZPK:
        """The same dynamics with the gain multiplied by ``factor``."""
        return ZPK(self.zeros, self.poles, self.gain * factor)

    def dc_gain(self) -> float:
        """Gain at s = 0 (inf for a pole at the origin, 0 for a zero there)."""
        return float(np.real(self(np.array([0.0]))[0])) if not np.any(self.poles == 0) else float("inf")


def first_order_lowpass(w_rad_s: float) -> ZPK:
    """``w / (s + w)``.

    Parameters
    ----------
    w_rad_s : float
        Break frequency [rad/s].

    Returns
    -------
    tf : ZPK
        Unity DC gain low-pass.
    """
    return ZPK([], [-w_rad_s], w_rad_s)


def first_order_highpass(w_rad_s: float) -> ZPK:
    """``s / (s + w)``.

    Parameters
    ----------
    w_rad_s : float
        Break frequency [rad/s].

    Returns
    -------
    tf : ZPK
        Unity high-frequency gain high-pass.
    """
    return ZPK([0.0], [-w_rad_s], 1.0)


def _quadratic_poles(wn: float, zeta: float) -> ComplexArray:
    """Roots of ``s^2 + 2 zeta wn s + wn^2`` (the larger-magnitude real root first, as np.roots)."""
    disc = complex(zeta * zeta - 1.0) ** 0.5 * wn
    return np.array([-zeta * wn - disc, -zeta * wn + disc], dtype=np.complex128)


def second_order_lowpass(wn_rad_s: float, zeta: float) -> ZPK:
    """``wn^2 / (s^2 + 2 zeta wn s + wn^2)``.

    Parameters
    ----------
    wn_rad_s : float
        Natural frequency [rad/s].
    zeta : float
        Damping ratio.

    Returns
    -------
    tf : ZPK
        Unity DC gain low-pass.
    """
    return ZPK([], _quadratic_poles(wn_rad_s, zeta), wn_rad_s * wn_rad_s)


def second_order_highpass(wn_rad_s: float, zeta: float) -> ZPK:
    """``s^2 / (s^2 + 2 zeta wn s + wn^2)``.

    Parameters
    ----------
    wn_rad_s : float
        Natural frequency [rad/s].
    zeta : float
        Damping ratio.

    Returns
    -------
    tf : ZPK
        Unity high-frequency gain high-pass.
    """
    return ZPK([0.0, 0.0], _quadratic_poles(wn_rad_s, zeta), 1.0)


def _bilinear_zpk(z: ComplexArray, p: ComplexArray, k: float, fs: float) -> tuple[ComplexArray, ComplexArray, float]:
    fs2 = 2.0 * fs
    zd = (fs2 + z) / (fs2 - z)
    pd = (fs2 + p) / (fs2 - p)
    zd = np.concatenate([zd, -np.ones(p.size - z.size)])
    kd = k * np.real(np.prod(fs2 - z) / np.prod(fs2 - p))
    return zd, pd, float(kd)


def _pairs(roots: ComplexArray) -> list[ComplexArray]:
    """Group roots into conjugate pairs and real pairs (a lone real root last)."""
    roots = np.asarray(roots, dtype=np.complex128)
    cplx = sorted((r for r in roots if r.imag > 1e-12), key=lambda r: -abs(r))
    real = sorted((r.real for r in roots if abs(r.imag) <= 1e-12), key=lambda r: -abs(r))
    out = [np.array([r, np.conj(r)]) for r in cplx]
    out += [np.array(real[i : i + 2], dtype=np.complex128) for i in range(0, len(real), 2)]
    return out


def _zpk2sos(z: ComplexArray, p: ComplexArray, k: float) -> FloatArray:
    pp = _pairs(p)
    zz = _pairs(z)
    n = max(len(pp), len(zz), 1)
    pp += [np.array([], dtype=np.complex128)] * (n - len(pp))
    zz += [np.array([], dtype=np.complex128)] * (n - len(zz))
    sos = np.zeros((n, 6))
    for i in range(n):
        num = np.real(np.poly(zz[i])) if zz[i].size else np.array([1.0])
        den = np.real(np.poly(pp[i])) if pp[i].size else np.array([1.0])
        sos[i, : num.size] = num
        sos[i, 3 : 3 + den.size] = den
    sos[0, :3] *= k
    return sos


def discretize(tf: ZPK, dt_s: float, *, prewarp_rad_s: float | None = None) -> FloatArray:
    """Bilinear (Tustin) discretisation into second-order sections.

    Parameters
    ----------
    tf : ZPK
        Continuous transfer function.
    dt_s : float
        Sample period [s].
    prewarp_rad_s : float, optional
        Frequency at which the discrete response matches the continuous one exactly.

    Returns
    -------
    sos : (k, 6) ndarray
        Second-order sections ``[b0, b1, b2, 1, a1, a2]`` (scipy's ``sosfilt`` layout).
    """
    sos = _discretize(tf.zeros.tobytes(), tf.poles.tobytes(), tf.gain, float(dt_s), prewarp_rad_s or None)
    return sos.copy()


@lru_cache(maxsize=1024)
def _discretize(zeros: bytes, poles: bytes, gain: float, dt_s: float, prewarp_rad_s: float | None) -> FloatArray:
    """:func:`discretize` on hashable arguments, remembered: a run sets up the same filters
    again and again (the vestibular models for every algorithm and evaluation)."""
    fs = 1.0 / dt_s
    if prewarp_rad_s:
        # Scale s so that the bilinear map is exact at the prewarp frequency.
        wd = prewarp_rad_s
        fs = wd / (2.0 * np.tan(wd * dt_s / 2.0))
    z = np.frombuffer(zeros, dtype=np.complex128)
    p = np.frombuffer(poles, dtype=np.complex128)
    zd, pd, kd = _bilinear_zpk(z, p, gain, fs)
    return _zpk2sos(zd, pd, kd)


def sos_freqresp(sos: FloatArray, w_rad_s: FloatArray, dt_s: float) -> ComplexArray:
    """Frequency response of discrete sections at angular frequencies [rad/s].

    Parameters
    ----------
    sos : (k, 6) ndarray
        Sections.
    w_rad_s : (m,) ndarray
        Angular frequencies [rad/s].
    dt_s : float
        Sample period [s].

    Returns
    -------
    H : (m,) ndarray of complex
        Response.
    """
    zi = np.exp(-1j * np.asarray(w_rad_s, dtype=np.float64) * dt_s)
    h = np.ones_like(zi)
    for b0, b1, b2, _, a1, a2 in sos:
        h *= (b0 + b1 * zi + b2 * zi * zi) / (1.0 + a1 * zi + a2 * zi * zi)
    return h


_BLOCK = 128


@lru_cache(maxsize=512)
def _section_terms(b0: float, b1: float, b2: float, a1: float, a2: float) -> tuple[FloatArray, FloatArray, FloatArray,
                                                                                      tuple[float, float, float, float]]:
    """What filtering a block of ``_BLOCK`` samples through one section takes, computed once per
    section: the zero-state response (a lower-triangular Toeplitz matrix of the impulse
    response), the free response of the state ``C A^i``, the block's input-to-end-state map
    ``A^(L-1-j) B`` and ``A^L``; state ``(y - b0 x, ...)`` of the transposed direct form II."""
    L = _BLOCK
    B = (b1 - a1 * b0, b2 - a2 * b0)
    # Powers of A = [[-a1, 1], [-a2, 0]] in plain floats: P_j = A^j, rows (p, q), (r, s).
    powers = np.empty((L + 1, 2, 2))
    p, q, r, t = 1.0, 0.0, 0.0, 1.0
    for j in range(L + 1):
        powers[j] = ((p, q), (r, t))
        p, q, r, t = -a1 * p + r, -a1 * q + t, -a2 * p, -a2 * q
    h = np.empty(L)
    h[0] = b0
    h[1:] = powers[: L - 1, 0, :] @ B  # C A^(j-1) B with C = [1, 0]
    idx = np.arange(L)
    T = np.where(idx[:, None] >= idx[None, :], h[np.clip(idx[:, None] - idx[None, :], 0, L - 1)], 0.0)
    Phi = powers[:L, 0, :].copy()  # C A^i, (L, 2)
    G = np.einsum("jab,b->ja", powers[L - 1 :: -1][:L], np.asarray(B))  # A^(L-1-j) B, (L, 2)
    AL = powers[L]
    return T.T.copy(), Phi.T.copy(), G, (float(AL[0, 0]), float(AL[0, 1]), float(AL[1, 0]), float(AL[1, 1]))


def _section_filter(sec: FloatArray, X: FloatArray) -> FloatArray:
    """One section over the columns of ``X`` (time along axis 0), exactly, in blocks: the
    zero-state part by one matrix product for every block of every column, the state carried
    from block to block in plain floats (measured: the loop of small numpy products it replaced
    took most of a washout's time)."""
    b0, b1, b2, _, a1, a2 = (float(v) for v in sec)
    Tt, Phit, G, (p, q, r, t) = _section_terms(b0, b1, b2, a1, a2)
    L = _BLOCK
    n, m = X.shape
    nb = -(-n // L)
    U = np.zeros((m, nb * L))
    U[:, :n] = X.T
    U = U.reshape(m, nb, L)
    Y = U @ Tt                       # (m, nb, L) zero-state responses
    S = (U @ G).tolist()             # (m, nb, 2) each block's input part of its end state
    start = np.empty((m, nb, 2))     # the state each block starts from
    for c in range(m):
        s0 = s1 = 0.0
        rows = start[c]
        for k, (u0, u1) in enumerate(S[c]):
            rows[k] = (s0, s1)
            s0, s1 = p * s0 + q * s1 + u0, r * s0 + t * s1 + u1
    Y += start @ Phit
    return Y.reshape(m, nb * L)[:, :n].T


def sosfilt_causal(sos: FloatArray, x: FloatArray) -> FloatArray:
    """Causal filtering along axis 0 from zero initial state (same result as scipy's ``sosfilt``).

    Parameters
    ----------
    sos : (k, 6) ndarray
        Sections.
    x : (n,) or (n, m) ndarray
        Input, time along axis 0; every column through the same sections.

    Returns
    -------
    y : ndarray
        Output, same shape as ``x``.
    """
    x = np.asarray(x, dtype=np.float64)
    cols = x.reshape(x.shape[0], -1)
    for sec in sos:
        cols = _section_filter(sec, cols)
    return np.ascontiguousarray(cols).reshape(x.shape)


class FilterBank:
    """Several discrete filters stepped together, one sample each per call (for closed loops).

    One call advances every filter, each with its own input: a loop with many small filters
    pays one call per sample instead of one per filter (measured: the Sensor-State Controller's
    14 filter calls a sample were most of its time).

    ``step`` is generated for the bank's sections as straight-line code, the coefficients as
    literals (``repr`` of a float reads back to the same float, so the arithmetic is that of a
    loop over the sections, to the bit). The reason was measured: looping over the sections and
    unpacking each one's coefficients took 1.8 us a sample for the six vestibular organs (nine
    sections), the straight-line step 0.85 us, which took the Sensor-State Controller from
    1 400x to 1 650x real time. The source is built from numbers only, never from text given by
    a user.

    Parameters
    ----------
    sos_list : sequence of (k, 6) ndarray
        Sections of each filter, from :func:`discretize`; finite coefficients.
    """

    __slots__ = ("_state", "step")

    def __init__(self, sos_list: list[FloatArray]) -> None:
        coeffs = [[tuple(float(r[i]) for i in (0, 1, 2, 4, 5)) for r in sos] for sos in sos_list]
        if not all(math.isfinite(c) for f in coeffs for sec in f for c in sec):
            raise ValueError("filter coefficients must be finite")
        n_sections = sum(len(f) for f in coeffs)
        self._state = [0.0] * (2 * n_sections)
        names = [f"x{i}" for i in range(len(coeffs))]
        lines = [f"def step(inputs, z=z):\n    {', '.join(names)}{',' if len(names) == 1 else ''} = inputs"]
        j = 0
        for x, sections in zip(names, coeffs, strict=True):
            for b0, b1, b2, a1, a2 in sections:
                # Transposed direct form II; z[j] and z[j + 1] are the section's two states.
                lines.append(f"    y = {b0!r} * {x} + z[{j}]")
                lines.append(f"    z[{j}] = {b1!r} * {x} - {a1!r} * y + z[{j + 1}]")
                lines.append(f"    z[{j + 1}] = {b2!r} * {x} - {a2!r} * y")
                lines.append(f"    {x} = y")
                j += 2
        lines.append(f"    return [{', '.join(names)}]")
        scope: dict[str, object] = {"z": self._state}
        exec(compile("\n".join(lines), "<FilterBank.step>", "exec"), scope)  # noqa: S102
        self.step = scope["step"]
        """Advance every filter one sample: ``step(inputs) -> outputs``, one float per filter each,
        in the order given (transposed direct form II)."""


def butterworth_lowpass(order: int, cutoff_rad_s: float) -> ZPK:
    """Analog Butterworth low-pass of unity DC gain.

    Parameters
    ----------
    order : int
        Number of poles (>= 1).
    cutoff_rad_s : float
        -3 dB frequency [rad/s].

    Returns
    -------
    tf : ZPK
        Poles on the circle of radius ``cutoff`` in the left half plane, no zeros.
    """
    if order < 1:
        raise ValueError("order must be at least 1")
    k = np.arange(order)
    poles = cutoff_rad_s * np.exp(1j * np.pi * (2 * k + order + 1) / (2 * order))
    return ZPK([], poles, cutoff_rad_s**order)


def _dc_gain(sos: FloatArray) -> float:
    return float(np.prod(sos[:, :3].sum(axis=1) / sos[:, 3:].sum(axis=1)))


def filtfilt(sos: FloatArray, x: FloatArray) -> FloatArray:
    """Zero-phase filtering along axis 0: forward, then backward, with odd extension at both ends.

    Each pass starts in the steady state of its first (extended) sample, as scipy's
    ``sosfiltfilt`` does, so a constant signal passes unchanged through a unity-gain low-pass.

    Parameters
    ----------
    sos : (k, 6) ndarray
        Sections (from :func:`discretize`); finite DC gain.
    x : (n,) or (n, m) ndarray
        Input, time along axis 0; longer than the padding (three times the order plus one).

    Returns
    -------
    y : ndarray
        Output, same shape as ``x``.
    """
    v = np.asarray(x, dtype=np.float64)
    # Padding as scipy counts it: three times the filter's order plus one.
    first_order = min(int(np.count_nonzero(sos[:, 2] == 0)), int(np.count_nonzero(sos[:, 5] == 0)))
    pad = 3 * (2 * sos.shape[0] + 1 - first_order)
    if v.shape[0] <= pad:
        raise ValueError(f"the signal needs more than {pad} samples for zero-phase filtering")
    ext = np.concatenate([2.0 * v[:1] - v[pad:0:-1], v, 2.0 * v[-1:] - v[-2 : -pad - 2 : -1]], axis=0)
    g = _dc_gain(sos)

    def one_pass(u: FloatArray) -> FloatArray:
        return g * u[:1] + sosfilt_causal(sos, u - u[:1])

    y = one_pass(one_pass(ext)[::-1])[::-1]
    return y[pad : pad + v.shape[0]]



def state_space(tf: ZPK) -> tuple[FloatArray, FloatArray, FloatArray, float]:
    """A real state-space realisation of a proper transfer function.

    With distinct real poles (every vestibular model here) the realisation is modal: ``A`` is
    diagonal and each mode's input and output gains are balanced (``|B_i| = |C_i|``), which keeps
    optimisation problems built on it well scaled. Otherwise the controllable canonical form.

    Parameters
    ----------
    tf : ZPK
        Continuous transfer function.

    Returns
    -------
    A : (n, n) ndarray
    B : (n,) ndarray
    C : (n,) ndarray
    D : float
        ``H(s) = C (sI - A)^-1 B + D``.
    """
    p = tf.poles
    n = p.size
    D = float(np.real(tf.gain)) if tf.zeros.size == n else 0.0
    real = np.all(np.abs(np.imag(p)) < 1e-12 * np.maximum(1.0, np.abs(p)))
    distinct = n < 2 or np.min(np.abs(np.subtract.outer(p, p))[~np.eye(n, dtype=bool)]) > 1e-9 * np.max(np.abs(p))
    if n and real and distinct:
        pr = np.real(p)
        # Residues of H(s) - D at each pole.
        res = np.empty(n)
        for i in range(n):
            others = np.delete(p, i)
            num = tf.gain * np.prod(p[i] - tf.zeros) if tf.zeros.size else tf.gain
            res[i] = float(np.real(num / np.prod(p[i] - others)))
        scale = np.sqrt(np.abs(res))
        scale[scale == 0.0] = 1.0
        return np.diag(pr), scale, res / scale, D
    den = np.real(np.poly(p))
    num = np.real(tf.gain * np.poly(tf.zeros)) if tf.zeros.size else np.array([tf.gain])
    num = np.concatenate([np.zeros(n + 1 - num.size), num])
    rest = num[1:] - num[0] * den[1:]  # strictly proper part, highest power first
    A = np.zeros((n, n))
    if n:
        A[:-1, 1:] = np.eye(n - 1)
        A[-1, :] = -den[1:][::-1]
    B = np.zeros(n)
    if n:
        B[-1] = 1.0
    return A, B, rest[::-1].copy(), float(num[0])
