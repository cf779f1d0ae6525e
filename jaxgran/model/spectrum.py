"""The linear spectrum of the loaded static state: normal modes of a set-up
and the band structure of periodic chains (docs/physics.md, "Linear spectrum").

About the static state (`static_state`: contact c carries F0_c, overlap
delta0_c), small displacements u of the beads obey M u'' = -K u, with M the
diagonal of the bead masses and K the Hessian of the contact energy
sum_c U_c(delta_c) at the static overlaps. In 1-D, K is tridiagonal: contact
c adds its stiffness

    K_c = d^2 U_c / d delta^2 (delta0_c) = dF_c/d delta at F0_c,

(3/2) A_c^(2/3) F0_c^(1/3) for Hertz, to the diagonal entries of its two
bodies and -K_c to the entry between them (a wall is a fixed body: the wall
contact adds K_c to the last bead's diagonal only). The normal modes solve the
generalized eigenproblem K u = omega^2 M u, done as the symmetric problem
(M^-1/2 K M^-1/2) w = omega^2 w, u = M^-1/2 w. K_c is taken from the law's
own energy by automatic differentiation (its `potential`, twice), so any
contact law (`Hertz`, `PowerLaw`, one of your own) gives its spectrum.

Sources: G. Theocharis, M. Kavousanakis, P. G. Kevrekidis, C. Daraio,
M. A. Porter, I. G. Kevrekidis, Phys. Rev. E 80, 066601 (2009) (the linear
spectrum of Hertzian chains, defect modes, participation ratios);
N. Boechler, G. Theocharis, S. Job, P. G. Kevrekidis, M. A. Porter, C. Daraio,
Phys. Rev. Lett. 104, 244302 (2010) (the diatomic chain's bands and gap);
L. Brillouin, *Wave Propagation in Periodic Structures* (1946), ch. 1 (the
monoatomic and diatomic lattices).
"""

from __future__ import annotations

from collections.abc import Sequence

import equinox as eqx
import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from .._checks import is_concrete
from .chain import Segment, Setup, body_masses, contact_law, static_contact_forces
from .contact import AbstractContact, ContactPairs, Hertz, effective_modulus, effective_radius

__all__ = ["Dispersion", "Modes", "dispersion", "modes"]


def law_stiffness(law: AbstractContact, delta0):
    """K_c = d^2 U_c / d delta^2 at the overlaps `delta0`, N/m, from the law's
    energy. U is a sum of one term per contact, so its Hessian is diagonal and
    equals the Hessian applied to a vector of ones (one forward-over-reverse pass)."""
    grad = jax.grad(lambda d: jnp.sum(law.potential(d)))
    return jax.jvp(grad, (delta0,), (jnp.ones_like(delta0),))[1]


def participation_ratio(shapes):
    """P_j = (sum_i u_ij^2)^2 / sum_i u_ij^4 of each column j, the number of
    beads a mode moves: 1 for one bead, 2N/3 for a standing sine wave on N beads
    (Theocharis et al. 2009)."""
    s2 = jnp.sum(shapes**2, axis=0)
    return s2**2 / jnp.sum(shapes**4, axis=0)


@jax.custom_jvp
def tridiagonal_eigenvalues(d, e):
    """Eigenvalues (ascending) of the symmetric tridiagonal matrix with diagonal
    `d` and off-diagonal `e`, by bisection; differentiable by Hellmann-Feynman."""
    if e.size == 0:
        return d
    return jax.scipy.linalg.eigh_tridiagonal(d, e, eigvals_only=True)


def _eigenvector(d, e, lam):
    """The unit eigenvector of eigenvalue `lam`: two steps of inverse iteration,
    shifted off `lam` by a round-off's worth so the solve is not exactly singular."""
    scale = jnp.max(jnp.abs(d)) + 2 * jnp.max(jnp.abs(e))
    shift = lam + 1e-13 * scale
    dl = jnp.concatenate([jnp.zeros(1), e])
    du = jnp.concatenate([e, jnp.zeros(1)])
    x = jnp.ones((d.shape[0], 1)) / jnp.sqrt(d.shape[0]) + 1e-3 * jnp.cos(jnp.arange(d.shape[0]))[:, None]
    for _ in range(2):
        x = jax.lax.linalg.tridiagonal_solve(dl, d - shift, du, x)
        x = x / jnp.linalg.norm(x)
    return x[:, 0]


