"""PID tuning by dominant pole placement, thesis chapter 6 (Persson & Åström).

With F(s) = KP + KI/s + KD·s and desired closed-loop poles λ = −α ± jβ (6.1), requiring
1 + F(λ)G(λ) = 0 (6.4) fixes KI and KD as affine functions of KP (6.5a–b). Written with
H = −1/G(λ) = Hr + j·Hi and ω0² = α² + β², the real and imaginary parts of (6.4) are

    KP − α·KI/ω0² − α·KD = Hr,        −β·KI/ω0² + β·KD = Hi,

whose solution is

    KI = ω0²/(2α)·KP − ω0²·Γ1,   Γ1 = Hr/(2α) + Hi/(2β)          (6.5a)
    KD = KP/(2α) + Γ2,            Γ2 = −Hr/(2α) + Hi/(2β)         (6.5b)

Substituting them, the characteristic equation s·D + (KD s² + KP s + KI)·N·e^(−Td s) = 0
becomes P0(s) + KP·P1(s) = 0 (6.6) with

    P0 = s·D + (Γ2 s² − ω0² Γ1)·N·e^(−Td s),   P1 = (s² + 2αs + ω0²)·N·e^(−Td s)/(2α),

i.e. 1 + KP·G̃(s) = 0 with G̃ = P1/P0 (6.7). λ and λ̄ are roots of P0 and of P1, so they stay
closed-loop poles for every KP, and KP is chosen on the root locus of G̃ as the smallest value
that puts every other pole left of s = −mα.

With a delay the characteristic equation is a quasi-polynomial. Γ1 and Γ2 use the exact
e^(−Td λ); the pole computations replace e^(−Td s) by a (n, n) Padé approximant whose order is
chosen so its phase error is below 0.5° over the band where the deciding poles lie. When
deg N = deg D − 1 and KD ≠ 0 the quasi-polynomial is of neutral type and has a chain of
infinitely many roots approaching Re s = ln|KD·b/a|/Td (b, a the leading coefficients of N, D);
that abscissa is checked against −mα as well, because no finite Padé order represents it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray

from hexagcs.errors import UsageError
from hexagcs.tune.plant import Plant, pade_order, trim


def parse_pole(text: str) -> complex:
    """'-2+4j', '-2+4i', '-2±4j' → λ as a complex number; the conjugate is implied.

    Raises
    ------
    UsageError
        For text that is not a complex number.
    """
    t = text.strip().replace(" ", "").replace("±", "+").replace("+-", "+").replace("i", "j")
    try:
        return complex(t)
    except ValueError:
        raise UsageError(f"cannot read pole {text!r}; write it like --pole=-2+4j") from None


class InfeasibleDesign(UsageError):
    """No KP in the searched range satisfies the −mα rule for the chosen λ and m."""


@dataclass(frozen=True)
class DominantPoleDesign:
    """The outcome of :func:`design`.

    Attributes
    ----------
    plant : Plant
        The model the design is for.
    lam : complex
        The upper dominant pole λ = −α + jβ (6.1).
    m : float
        Other poles must lie left of s = −m·α.
    kp, ki, kd : float
        PID gains of F(s) = KP + KI/s + KD·s, (6.5a–b).
    poles : ndarray of complex
        All closed-loop poles (Padé approximant of the delay when Td > 0).
    zeros : ndarray of complex
        Finite closed-loop zeros, the roots of (KD s² + KP s + KI)·N(s); the delay is a
        factor of Gc, not a zero.
    cl_num, cl_den : ndarray of float
        Gc(s) of (6.3), monic denominator; with a delay, e^(−Td s) is the Padé approximant.
    nearest_zeros : tuple of (complex, float)
        Zeros (upper half plane and real axis) sorted by distance to λ or λ̄, with it.
    pade_order : int
        Order of the Padé approximant used (0 without delay).
    abscissa : float
        Largest real part among the poles other than λ, λ̄ (including a neutral root chain).
    spp, spw : float
        Set-point weights of the proportional and the derivative term the reference sees
        (1: the PID on the error of (6.3); :func:`weighted`).
    """

    plant: Plant
    lam: complex
    m: float
    kp: float
    ki: float
    kd: float
    poles: NDArray[np.complex128]
    zeros: NDArray[np.complex128]
    cl_num: NDArray[np.float64]
    cl_den: NDArray[np.float64]
    nearest_zeros: tuple[tuple[complex, float], ...]
    pade_order: int
    abscissa: float
    spp: float = 1.0
    spw: float = 1.0

    @property
    def alpha(self) -> float:
        return -self.lam.real

    @property
    def beta(self) -> float:
        return self.lam.imag

    @property
    def boundary(self) -> float:
        """The line s = −mα left of which the other poles must lie."""
        return -self.m * self.alpha

    @property
    def other_poles(self) -> NDArray[np.complex128]:
        return split_dominant(self.poles, self.lam)[1]


def normalise_pole(lam: complex) -> complex:
    """Return λ with a positive imaginary part; refuse poles the method cannot place."""
    lam = complex(lam)
    if not (math.isfinite(lam.real) and math.isfinite(lam.imag)):
        raise UsageError(f"desired pole must be finite, got {lam}")
    if lam.real >= 0.0:
        raise UsageError(f"desired pole must have a negative real part, got {lam}")
    if lam.imag == 0.0:
        # (6.5) divides by β: a real pair leaves KI and KD undetermined by one equation.
        raise UsageError(f"desired poles must be a complex pair -a±bj with b > 0, got {lam}")
    return complex(lam.real, abs(lam.imag))


def gammas(plant: Plant, lam: complex) -> tuple[float, float]:
    """Γ1 and Γ2 of (6.5a–b), from G(λ) with the exact delay factor e^(−Td λ)."""
    lam = normalise_pole(lam)
    g = complex(plant(lam))
    if g == 0 or not np.isfinite(g):
        raise UsageError(f"G(λ) is {g} at λ = {lam}: λ is a zero or pole of the plant")
    h = -1.0 / g
    a, b = -lam.real, lam.imag
    return h.real / (2 * a) + h.imag / (2 * b), -h.real / (2 * a) + h.imag / (2 * b)


def ki_kd(plant: Plant, lam: complex, kp: float) -> tuple[float, float]:
    """KI and KD for a given KP so that λ solves 1 + F(λ)G(λ) = 0, (6.5a–b)."""
    lam = normalise_pole(lam)
    g1, g2 = gammas(plant, lam)
    a = -lam.real
    w2 = abs(lam) ** 2
    return w2 / (2 * a) * kp - w2 * g1, kp / (2 * a) + g2


def characteristic(
    plant: Plant, lam: complex, order: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """P0 and P1 of (6.6): the closed-loop poles are the roots of P0 + KP·P1.

    Both carry the Padé denominator Pd of the delay, i.e. they are (6.6) multiplied by Pd.
    """
    lam = normalise_pole(lam)
    g1, g2 = gammas(plant, lam)
    a = -lam.real
    w2 = abs(lam) ** 2
    nn, dd = plant.rational(order)
    p0 = np.polyadd(np.polymul([1.0, 0.0], dd), np.polymul([g2, 0.0, -w2 * g1], nn))
    p1 = np.polymul([1.0, 2 * a, w2], nn) / (2 * a)
    return p0, p1


def equivalent_loop(
    plant: Plant, lam: complex, order: int = 0
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """G̃(s) of (6.7), numerator and denominator, so that 1 + KP·G̃(s) = 0."""
    p0, p1 = characteristic(plant, lam, order)
    return p1, p0


def closed_loop_poly(
    plant: Plant, kp: float, ki: float, kd: float, order: int
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Numerator (KD s² + KP s + KI)·N·Pn and denominator s·D·Pd + numerator of Gc (6.3)."""
    nn, dd = plant.rational(order)
    num = trim(np.polymul([kd, kp, ki], nn))
    den = trim(np.polyadd(np.polymul([1.0, 0.0], dd), num))
    return num, den


