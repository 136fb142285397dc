"""Is the hinge-passing resonance of 12 published hinges near 20 km/h real, or an artefact of the LPV/Ritz basis?

The ride study (benchmarks/hinge_effect.py) finds the 12-hinge published wheel at 20 km/h far worse
with the hinges passing than smeared. At 20 km/h the hinge-passing frequency 12 Omega / 2 pi is 25 Hz,
at the wheel hop. This script computes the steady hinge-passing response (no road, the quarter car
on the wheel, bilateral tread 1e7 N/m, 2 kN s/m) by two routes that share only the physics assembly
(mew.rolling's ground-frame matrices at the node angles):

* ``reduced``: the LPV model the FMU steps (mew.rolling.rolling_wheel, Ritz basis, 40 harmonics);
* ``full``: the unreduced discrete-hinge wheel (every ring harmonic, no Ritz basis) in second-order
  form, M q'' + D(psi) q' + K(psi) q = g(psi), with the quarter car added.

Both are solved for their periodic response by Hill's method (harmonic balance with the exact Fourier
series of the matrices in N psi, 3 x their degree harmonics; no time stepping), and the reduced one
also by the time-domain monodromy route (mew.rolling.periodic_response, the stepping). Printed per
speed: the hinge-passing frequency, the frozen pitch-mean hop mode (frequency, damping ratio) of each
model, the contact-force swing (peak to peak) of the periodic response, and the largest Floquet
growth rate of the reduced wheel + quarter car against its frozen one (a parametric resonance would
make the first exceed the second).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.rolling import with_quarter_car  # noqa: E402
from mew.errors import MewWarning  # noqa: E402
from mew.params import paper_wheel  # noqa: E402
from mew.rolling import _Assembler, floquet_exponents, periodic_response, rolling_wheel  # noqa: E402
from mew.system import kmh_to_omega  # noqa: E402
from vehicle.quarter_car import QuarterCar  # noqa: E402

K_T, C_T = 1e7, 2e3


def full_model(p, load: float, v: float, H: int, car: QuarterCar):
    """Node arrays (psi, M, D, K, g, F-row pieces) of the unreduced wheel + quarter car (module docstring).

    The same full-space equations as mew.rolling._tread_lpv before its projection on the Ritz basis."""
    omega = kmh_to_omega(v, p.R)
    asm = _Assembler(p, omega, H, True)
    asm0 = _Assembler(p, 0.0, H, True) if omega > 0 else asm
    b = asm.basis
    nr, n = b.n_ring, b.size
    iz = b.index("hub_z")
    N = p.hinges
    m = 2 * ((2 * H) // N) + 1
    psi = 2 * np.pi / N * np.arange(m) / m
    h = b.down_gradient(0.0)[0]
    h1 = b.down_gradient(0.0, 1)[0]
    h1[nr:] = 0.0
    qs, kgs = [], []
    for x in psi:
        Krr = asm0.at(x).S[:nr, :nr]
        q = np.zeros(n)
        q[:nr] = np.linalg.solve(Krr, -load * h[:nr])
        qs.append(q)
        kgs.append(-(load / float(b.r_down(0.0, q, 2)[0])) * np.outer(h1, h1))
    q_ref = np.mean(qs, axis=0)
    ez = np.zeros(n)
    ez[iz] = 1.0
    Ms, Ds, Ks, gs = [], [], [], []
    e = np.zeros(n + 1)
    e[iz], e[n] = 1.0, -1.0  # strut: hub minus body
    for x, kg in zip(psi, kgs):
        gr = asm.at(x)
        M2 = np.zeros((n + 1, n + 1))
        M2[:n, :n], M2[n, n] = gr.M, car.body_mass
        D2 = np.zeros_like(M2)
        D2[:n, :n] = gr.D + C_T * np.outer(h, h)
        D2 += car.damper_c * np.outer(e, e)
        K2 = np.zeros_like(M2)
        K2[:n, :n] = gr.S + kg + K_T * np.outer(h, h) + C_T * omega * np.outer(h, h1)
        K2 += car.spring_k * np.outer(e, e)
        g2 = np.zeros(n + 1)
        g2[:n] = -load * (ez + h) - gr.S @ q_ref
        Ms.append(M2)
        Ds.append(D2)
        Ks.append(K2)
        gs.append(g2)
    hq = np.r_[h, 0.0]
    h1q = np.r_[h1, 0.0]
    return psi, np.array(Ms), np.array(Ds), np.array(Ks), np.array(gs), hq, h1q, omega


def fourier(X: np.ndarray) -> dict[int, np.ndarray]:
    """Coefficients X_k of X(psi_j) = sum_k X_k e^{i k N psi_j} from m equally spaced nodes (m odd)."""
    m = X.shape[0]
    F = np.fft.fft(X, axis=0) / m
    d = (m - 1) // 2
    return {k: F[k % m] for k in range(-d, d + 1)}


def hill_full(psi, Ms, Ds, Ks, gs, hq, h1q, omega, N, P):
    """Periodic response of M q'' + D q' + K q = g by harmonic balance: contact force over one period."""
    w0 = N * omega
    Mh, Dh, Kh, gh = fourier(Ms), fourier(Ds), fourier(Ks), fourier(gs)
    n = Ms.shape[1]
    S = np.zeros(((2 * P + 1) * n, (2 * P + 1) * n), dtype=complex)
    rhs = np.zeros((2 * P + 1) * n, dtype=complex)
    for r in range(-P, P + 1):
        i = (r + P) * n
        if r in gh:
            rhs[i : i + n] = gh[r]
        for pp in range(-P, P + 1):
            k = r - pp
            if k not in Kh:
                continue
            j = (pp + P) * n
            S[i : i + n, j : j + n] = -(pp * w0) ** 2 * Mh[k] + 1j * pp * w0 * Dh[k] + Kh[k]
    Q = np.linalg.solve(S, rhs).reshape(2 * P + 1, n)
    t = np.linspace(0, 2 * np.pi / w0, 256, endpoint=False)
    ph = np.exp(1j * np.outer(t, np.arange(-P, P + 1) * w0))
    q = np.real(ph @ Q)
    qd = np.real(ph @ (Q * (1j * np.arange(-P, P + 1) * w0)[:, None]))
    return K_T * (q @ hq) + C_T * (qd @ hq + omega * (q @ h1q))