@tridiagonal_eigenvalues.defjvp
def _tridiagonal_eigenvalues_jvp(primals, tangents):
    d, e = primals
    dd, de = tangents
    lam = tridiagonal_eigenvalues(d, e)
    if e.size == 0:
        return lam, dd

    def one(lam_j):
        v = jax.lax.stop_gradient(_eigenvector(d, e, lam_j))
        return jnp.sum(v * v * dd) + 2.0 * jnp.sum(v[:-1] * v[1:] * de)

    return lam, jax.lax.map(one, lam, batch_size=min(64, lam.shape[0]))


def _omega(lam):
    # a zero mode comes out as +- round-off of the largest eigenvalue: clip to 0 (its derivative is not defined)
    return jnp.sqrt(jnp.maximum(lam, 0.0))


class Modes(eqx.Module):
    """The normal modes of a set-up's loaded static state (`modes`), in
    increasing frequency. The bodies are the beads 1..N (row i of `shapes` is
    bead i + 1); the striker is not one of them (see `modes`).

    Attributes:
        omega: angular frequencies omega_j, rad/s, shape (N,).
        frequencies_hz: omega_j / (2 pi), Hz.
        shapes: mass-normalised mode shapes u_ij (displacement of bead i + 1 in
            mode j, column j; u_j^T M u_j = 1), kg^(-1/2), shape (N, N); None
            with `modes(setup, shapes=False)`.
        participation: participation ratio P_j = (sum_i u_ij^2)^2 / sum_i u_ij^4,
            beads (1: one bead moves; 2N/3: a sine wave over the chain); None
            without shapes.
        stiffness: K_c = dF/d delta at the static force of contacts 1..n_contacts-1
            (bead-bead, then the wall's), N/m: contact c of the set-up is entry c - 1.
        masses: bead masses, kg, shape (N,).
        static_force: F0_c of the same contacts, N.
        labels: the contact group of each of those contacts (`Setup.contact_labels`) (static).

    Example:
        ```python
        setup = jg.presets.fig2()  # 2.38 N magnet and gravity: every contact is loaded
        m = jg.modes(setup)
        print(f"{m.frequencies_hz.size} modes, {float(m.frequencies_hz[0]) / 1e3:.3f} to "
              f"{float(m.frequencies_hz[-1]) / 1e3:.2f} kHz")
        j = int(np.argmin(m.participation))
        print(f"the most localised mode: {float(m.frequencies_hz[j]) / 1e3:.2f} kHz over "
              f"{float(m.participation[j]):.2f} beads")
        # mass-normalised: U^T M U = 1
        assert np.allclose(m.shapes.T @ (m.masses[:, None] * m.shapes), np.eye(m.shapes.shape[1]), atol=1e-9)
        ```
    """

    omega: Float[Array, " N"]
    frequencies_hz: Float[Array, " N"]
    shapes: Float[Array, "N N"] | None
    participation: Float[Array, " N"] | None
    stiffness: Float[Array, " C"]
    masses: Float[Array, " N"]
    static_force: Float[Array, " C"]
    labels: tuple[str, ...] = eqx.field(static=True)

    def localised(self, below: float = 5.0):
        """Indices of the modes whose participation ratio is below `below` beads
        (default 5: a mode over a few beads, a defect's or an interface's)."""
        if self.participation is None:
            raise ValueError("Modes.localised: these modes were computed without shapes (modes(shapes=False)), "
                             "so without participation ratios; call modes(setup) with shapes")
        return np.flatnonzero(np.asarray(self.participation) < below)


