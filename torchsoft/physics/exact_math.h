// Elementary functions from +, -, *, / and exact bit operations, as torchsoft/exact.py
// and its users compute them (quaternion.py, volume.py, control/neural.py): the same
// coefficients, the same operations in the same order, so that the kernels and the eager
// paths round alike bit for bit, in every SIMD lane. Compiled with -ffp-contract=off.
#pragma once
#include <cmath>
#include <cstdint>

// The series the eager path uses (torchsoft/exact.py), coefficients of z^0, z^1, ... as Python
// floats (doubles), each cast to T as torch casts a scalar: atan(t)/t in z = t^2 to t^20
// (float64) or atan's float32 polynomial for t <= tan(pi/8), and cos h, sin(h)/h in
// z = h^2 to h^12. Only + and *: every lane rounds the same way.
constexpr double kAtan[11] = {1.0, -1.0 / 3, 1.0 / 5, -1.0 / 7, 1.0 / 9, -1.0 / 11,
                              1.0 / 13, -1.0 / 15, 1.0 / 17, -1.0 / 19, 1.0 / 21};
constexpr double kAtanF32[5] = {1.0, -3.33329491539e-1, 1.99777106478e-1, -1.38776856032e-1,
                                8.05374449538e-2};
constexpr double kCos[7] = {1.0, -1.0 / 2, 1.0 / 24, -1.0 / 720, 1.0 / 40320,
                            -1.0 / 3628800, 1.0 / 479001600};
constexpr double kSinc[7] = {1.0, -1.0 / 6, 1.0 / 120, -1.0 / 5040, 1.0 / 362880,
                             -1.0 / 39916800, 1.0 / 6227020800.0};

// sum_n c[n] z^n by Horner's rule, as exact.series.
template <typename T, int N>
inline T series(T z, const double (&c)[N]) {
  T out = (T)c[N - 1];
  for (int n = N - 2; n >= 0; --n) out = out * z + (T)c[n];
  return out;
}

// x^(-nu) (minus_nu = -nu) by exact bit operations, +, -, * and /, as volume.pow_neg:
// x = m 2^e with m in [sqrt(1/2), sqrt(2)), ln m by the series of atanh, exp(t) as 2^k exp(r).
constexpr double kPowMin = 1e-6;
constexpr double kAtanhF32[5] = {1.0, 1.0 / 3, 1.0 / 5, 1.0 / 7, 1.0 / 9};
constexpr double kAtanh[11] = {1.0, 1.0 / 3, 1.0 / 5, 1.0 / 7, 1.0 / 9, 1.0 / 11,
                               1.0 / 13, 1.0 / 15, 1.0 / 17, 1.0 / 19, 1.0 / 21};
constexpr double kExpF32[9] = {1.0, 1.0, 1.0 / 2, 1.0 / 6, 1.0 / 24, 1.0 / 120, 1.0 / 720,
                               1.0 / 5040, 1.0 / 40320};
constexpr double kExp[17] = {1.0, 1.0, 1.0 / 2, 1.0 / 6, 1.0 / 24, 1.0 / 120, 1.0 / 720,
                             1.0 / 5040, 1.0 / 40320, 1.0 / 362880, 1.0 / 3628800,
                             1.0 / 39916800, 1.0 / 479001600, 1.0 / 6227020800.0,
                             1.0 / 87178291200.0, 1.0 / 1307674368000.0,
                             1.0 / 20922789888000.0};
template <typename T> struct PowBits;
template <> struct PowBits<float> {
  using U = uint32_t;
  static constexpr int kMant = 23;
  static constexpr U kBias = 127;
  static constexpr double kLn2Hi = 0.693145751953125, kLn2Lo = 1.428606765330187e-06;
};
template <> struct PowBits<double> {
  using U = uint64_t;
  static constexpr int kMant = 52;
  static constexpr U kBias = 1023;
  static constexpr double kLn2Hi = 6.93147180369123816490e-01, kLn2Lo = 1.90821492927058770002e-10;
};
// Written to vectorise on AVX2 as on AVX-512: unsigned shifts of the bits (x > 0) and
// 32-bit integer exponents.
template <typename T>
inline T pow_neg(T x, T minus_nu) {
  using B = PowBits<T>;
  using U = typename B::U;
  constexpr bool f32 = sizeof(T) == 4;
  x = x > (T)kPowMin ? x : (T)kPowMin;
  const U bits = __builtin_bit_cast(U, x);  // memcpy would keep x in memory
  int32_t e = (int32_t)(bits >> B::kMant) - (int32_t)B::kBias;
  const U mbits = (bits & ((((U)1) << B::kMant) - 1)) | (B::kBias << B::kMant);
  T m = __builtin_bit_cast(T, mbits);
  const bool big = m > (T)1.4142135623730951;
  m = big ? m * (T)0.5 : m;
  e = big ? e + 1 : e;
  const T s = (m - (T)1) / (m + (T)1);
  const T z = s * s;
  T atanh_series, exp_series;
  if constexpr (f32) atanh_series = series(z, kAtanhF32);
  else atanh_series = series(z, kAtanh);
  const T log_x = (T)e * (T)0.6931471805599453 + (T)2 * s * atanh_series;
  const T t = minus_nu * log_x;
  const T k = std::floor(t * (T)1.4426950408889634 + (T)0.5);
  const int32_t ki = (int32_t)k;  // |k| < 400
  const T r = (t - k * (T)B::kLn2Hi) - k * (T)B::kLn2Lo;
  if constexpr (f32) exp_series = series(r, kExpF32);
  else exp_series = series(r, kExp);
  const U kbits = (U)(ki + (int32_t)B::kBias) << B::kMant;
  return exp_series * __builtin_bit_cast(T, kbits);
}

// 1/(n+1)! for n = 0..16: exp(r) - 1 = r (1 + r/2 + r^2/6 + ...), as exact.EXPM1_OVER_R
constexpr double kExpM1[17] = {1.0, 1.0 / 2, 1.0 / 6, 1.0 / 24, 1.0 / 120, 1.0 / 720,
                               1.0 / 5040, 1.0 / 40320, 1.0 / 362880, 1.0 / 3628800,
                               1.0 / 39916800, 1.0 / 479001600, 1.0 / 6227020800.0,
                               1.0 / 87178291200.0, 1.0 / 1307674368000.0,
                               1.0 / 20922789888000.0, 1.0 / 355687428096000.0};
constexpr double kTanhClip = 20.0;

// tanh in float64 as control.neural.tanh_exact: tanh |x| = m / (m + 2), m = exp(2|x|) - 1
// = 2^k (exp(r) - 1) + (2^k - 1), |x| clipped to 20 (NaN too).
inline double tanh_exact(double x) {
  using B = PowBits<double>;
  double a = std::fabs(x);
  a = a < kTanhClip ? a : kTanhClip;  // NaN -> the clip
  const double t = 2.0 * a;
  const double k = std::floor(t * 1.4426950408889634 + 0.5);
  const double r = (t - k * B::kLn2Hi) - k * B::kLn2Lo;
  const double scale = __builtin_bit_cast(double, (uint64_t)((int64_t)k + 1023) << 52);
  const double m = scale * (r * series(r, kExpM1)) + (scale - 1.0);
  const double y = m / (m + 2.0);
  return x < 0 ? -y : y;
}