def hill_reduced(w, P):
    """Periodic response of x' = A x + b (the reduced LPV + quarter car) by harmonic balance: contact force."""
    N = w.hinges
    w0 = N * w.omega
    Ah, bh, Ch, dh = fourier(w.A), fourier(w.b), fourier(w.C), fourier(w.d)
    n = w.A.shape[1]
    S = np.zeros(((2 * P + 1) * n, (2 * P + 1) * n), dtype=complex)
    rhs = np.zeros((2 * P + 1) * n, dtype=complex)
    for r in range(-P, P + 1):
        i = (r + P) * n
        if r in bh:
            rhs[i : i + n] = -bh[r]
        S[i : i + n, i : i + n] += 1j * r * w0 * np.eye(n)
        for pp in range(-P, P + 1):
            k = r - pp
            if k in Ah:
                j = (pp + P) * n
                S[i : i + n, j : j + n] -= Ah[k]
    X = np.linalg.solve(S, rhs).reshape(2 * P + 1, n)
    jf = w.output_names.index("contact_force")
    t = np.linspace(0, 2 * np.pi / w0, 256, endpoint=False)
    f = np.zeros(t.size)
    for r in range(-P, P + 1):
        for k in Ch:
            f += np.real(Ch[k][jf] @ X[r + P] * np.exp(1j * (r + k) * w0 * t))
    for k in dh:
        f += np.real(dh[k][jf] * np.exp(1j * k * w0 * t))
    return f


def hop_mode(A: np.ndarray, hub: np.ndarray) -> tuple[float, float]:
    """(f [Hz], damping ratio) of the wheel-hop mode of a first-order matrix A: of the modes between
    15 and 45 Hz the one whose hub displacement (row ``hub`` on the state) is largest per unit
    state-norm."""
    lam, V = np.linalg.eig(A)
    f = np.abs(lam) / (2 * np.pi)
    sel = np.flatnonzero((f > 15) & (f < 45) & (lam.imag > 0))
    if not sel.size:
        return float("nan"), float("nan")
    part = np.abs(hub @ V[:, sel]) / np.linalg.norm(V[:, sel], axis=0)
    k = sel[int(np.argmax(part))]
    return float(f[k]), float(-lam[k].real / np.abs(lam[k]))