def _check_closed(where: str, K, F0, labels, first_index: int) -> None:
    """Refuse a contact with zero stiffness at rest: it does not couple its
    bodies, the linearisation about the static state breaks there."""
    if not is_concrete(K):
        return
    K = np.asarray(K)
    bad = np.flatnonzero(~(K > 0))
    if bad.size == 0:
        return
    c = int(bad[0])
    raise ValueError(
        f"{where}: contact {c + first_index} ({labels[c]!r}) has zero stiffness at rest (static force "
        f"{float(np.asarray(F0)[c]):.6g} N, K = {float(K[c]):.6g} N/m): a spectrum asked of a chain with open "
        f"contacts at rest ({int(bad.size)} of {K.size}). A Hertz contact is only stiff when loaded: add a "
        "precompression (magnetic_force, gravity or forces) that loads every contact against the wall")


def chain_matrices(setup: Setup):
    """(masses (N,), diagonal (N,), off-diagonal (N-1,), K, F0, labels) of the
    beads' stiffness matrix (module doc); the striker's contact is left out."""
    law = contact_law(setup)
    F0 = static_contact_forces(setup)
    K_all = law_stiffness(law, law.static_overlap(F0))
    K, F0 = K_all[1:], F0[1:]
    labels = setup.contact_labels()[1:]
    n = setup.n_beads
    m = body_masses(setup)[1:]
    diag = jnp.zeros(n).at[:-1].add(K[: n - 1]).at[1:].add(K[: n - 1])
    if setup.wall is not None:
        diag = diag.at[-1].add(K[-1])
    return m, diag, -K[: n - 1], K, F0, labels


def modes(setup: Setup, *, shapes: bool = True) -> Modes:
    """The normal modes of the loaded static state of `setup` (module doc):

        K u = omega^2 M u,  K = Hessian of sum_c U_c at delta0 (tridiagonal),
        K_c = d^2 U_c/d delta^2 (delta0_c) = (3/2) A_c^(2/3) F0_c^(1/3) (Hertz),

    solved as the symmetric eigenproblem of M^-1/2 K M^-1/2: with `shapes`
    (default) a dense `jnp.linalg.eigh`, O(N^3) (a second for 2,000 beads);
    with `shapes=False` the frequencies only, by bisection on the tridiagonal
    (`jax.scipy.linalg.eigh_tridiagonal`), O(N^2) (`shapes` and
    `participation` are then None). Differentiable in every parameter of the
    set-up (jvp and grad), except at a degenerate or a zero frequency; without
    shapes the derivative is d omega^2 = w^T dD w (Hellmann-Feynman), w from
    two steps of inverse iteration, mode by mode.

    Rules: the striker is not a body of the spectrum. It rests on bead 1 with
    zero overlap and zero force (`static_contact_forces`), so its contact has
    zero stiffness for any law that is not stiff at touching (Hertz, `PowerLaw`);
    the modes are those of beads 1..N, bead 1's face free. A wall is a fixed
    body. A chain without a wall carries no load (a `Setup` refuses one), so its
    Hertz contacts are open; with a law stiff at touching it has a zero mode
    (omega = 0, the rigid translation, P = N). Every bead-bead and wall contact
    must be stiff at rest: one with zero stiffness (a Hertz contact with no
    static force: the fig1 or fig2 column with neither gravity nor magnet) is
    refused with an error that names it, before the eigensolve (on concrete
    values: under `jax.jit` the check cannot look, and such a contact gives a
    mode of the chain cut there). The dissipation and the drives play no part:
    these are the modes of the conservative chain about its static state.

    Sources: Theocharis et al., PRE 80, 066601 (2009); Boechler et al., PRL
    104, 244302 (2010).

    Example:
        ```python
        # 30 steel beads on a wall under a 1 N magnet, no gravity: a fixed-free chain of equal springs
        steel, d, mass = jg.materials.ss316(), 4.76e-3, 0.45e-3  # m, kg
        setup = jg.Setup(jg.Striker(mass, 0.1, steel), [jg.Segment(steel, 30, d, mass)], jg.Wall(steel),
                         magnetic_force=1.0)
        m = jg.modes(setup)
        K = float(m.stiffness[0])  # (3/2) A^(2/3) F0^(1/3), N/m
        edge = 2 * np.sqrt(K / mass) / (2 * np.pi)  # the monoatomic band edge, Hz
        print(f"K = {K:.4g} N/m; highest mode {float(m.frequencies_hz[-1]) / 1e3:.2f} kHz, "
              f"band edge {edge / 1e3:.2f} kHz")
        # d f_1 / d F_magnet by forward mode: every K_c scales as F0^(1/3), so f as F^(1/6)
        def f1(F):
            s = jg.Setup(setup.striker, setup.segments, setup.wall, magnetic_force=F)
            return jg.modes(s).frequencies_hz[0]
        f, df = jax.jvp(f1, (1.0,), (1.0,))
        print(f"f_1 = {float(f):.2f} Hz, df_1/dF = {float(df):.3f} Hz/N = f_1 / (6 F)")
        assert np.isclose(float(df), float(f) / 6.0, rtol=1e-9)
        ```
    """
    if not isinstance(setup, Setup):
        raise ValueError(f"modes: setup must be a Setup, got {type(setup).__name__}")
    m, diag, off, K, F0, labels = chain_matrices(setup)
    _check_closed("modes", K, F0, labels, first_index=1)
    s = 1.0 / jnp.sqrt(m)
    d, e = diag * s * s, off * s[:-1] * s[1:]
    if not shapes:
        omega = _omega(tridiagonal_eigenvalues(d, e))
        return Modes(omega, omega / (2 * jnp.pi), None, None, K, m, F0, labels)
    D = jnp.diag(d)
    if off.size:
        D = D + jnp.diag(e, 1) + jnp.diag(e, -1)
    lam, w = jnp.linalg.eigh(D)
    # one sign per mode (largest component positive): a reproducible output, without changing any modulus
    big = jnp.take_along_axis(w, jnp.argmax(jnp.abs(w), axis=0)[None], axis=0)
    w = w * jnp.where(big < 0, -1.0, 1.0)
    shapes = w * s[:, None]
    omega = _omega(lam)
    return Modes(omega, omega / (2 * jnp.pi), shapes, participation_ratio(shapes), K, m, F0, labels)


