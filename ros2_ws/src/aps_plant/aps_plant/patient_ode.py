"""The UVa/Padova patient's ODE right-hand side, on Python floats (simglucose's equations).

simglucose 0.2.11's ``T1DPatient.model`` evaluates the 13-state model on numpy scalars: each
of its ~150 arithmetic operations, ``np.tanh`` and the eagerly formatted ``logger.debug``
string of a dose above basal cost a numpy dispatch, about 50 µs per evaluation, and dopri5
evaluates it 13-19 times per simulated minute (75-85 % of a clinical study's time).
:func:`rhs` is the same function, term for term and in the same order of operations, on
Python floats with the parameters bound once (:func:`bind`); :class:`FastT1DPatient` is
simglucose's ``T1DPatient`` with it as the model, integrated by the same dopri5 at the same
1-min steps. The trajectories agree with simglucose's own to rounding (tests/test_patient_ode.py
compares a week with meals and boluses: relative difference of every state ≤ 1e-9).

State x (simglucose's order): 0-1 stomach solid/liquid [mg], 2 gut [mg], 3 plasma glucose
Gp [mg/kg], 4 tissue glucose Gt [mg/kg], 5 plasma insulin Ip [pmol/kg], 6 X (insulin action
on utilization) [pmol/L], 7 I' [pmol/L], 8 X^L (on production) [pmol/L], 9 liver insulin Il
[pmol/kg], 10-11 subcutaneous insulin Isc1, Isc2 [pmol/kg], 12 subcutaneous glucose Gs
[mg/kg]. Inputs: carbohydrate eaten CHO [g/min], insulin [U/min].
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from typing import Any

#: The parameters the right-hand side reads, in the order :func:`bind` packs them.
PARAMS = ("BW", "kmax", "kmin", "b", "d", "kabs", "f", "kp1", "kp2", "kp3", "Fsnc", "ke1",
          "ke2", "k1", "k2", "Vm0", "Vmx", "Km0", "m1", "m2", "m4", "m30", "ka1", "ka2", "kd",
          "Vi", "p2u", "Ib", "ki", "ksc")

Rhs = Callable[[float, Any, Any, Any, float, float], list[float]]


def bind(params: Any) -> Rhs:
    """The right-hand side ``f(t, x, action, params, last_Qsto, last_foodtaken) -> dx/dt``
    (simglucose's signature; its ``params`` argument is ignored) with ``params``' values
    (an object with the attributes :data:`PARAMS`, e.g. a row of simglucose's
    ``vpatient_params.csv``) bound as floats."""
    (bw, kmax, kmin, b, d_frac, kabs, f, kp1, kp2, kp3, fsnc, ke1, ke2, k1, k2, vm0, vmx, km0,
     m1, m2, m4, m30, ka1, ka2, kd, vi, p2u, ib, ki, ksc) = (
        float(getattr(params, k)) for k in PARAMS)
    tanh = math.tanh

    def rhs(_t: float, x: Any, action: Any, _params: Any, last_qsto: float,
            last_foodtaken: float) -> list[float]:
        x0, x1, x2, x3, x4, x5, x6, x7, x8, x9, x10, x11, x12 = x.tolist()
        d = action.CHO * 1000  # g -> mg
        insulin = action.insulin * 6000 / bw  # U/min -> pmol/kg/min
        qsto = x0 + x1
        dbar = last_qsto + last_foodtaken * 1000  # mg (simglucose issue #41)
        dx0 = -kmax * x0 + d
        if dbar > 0:
            aa = 5 / (2 * dbar * (1 - b))
            cc = 5 / (2 * dbar * d_frac)
            kgut = kmin + (kmax - kmin) / 2 * (
                tanh(aa * (qsto - b * dbar)) - tanh(cc * (qsto - d_frac * dbar)) + 2)
        else:
            kgut = kmax
        dx1 = kmax * x0 - x1 * kgut
        dx2 = kgut * x1 - kabs * x2
        rat = f * kabs * x2 / bw
        egpt = kp1 - kp2 * x3 - kp3 * x8
        et = ke1 * (x3 - ke2) if x3 > ke2 else 0
        dx3 = max(egpt, 0) + rat - fsnc - et - k1 * x3 + k2 * x4
        dx3 = (x3 >= 0) * dx3
        uidt = (vm0 + vmx * x6) * x4 / (km0 + x4)
        dx4 = -uidt + k1 * x3 - k2 * x4
        dx4 = (x4 >= 0) * dx4
        dx5 = -(m2 + m4) * x5 + m1 * x9 + ka1 * x10 + ka2 * x11
        it = x5 / vi
        dx5 = (x5 >= 0) * dx5
        dx6 = -p2u * x6 + p2u * (it - ib)
        dx7 = -ki * (x7 - it)
        dx8 = -ki * (x8 - x7)
        dx9 = -(m1 + m30) * x9 + m2 * x5
        dx9 = (x9 >= 0) * dx9
        dx10 = insulin - (ka1 + kd) * x10
        dx10 = (x10 >= 0) * dx10
        dx11 = kd * x10 - ka2 * x11
        dx11 = (x11 >= 0) * dx11
        dx12 = -ksc * x12 + ksc * x3
        dx12 = (x12 >= 0) * dx12
        return [dx0, dx1, dx2, dx3, dx4, dx5, dx6, dx7, dx8, dx9, dx10, dx11, dx12]

    return rhs


@functools.lru_cache(maxsize=1)
def fast_patient_class() -> type:
    """:class:`FastT1DPatient` (built on first use: simglucose is imported lazily)."""
    from scipy.integrate import ode
    from simglucose.patient.t1dpatient import T1DPatient

    class FastT1DPatient(T1DPatient):
        """simglucose's ``T1DPatient`` whose dopri5 integrates :func:`bind`'s right-hand
        side (same equations, same solver, same 1-min steps)."""

        def reset(self) -> None:
            super().reset()
            # Same integrator and initial value as simglucose's reset, another f.
            self._odesolver = ode(bind(self._params)).set_integrator("dopri5")
            self._odesolver.set_initial_value(self.init_state, self.t0)

    return FastT1DPatient