def _hub_index(p, H: int) -> int:
    """Index of the hub's vertical coordinate in the full model (the assembler's basis)."""
    return _Assembler(p, 0.0, H, True).basis.index("hub_z")


def first_order(M, D, K):
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    return np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ D]])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hinges", type=int, default=12)
    ap.add_argument("--speeds", type=float, nargs="+", default=[16.0, 18.0, 20.0, 22.0, 24.0, 28.0])
    ap.add_argument("--harmonics", type=int, default=40)
    ap.add_argument("--hop-only", action="store_true", help="only the frozen hop mode per speed (fast)")
    a = ap.parse_args(argv)
    warnings.simplefilter("ignore", MewWarning)
    car = QuarterCar()
    p = paper_wheel(a.hinges)
    load = car.static_load(p.hub_mass, p.ring_mass)
    print(f"# {a.hinges} published hinges, quarter car {car.body_mass:g} kg / {car.spring_k:g} N/m / {car.damper_c:g} "
          f"N s/m, load {load:.0f} N, bilateral tread {K_T:g} N/m {C_T:g} N s/m, {a.harmonics} harmonics")
    print("# km/h  passing_Hz | hop f_Hz, zeta: reduced  full | contact-force swing [N]: reduced Hill, reduced "
          "stepped, full Hill | Floquet max growth vs frozen [1/s]")
    t0 = time.perf_counter()
    for v in a.speeds:
        w = rolling_wheel(p, load, v, harmonics=a.harmonics, tread_stiffness=K_T, tread_damping=C_T)
        wq = with_quarter_car(w, car.body_mass, car.spring_k, car.damper_c)
        if a.hop_only:
            psi, Ms, Ds, Ks, gs, hq, h1q, om = full_model(p, load, v, a.harmonics, car)
            fr, zr = hop_mode(np.mean(wq.A, axis=0), np.mean(wq.C, axis=0)[wq.output_names.index("hub_z")])
            hub = np.zeros(2 * Ms.shape[1])
            hub[_hub_index(p, a.harmonics)] = 1.0
            ff, zf = hop_mode(first_order(Ms.mean(0), Ds.mean(0), Ks.mean(0)), hub)
            print(f"{v:6g} {wq.passing_hz:8.2f}   | {fr:6.2f} {zr:6.3f}  {ff:6.2f} {zf:6.3f}", flush=True)
            continue
        P = 3 * w.degree
        f_red = hill_reduced(wq, P)
        _, ys = periodic_response(wq, 64)
        f_step = ys[:, wq.output_names.index("contact_force")]
        psi, Ms, Ds, Ks, gs, hq, h1q, om = full_model(p, load, v, a.harmonics, car)
        f_full = hill_full(psi, Ms, Ds, Ks, gs, hq, h1q, om, a.hinges, P)
        fr, zr = hop_mode(np.mean(wq.A, axis=0), np.mean(wq.C, axis=0)[wq.output_names.index("hub_z")])
        nf = Ms.shape[1]
        hub = np.zeros(2 * nf)
        hub[_hub_index(p, a.harmonics)] = 1.0
        ff, zf = hop_mode(first_order(Ms.mean(0), Ds.mean(0), Ks.mean(0)), hub)
        fe = floquet_exponents(wq)
        frozen = max(float(np.linalg.eigvals(A).real.max()) for A in wq.A)
        print(f"{v:6g} {wq.passing_hz:8.2f}   | {fr:6.2f} {zr:6.3f}  {ff:6.2f} {zf:6.3f} | {np.ptp(f_red):9.1f} "
              f"{np.ptp(f_step):9.1f} {np.ptp(f_full):9.1f} | {fe.real.max():8.3f} vs {frozen:8.3f}", flush=True)
    print(f"# wall {time.perf_counter() - t0:.0f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