# ---- periodic chains ------------------------------------------------------------------


class Dispersion(eqx.Module):
    """The band structure omega(k) of a periodic chain (`dispersion`).

    Attributes:
        k: Bloch wavenumbers, rad/m, shape (n_k,).
        omega: omega_b(k), rad/s, shape (n_k, n), branch b in increasing order.
        frequencies_hz: omega / (2 pi), Hz.
        band_edges: the lower and upper edge of each branch, rad/s, shape (n, 2):
            omega_b at k = 0 and at k = pi/a (a 1-D band is monotone between them).
        cell_length: a, the sum of the cell's bead diameters, m.
        stiffness: K_c of the cell's contacts (contact c joins bead c and c + 1,
            the last one bead n and the next cell's bead 1), N/m.
        masses: the cell's bead masses, kg.

    Example:
        ```python
        steel, ptfe, d = jg.materials.ss316(), jg.materials.ptfe(), 4.76e-3
        cell = [jg.Segment(steel, 1, d, 0.45e-3, name="steel"), jg.Segment(ptfe, 1, d, 0.123e-3, name="ptfe")]
        disp = jg.dispersion(cell, 2.0)  # a steel-PTFE dimer chain under 2 N
        (ac_lo, ac_hi), (op_lo, op_hi) = np.asarray(disp.band_edges) / (2 * np.pi * 1e3)
        print(f"acoustic {ac_lo:.2f}-{ac_hi:.2f} kHz, gap, optical {op_lo:.2f}-{op_hi:.2f} kHz")
        ```
    """

    k: Float[Array, " K"]
    omega: Float[Array, "K n"]
    frequencies_hz: Float[Array, "K n"]
    band_edges: Float[Array, "n 2"]
    cell_length: Float[Array, ""]
    stiffness: Float[Array, " n"]
    masses: Float[Array, " n"]


def _cell_pairs(cell: tuple[Segment, ...]):
    """(masses, ContactPairs, diameters) of the cell's beads and its n contacts
    (bead c with bead c + 1, cyclically)."""
    def per_bead(s, x):
        return jnp.broadcast_to(x, (s.count,))

    m = jnp.concatenate([per_bead(s, s.bead_mass) for s in cell])
    E = jnp.concatenate([per_bead(s, s.material.E) for s in cell])
    nu = jnp.concatenate([per_bead(s, s.material.nu) for s in cell])
    d = jnp.concatenate([per_bead(s, s.diameter) for s in cell])
    E2, nu2, R, m2 = jnp.roll(E, -1), jnp.roll(nu, -1), d / 2, jnp.roll(m, -1)
    pairs = ContactPairs(effective_modulus(E, nu, E2, nu2), effective_radius(R, jnp.roll(R, -1)), m * m2 / (m + m2))
    return m, pairs, d


