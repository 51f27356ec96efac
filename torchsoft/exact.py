"""Elementary functions from +, -, *, / and exact bit operations, shared by the eager paths.

The native kernels compute the same functions with the same operations in the same order
(their one header, physics/exact_math.h), so the eager tensor path and the C++ kernel
round alike, bit for bit, where libm's and torch's transcendental functions differ in the
last bit. Here: Horner's rule for a power series, the series' coefficients, ln 2 split
for exact argument reduction, and 2^k from its bits.
"""

from __future__ import annotations

import math

import torch

from torchsoft.types import Tensor

INV_LN2 = 1.0 / math.log(2.0)
# ln 2 in two parts, the first with few enough bits that k * LN2_HI is exact for |k| < 2^8
# (float32) and 2^20 (float64)
LN2_HI = {torch.float32: 0.693145751953125, torch.float64: 6.93147180369123816490e-01}
LN2_LO = {torch.float32: 1.428606765330187e-06, torch.float64: 1.90821492927058770002e-10}
# exp(r) = sum_n r^n / n!, for |r| <= ln(2) / 2
EXP = {torch.float32: tuple(1.0 / math.factorial(n) for n in range(9)),
       torch.float64: tuple(1.0 / math.factorial(n) for n in range(17))}
# (exp(r) - 1) / r = sum_n r^n / (n + 1)!, to r^16 (float64)
EXPM1_OVER_R = tuple(1.0 / math.factorial(n + 1) for n in range(17))
# atanh(s) / s = sum_n z^n / (2n + 1), z = s^2 <= 0.0295
ATANH = {torch.float32: tuple(1.0 / (2 * n + 1) for n in range(5)),
         torch.float64: tuple(1.0 / (2 * n + 1) for n in range(11))}
# atan(t) / t = sum_n (-1)^n z^n / (2n + 1), z = t^2, to n = 10
ATAN = tuple((-1) ** n / (2 * n + 1) for n in range(11))
# atan(t) / t in z = t^2 for t <= tan(pi/8), to float32 accuracy (Cephes' atanf polynomial)
ATAN_F32 = (1.0, -3.33329491539e-1, 1.99777106478e-1, -1.38776856032e-1, 8.05374449538e-2)
# cos(h) and sin(h) / h in h^2, to h^12
COS = tuple((-1) ** n / math.factorial(2 * n) for n in range(7))
SINC = tuple((-1) ** n / math.factorial(2 * n + 1) for n in range(7))
# (integer type, mantissa bits, exponent bias) of each float type
FLOAT_BITS = {torch.float32: (torch.int32, 23, 127), torch.float64: (torch.int64, 52, 1023)}


def series(z: Tensor, coefficients: tuple[float, ...]) -> Tensor:
    """sum_n c_n z^n by Horner's rule."""
    out = torch.full_like(z, coefficients[-1])
    for c in coefficients[-2::-1]:
        out = out * z + c
    return out


def pow2(k: Tensor, dtype: torch.dtype) -> Tensor:
    """2^k of integer-valued k (a float tensor) as ``dtype``, built from its bits (k within
    the type's normal exponents)."""
    itype, mant, bias = FLOAT_BITS[dtype]
    return ((k.to(itype) + bias) << mant).view(dtype)


def sqrt(x: Tensor) -> Tensor:
    """The correctly rounded square root, as the native kernel's (and IEEE's). torch's own
    is not correctly rounded on every CPU: with torch 2.13 on an AVX2-only machine (AMD
    EPYC) about 20% of float32 and 1.4% of float64 results were one ulp off, while on
    AVX-512 they were exact for short tensors (on a Zen 5 EPYC about 1.4% of float64
    results of long, vectorised tensors are an ulp off too). float32 goes through
    float64: even an ulp-off double rounds to the correct float32 (53 > 2 * 24 + 2 bits).
    float64 keeps torch's (within an ulp).
    """
    if x.dtype == torch.float32:
        return torch.sqrt(x.double()).float()
    return torch.sqrt(x)