def _near_zeros(zeros: NDArray[np.complex128], lam: complex) -> tuple[tuple[complex, float], ...]:
    """The three zeros (upper half plane and real axis) nearest λ or λ̄, with the distance."""
    near = sorted(
        ((complex(z), float(min(abs(z - lam), abs(z - lam.conjugate())))) for z in zeros),
        key=lambda zd: zd[1],
    )
    return tuple([(z, d) for z, d in near if z.imag >= 0.0][:3])


def weighted(d: DominantPoleDesign, spp: float = 1.0, spw: float = 1.0) -> DominantPoleDesign:
    """``d`` with set-point weights: the reference sees spp·KP + KI/s + spw·KD·s, the
    measurement the whole PID (two-degree-of-freedom PID). The denominator of Gc (6.3), so
    every closed-loop pole, stays; the numerator becomes (spw·KD s² + spp·KP s + KI)·N·Pn,
    and with it the zeros the step sees."""
    _, den = closed_loop_poly(d.plant, d.kp, d.ki, d.kd, d.pade_order)
    nn, _ = d.plant.rational(d.pade_order)
    c_r = [spw * d.kd, spp * d.kp, d.ki]
    num = trim(np.polymul(c_r, nn))
    zeros = np.roots(trim(np.polymul(c_r, d.plant.N)))  # as design's: the delay is no zero
    return replace(
        d,
        cl_num=num / den[0],
        zeros=zeros,
        nearest_zeros=_near_zeros(zeros, d.lam),
        spp=float(spp),
        spw=float(spw),
    )