def _bloch_eigenvalues(m, K, a, k):
    """omega^2 of the Bloch problem at each k: H(k) U = omega^2 M U with
    H_pp += K_c, H_qq += K_c, H_pq -= K_c e^{i k a w_c}, H_qp its conjugate, for
    contact c between bead p = c and q = c + 1 (mod n), w_c = 1 where it crosses
    into the next cell."""
    n = m.shape[0]
    p = np.arange(n)
    q = (p + 1) % n
    crosses = (p == n - 1).astype(float)
    s = 1.0 / jnp.sqrt(m)

    def one(kk):
        phase = jnp.exp(1j * kk * a * crosses)
        H = jnp.zeros((n, n), dtype=complex)
        H = H.at[p, p].add(K).at[q, q].add(K)
        H = H.at[p, q].add(-K * phase).at[q, p].add(-K * jnp.conj(phase))
        return jnp.linalg.eigvalsh(H * (s[:, None] * s[None, :]))

    return jax.vmap(one)(k)


def dispersion(unit_cell: Sequence[Segment], precompression, k=None, *, contact: AbstractContact | None = None,
               n_k: int = 101) -> Dispersion:
    """The band structure omega(k) of an infinite chain repeating `unit_cell`
    under a static force `precompression` F0 on every contact:

        H(k) U = omega^2 M U,  K_c = d^2 U_c/d delta^2 at delta0(F0)
        (Hertz: K_c = (3/2) A_c^(2/3) F0^(1/3)),

    the Bloch problem of one cell (n beads, n contacts: each bead with the next,
    the last with the first bead of the next cell, phase e^{i k a}). Closed
    forms: monoatomic omega = 2 sqrt(K/m) |sin(k a / 2)|; diatomic (equal
    contacts) acoustic band [0, sqrt(2K/m_heavy)], optical band
    [sqrt(2K/m_light), sqrt(2K (1/m1 + 1/m2))] (Brillouin 1946; Boechler et al.,
    PRL 104, 244302 (2010)). Differentiable in the cell's parameters and F0
    (not at omega = 0).

    Args:
        unit_cell: the cell's beads, in order, as `Segment`s (a segment of
            count n is n beads of it; per-bead diameters, masses, E allowed).
            The contacts are those of two spheres (materials and radii of both).
        precompression: F0 > 0, N (one value: in a 1-D chain without body
            forces every contact carries the same force).
        k: Bloch wavenumbers, rad/m (default: `n_k` points on [0, pi/a]).
        contact: the contact law (default `Hertz()`); its parameters one value,
            or one per cell contact.
        n_k: how many k on [0, pi/a] when `k` is not given.

    Example:
        ```python
        steel, d, m = jg.materials.ss316(), 4.76e-3, 0.45e-3  # m, kg
        disp = jg.dispersion([jg.Segment(steel, 1, d, m)], 1.0)  # monoatomic steel chain under 1 N
        K = float(disp.stiffness[0])
        print(f"K = {K:.4g} N/m; band edge {float(disp.band_edges[0, 1]) / (2e3 * np.pi):.2f} kHz")
        assert np.isclose(float(disp.band_edges[0, 1]), 2 * np.sqrt(K / m), rtol=1e-12)  # 2 sqrt(K/m)
        ```
    """
    cell = (unit_cell,) if isinstance(unit_cell, Segment) else tuple(unit_cell)
    if len(cell) == 0:
        raise ValueError("dispersion: unit_cell is empty; give the cell's beads as one or more Segment")
    for s in cell:
        if not isinstance(s, Segment):
            raise ValueError(f"dispersion: unit_cell must hold Segment objects (the cell's beads), got {s!r}")
    F = jnp.asarray(precompression, dtype=float)
    if F.shape != ():
        raise ValueError(f"dispersion: precompression must be one value, N, got shape {F.shape}")
    if is_concrete(F) and not float(F) > 0:
        raise ValueError(f"dispersion: precompression must be > 0 N, got {float(F)!r}: an unloaded Hertz contact "
                         "has zero stiffness, and the chain no linear spectrum")
    if not isinstance(n_k, int) or n_k < 2:
        raise ValueError(f"dispersion: n_k must be an integer >= 2, got {n_k!r}")
    law = (Hertz() if contact is None else contact)
    if not isinstance(law, AbstractContact):
        raise ValueError(f"dispersion: contact must be a contact law instance (e.g. Hertz()), got {law!r}")
    m, pairs, d = _cell_pairs(cell)
    law = law.bind(pairs)
    F0 = jnp.broadcast_to(F, m.shape)
    K = law_stiffness(law, law.static_overlap(F0))
    labels = tuple(f"{s.name}[{i}]" for s in cell for i in range(s.count))
    _check_closed("dispersion", K, F0, [f"{labels[c]}|{labels[(c + 1) % len(labels)]}" for c in range(len(labels))],
                  first_index=0)
    a = jnp.sum(d)
    if k is None:
        k = jnp.linspace(0.0, 1.0, n_k) * jnp.pi / a
    else:
        k = jnp.atleast_1d(jnp.asarray(k, dtype=float))
        if k.ndim != 1 or k.size == 0:
            raise ValueError(f"dispersion: k must be a 1-D array of wavenumbers, rad/m, got shape {k.shape}")
        if is_concrete(k) and not np.all(np.isfinite(np.asarray(k))):
            raise ValueError("dispersion: k must be finite, rad/m")
    omega = _omega(_bloch_eigenvalues(m, K, a, k))
    ends = _omega(_bloch_eigenvalues(m, K, a, jnp.stack([jnp.zeros(()), jnp.pi / a])))
    edges = jnp.stack([jnp.min(ends, axis=0), jnp.max(ends, axis=0)], axis=1)
    return Dispersion(k, omega, omega / (2 * jnp.pi), edges, a, K, m)


