"""SymPy derivation of the paper's model from Newton-Euler (layer L1).

* Translation: ``m p'' = R(phi, theta, psi) [0, 0, u1] - diag(K1, K2, K3) p' - m g e3 + m d``
  with the ZYX rotation ``R = Rz(psi) Ry(theta) Rx(phi)`` (thrust along the body z axis).
* Rotation: Euler's equations ``I w' + w x (I w) = tau - diag(K4, K5, K6) w + I d`` with the
  paper's simplification that the body rates ``w`` are the Euler-angle rates.

:func:`derive` returns the six accelerations; :func:`paper_equations` the six as printed;
:func:`difference` their difference, which simplifies to zero; :func:`numeric_rhs` a NumPy
right-hand side generated from the derivation (``lambdify``).
"""

import functools

import sympy as sp

__all__ = ["symbols", "derive", "paper_equations", "difference", "numeric_rhs",
           "rotation_zyx"]


@functools.lru_cache(maxsize=None)
def symbols():
    """The model's symbols, as a namespace dict."""
    pos = sp.symbols("x y z", real=True)
    ang = sp.symbols("phi theta psi", real=True)
    vel = sp.symbols("vx vy vz", real=True)
    rates = sp.symbols("dphi dtheta dpsi", real=True)
    u = sp.symbols("u1:5", real=True)
    d = sp.symbols("d1:7", real=True)
    m, g = sp.symbols("m g", positive=True)
    inertia = sp.symbols("I_x I_y I_z", positive=True)
    drag = sp.symbols("K1:7", nonnegative=True)
    return dict(pos=pos, ang=ang, vel=vel, rates=rates, u=u, d=d, m=m, g=g, I=inertia, K=drag)


def rotation_zyx(phi, theta, psi):
    """Body-to-inertial rotation ``Rz(psi) Ry(theta) Rx(phi)``."""
    rx = sp.Matrix([[1, 0, 0], [0, sp.cos(phi), -sp.sin(phi)], [0, sp.sin(phi), sp.cos(phi)]])
    ry = sp.Matrix([[sp.cos(theta), 0, sp.sin(theta)], [0, 1, 0],
                    [-sp.sin(theta), 0, sp.cos(theta)]])
    rz = sp.Matrix([[sp.cos(psi), -sp.sin(psi), 0], [sp.sin(psi), sp.cos(psi), 0], [0, 0, 1]])
    return rz * ry * rx


@functools.lru_cache(maxsize=None)
def derive():
    """The six accelerations ``(x'', y'', z'', phi'', theta'', psi'')`` from Newton-Euler."""
    S = symbols()
    m, g = S["m"], S["g"]
    u1, u2, u3, u4 = S["u"]
    K = S["K"]
    d = sp.Matrix(S["d"])
    thrust = rotation_zyx(*S["ang"]) * sp.Matrix([0, 0, u1])
    v = sp.Matrix(S["vel"])
    force = thrust - sp.diag(K[0], K[1], K[2]) * v - m * g * sp.Matrix([0, 0, 1])
    acc_lin = force / m + d[:3, 0]
    inertia = sp.diag(*S["I"])
    w = sp.Matrix(S["rates"])       # the paper's simplification: body rates = Euler rates
    tau = sp.Matrix([u2, u3, u4]) - sp.diag(K[3], K[4], K[5]) * w
    acc_ang = inertia.inv() * (tau - w.cross(inertia * w)) + d[3:, 0]
    return tuple(sp.expand(e) for e in list(acc_lin) + list(acc_ang))


@functools.lru_cache(maxsize=None)
def paper_equations():
    """The six accelerations exactly as printed in the paper."""
    S = symbols()
    phi, th, psi = S["ang"]
    vx, vy, vz = S["vel"]
    p, q, r = S["rates"]
    u1, u2, u3, u4 = S["u"]
    d1, d2, d3, d4, d5, d6 = S["d"]
    K1, K2, K3, K4, K5, K6 = S["K"]
    Ix, Iy, Iz = S["I"]
    m, g = S["m"], S["g"]
    c, s = sp.cos, sp.sin
    return (
        -K1 / m * vx + u1 / m * (c(phi) * s(th) * c(psi) + s(phi) * s(psi)) + d1,
        -K2 / m * vy + u1 / m * (c(phi) * s(th) * s(psi) - s(phi) * c(psi)) + d2,
        -K3 / m * vz + u1 / m * c(phi) * c(th) - g + d3,
        (Iy - Iz) / Ix * q * r - K4 / Ix * p + u2 / Ix + d4,
        (Iz - Ix) / Iy * p * r - K5 / Iy * q + u3 / Iy + d5,
        (Ix - Iy) / Iz * p * q - K6 / Iz * r + u4 / Iz + d6,
    )


@functools.lru_cache(maxsize=None)
def difference():
    """Derived minus printed, expanded (and simplified where the expansion is not zero): six
    zeros when the derivation reproduces the paper. Both sides are polynomials in the same
    sines, cosines and quotients, so the expansion is zero when they agree (0.01 s, against
    0.4 s for ``simplify`` of each difference)."""
    out = []
    for a, b in zip(derive(), paper_equations()):
        e = sp.expand(a - b)
        out.append(e if e == 0 else sp.simplify(e))
    return tuple(out)


@functools.lru_cache(maxsize=None)
def numeric_rhs():
    """NumPy right-hand side generated from :func:`derive`.

    Returns
    -------
    callable
        ``f(x, u, d, p) -> ndarray (n, 12)`` with ``x`` (n, 12), ``u`` (n, 4), ``d`` (n, 6) and
        ``p`` a :class:`ftcanalysis.params.VehicleParams`.
    """
    import numpy as np

    S = symbols()
    args = (list(S["pos"]) + list(S["ang"]) + list(S["vel"]) + list(S["rates"]) + list(S["u"])
            + list(S["d"]) + [S["m"], S["g"], *S["I"], *S["K"]])
    acc = sp.lambdify(args, list(derive()), modules="numpy")

    def f(x, u, d, p):
        x, u, d = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (x, u, d))
        params = [p.mass, p.g, p.Ix, p.Iy, p.Iz, p.K1, p.K2, p.K3, p.K4, p.K5, p.K6]
        cols = [x[:, i] for i in range(12)] + [u[:, i] for i in range(4)]
        cols += [d[:, i] for i in range(6)]
        a = acc(*cols, *params)
        a = [np.broadcast_to(ai, x[:, 0].shape) for ai in a]
        return np.column_stack([x[:, 6:12], np.column_stack(a)])

    return f