def split_dominant(
    poles: NDArray[np.complex128], lam: complex
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Split poles into the two nearest λ and λ̄ and the others."""
    poles = np.asarray(poles, dtype=complex)
    if poles.size < 2:
        return poles, np.zeros(0, dtype=complex)
    i = int(np.argmin(np.abs(poles - lam)))
    rest = np.delete(poles, i)
    j = int(np.argmin(np.abs(rest - np.conj(lam))))
    return np.array([poles[i], rest[j]]), np.delete(rest, j)


def chain_abscissa(plant: Plant, kp: float, ki: float, kd: float) -> float:
    """Real part that the infinitely many roots of the delayed quasi-polynomial approach.

    −inf for no delay or a retarded quasi-polynomial (deg of the delayed term below that
    of s·D: the root chain runs off to the left), ln|c/a|/Td for the neutral case (equal
    degrees, leading coefficients c and a), +inf for the advanced case (an ideal derivative
    on a biproper delayed plant: no stable closed loop exists).
    """
    if plant.delay == 0.0:
        return -math.inf
    cn = trim(np.polymul([kd, kp, ki], plant.N))
    deg_c, deg_d = cn.size - 1, len(plant.den)  # deg(s·D) = deg D + 1
    if not np.any(cn) or deg_c < deg_d:
        return -math.inf
    if deg_c > deg_d:
        return math.inf
    return math.log(abs(cn[0] / plant.den[0])) / plant.delay


def _rule_slack(
    plant: Plant,
    lam: complex,
    kp: float,
    bound: float,
    p0: NDArray[np.float64],
    p1: NDArray[np.float64],
) -> float:
    """Largest real part of the non-dominant poles minus the bound (< 0: rule holds)."""
    poles = np.roots(trim(np.polyadd(p0, kp * p1)))
    others = split_dominant(poles, lam)[1]
    right = float(np.max(others.real)) if others.size else -math.inf
    ki, kd = ki_kd(plant, lam, kp)
    return max(right, chain_abscissa(plant, kp, ki, kd)) - bound


def _rule_slacks(
    plant: Plant,
    lam: complex,
    kps: NDArray[np.float64],
    bound: float,
    p0: NDArray[np.float64],
    p1: NDArray[np.float64],
) -> NDArray[np.float64]:
    """:func:`_rule_slack` for many KP at once (the readable version is the reference).

    The roots of P0 + KP·P1 for all KP come from one batched eigenvalue call on stacked
    companion matrices: a design scans 600 gains, and 240 designs of one axis took 30 s
    one root-finding call at a time. Gains where the leading coefficient cancels (the
    degree drops) or KD is zero take the scalar path.
    """
    kps = np.asarray(kps, dtype=float)
    n = max(p0.size, p1.size)
    polys = np.pad(p0, (n - p0.size, 0)) + kps[:, None] * np.pad(p1, (n - p1.size, 0))
    lead = polys[:, 0]
    ki, kd = ki_kd(plant, lam, kps)
    ki, kd = np.broadcast_to(ki, kps.shape), np.broadcast_to(kd, kps.shape)
    # The leading coefficient cancels where P0's and KP·P1's nearly annul each other
    # (measured against those two: against the whole polynomial, whose other coefficients
    # a high Padé order makes 1e15 times larger, every large KP looked cancelled).
    terms = np.abs(np.pad(p0, (n - p0.size, 0))[0]) + np.abs(kps * np.pad(p1, (n - p1.size, 0))[0])
    regular = (np.abs(lead) > 1e-12 * terms) & (kd != 0.0)
    out = np.empty(kps.size)
    for i in np.flatnonzero(~regular):
        out[i] = _rule_slack(plant, lam, float(kps[i]), bound, p0, p1)
    rows = np.flatnonzero(regular)
    deg = n - 1
    if rows.size == 0:
        return out
    if deg < 3:  # at most the dominant pair: no other poles
        right = np.full(rows.size, -math.inf)
    else:
        monic = polys[rows] / lead[rows, None]
        comp = np.zeros((rows.size, deg, deg))
        comp[:, 0, :] = -monic[:, 1:]
        comp[:, np.arange(1, deg), np.arange(deg - 1)] = 1.0
        roots = np.linalg.eigvals(comp)
        idx = np.arange(rows.size)
        others = np.ones(roots.shape, dtype=bool)
        others[idx, np.argmin(np.abs(roots - lam), axis=1)] = False
        near_conj = np.where(others, np.abs(roots - np.conj(lam)), np.inf)
        others[idx, np.argmin(near_conj, axis=1)] = False
        right = np.max(np.where(others, roots.real, -np.inf), axis=1)
    chain = np.full(rows.size, -math.inf)
    if plant.delay > 0.0:
        # KD ≠ 0: the delayed term (KD s² + KP s + KI)·N has degree deg N + 2
        deg_c, deg_d = len(plant.num) + 1, len(plant.den)
        if deg_c > deg_d:
            chain[:] = math.inf
        elif deg_c == deg_d:
            chain = np.log(np.abs(kd[rows] * plant.num[0] / plant.den[0])) / plant.delay
    out[rows] = np.maximum(right, chain) - bound
    return out


def _at(p: NDArray[np.float64], sigma: float) -> NDArray[np.complex128]:
    """Coefficients (in ω) of the polynomial ω ↦ p(σ + jω)."""
    q = np.zeros(1, dtype=complex)
    for c in p:
        q = np.polyadd(np.polymul(q, [1j, sigma]), [c])
    return q


def crossing_gains(
    plant: Plant, lam: complex, bound: float, p0: NDArray[np.float64], p1: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Every KP at which a root of P0 + KP·P1 lies on the line Re s = ``bound``.

    On s = σ + jω a root needs −P0/P1 real, i.e. Im(P0·conj P1) = 0, a real polynomial in
    ω; each of its real roots gives a KP where the root locus crosses the line. The neutral
    root chain crosses it where |KD·b/a| = e^(σ Td). These are the only places where the
    −mα rule can switch between holding and failing.
    """
    q0, q1 = _at(p0, bound), _at(p1, bound)
    cross = np.polysub(
        np.polymul(q0.imag, q1.real),
        np.polymul(q0.real, q1.imag),
    )
    out: list[float] = []
    cross = trim(cross)
    if cross.size > 1:
        scale = np.max(np.abs(cross))
        cross = np.where(np.abs(cross) < 1e-14 * scale, 0.0, cross)
        for w in np.roots(trim(cross)):
            if abs(w.imag) <= 1e-6 * (1.0 + abs(w.real)):
                s = complex(bound, abs(w.real))
                d = np.polyval(p1, s)
                if d != 0:
                    out.append(float((-np.polyval(p0, s) / d).real))
    out.append(float((-np.polyval(p0, bound) / np.polyval(p1, bound)).real))
    if plant.delay > 0.0:
        a_lead, b_lead = plant.den[0], plant.num[0]
        g2 = gammas(plant, lam)[1]
        alpha = -normalise_pole(lam).real
        for sign in (1.0, -1.0):
            kd = sign * math.exp(bound * plant.delay) * abs(a_lead / b_lead)
            out.append(2 * alpha * (kd - g2))
    arr = np.array([k for k in out if math.isfinite(k)])
    return np.unique(arr)


def smallest_kp(
    plant: Plant,
    lam: complex,
    m: float,
    *,
    kp_range: tuple[float, float] | None = None,
    order: int | None = None,
) -> float:
    """The smallest KP putting every closed-loop pole but λ, λ̄ left of s = −mα.

    The root locus of (6.7) is scanned over ``kp_range`` (default 0 to 10⁴/|G(λ)|) on a
    geometric grid refined with the exact crossing gains of :func:`crossing_gains`; the
    first interval where the rule starts to hold is then bisected to relative precision
    1e-12, and the feasible end returned.

    Raises
    ------
    InfeasibleDesign
        When no KP in the range satisfies the rule.
    """
    lam = normalise_pole(lam)
    if not (m > 1.0 and math.isfinite(m)):
        raise UsageError(f"m must be a number > 1, got {m}")
    bound = m * lam.real
    if order is None:
        order = default_pade_order(plant, lam, m)
    p0, p1 = characteristic(plant, lam, order)
    if kp_range is None:
        kp_range = (0.0, 1e4 / abs(complex(plant(lam))))
    lo, hi = (float(x) for x in kp_range)
    if not lo < hi:
        raise UsageError(f"empty KP range [{lo}, {hi}]")
    grid = lo + (hi - lo) * np.concatenate([[0.0], np.geomspace(1e-9, 1.0, 600)])
    cross = crossing_gains(plant, lam, bound, p0, p1)
    cross = cross[(cross >= lo) & (cross <= hi)]
    eps = 1e-9 * max(abs(lo), abs(hi))
    grid = np.unique(np.clip(np.concatenate([grid, cross - eps, cross + eps]), lo, hi))

    def slack(k: float) -> float:
        return _rule_slack(plant, lam, k, bound, p0, p1)

    values = _rule_slacks(plant, lam, grid, bound, p0, p1)
    ok = np.flatnonzero(values < 0.0)
    if ok.size == 0:
        best = int(np.argmin(values))
        raise InfeasibleDesign(
            f"no KP in [{lo:g}, {hi:g}] puts the other poles left of s = {bound:g} "
            f"(best KP = {grid[best]:.4g}: rightmost pole at {values[best] + bound:.4g}); "
            "choose a slower λ or a smaller m"
        )
    i = int(ok[0])
    if i == 0:
        return float(grid[0])
    a, b = float(grid[i - 1]), float(grid[i])
    for _ in range(200):
        if b - a <= 1e-12 * max(abs(a), abs(b), 1e-300):
            break
        c = 0.5 * (a + b)
        if slack(c) < 0.0:
            b = c
        else:
            a = c
    return b


def default_pade_order(plant: Plant, lam: complex, m: float) -> int:
    """Padé order for the design: 0.5° phase accuracy up to 4·max(mα, |λ|) rad/s.

    The poles that decide the −mα rule and the step response lie within a few times mα
    and |λ| of the origin; far-away poles of the approximant are artefacts but lie far left.
    """
    return pade_order(plant.delay, 4.0 * max(-m * lam.real, abs(lam)), tol_deg=0.5)


def design(
    plant: Plant,
    lam: complex,
    m: float = 3.0,
    *,
    kp: float | None = None,
    kp_range: tuple[float, float] | None = None,
    order: int | None = None,
) -> DominantPoleDesign:
    """Place the dominant poles λ, λ̄ and pick KP by the −mα rule (chapter 6).

    Parameters
    ----------
    plant : Plant
        Identified model G(s) of (6.2).
    lam : complex
        Desired dominant pole −α + jβ (its conjugate is implied).
    m : float
        Dominance factor: the other poles go left of s = −mα (the thesis uses 3–12).
    kp : float, optional
        Use this KP instead of the smallest one satisfying the rule.
    kp_range : (float, float), optional
        Where to search KP; see :func:`smallest_kp`.
    order : int, optional
        Padé order for the delay; default from :func:`default_pade_order`.

    Returns
    -------
    DominantPoleDesign
    """
    lam = normalise_pole(lam)
    if not (m > 1.0 and math.isfinite(m)):
        raise UsageError(f"m must be a number > 1, got {m}")
    if order is None:
        order = default_pade_order(plant, lam, m)
    if kp is None:
        kp = smallest_kp(plant, lam, m, kp_range=kp_range, order=order)
    ki, kd = ki_kd(plant, lam, kp)
    num, den = closed_loop_poly(plant, kp, ki, kd, order)
    poles = np.roots(den)
    zeros = np.roots(trim(np.polymul([kd, kp, ki], plant.N)))
    lead = den[0]
    others = split_dominant(poles, lam)[1]
    right = float(np.max(others.real)) if others.size else -math.inf
    return DominantPoleDesign(
        plant=plant,
        lam=lam,
        m=float(m),
        kp=float(kp),
        ki=float(ki),
        kd=float(kd),
        poles=poles,
        zeros=zeros,
        cl_num=num / lead,
        cl_den=den / lead,
        nearest_zeros=_near_zeros(zeros, lam),
        pade_order=int(order),
        abscissa=max(right, chain_abscissa(plant, kp, ki, kd)),
    )