def segment_bands(setup: Setup) -> dict:
    """The bulk band of each segment's periodic chain at its own static forces:
    {segment name: {"beads", "static_force" (lowest, highest over its internal
    contacts, N), "band_top_hz" (2 sqrt(K/m) / (2 pi) at those forces, Hz)}},
    or {"beads", "reason"} where no band is defined (one bead: no internal
    contact; per-bead values or per-contact law parameters: not periodic). A monoatomic chain passes
    [0, 2 sqrt(K/m)]; under gravity F0, hence K, grows along the segment, so
    its top spans a range. Computed by `dispersion` of the segment's bead.

    Example:
        ```python
        from jaxgran.model.spectrum import segment_bands
        for name, band in segment_bands(jg.presets.fig2()).items():
            print(name, band)  # the magnet is one bead: no band
        ```
    """
    F0 = np.asarray(static_contact_forces(setup))
    out, start = {}, 1
    for s in setup.segments:
        contacts = range(start, start + s.count - 1)  # contact c joins bodies c and c + 1
        start += s.count
        if s.count < 2:
            out[s.name] = {"beads": s.count, "reason": "one bead: no internal contact"}
            continue
        per_contact = any(np.ndim(x) for x in jax.tree_util.tree_leaves(setup.contact))
        if per_contact or any(np.ndim(x) for x in (s.diameter, s.bead_mass, s.material.E)):
            out[s.name] = {"beads": s.count, "reason": "per-bead values: not a periodic chain"}
            continue
        F = (float(F0[contacts].min()), float(F0[contacts].max()))
        if not F[0] > 0:
            out[s.name] = {"beads": s.count, "reason": "an internal contact carries no static force"}
            continue
        bead = Segment(s.material, 1, s.diameter, s.mass, name=s.name)
        tops = tuple(float(dispersion([bead], f, contact=setup.contact, n_k=2).band_edges[0, 1]) / (2 * np.pi)
                     for f in F)
        out[s.name] = {"beads": s.count, "static_force": F, "band_top_hz": tops}
    return out
