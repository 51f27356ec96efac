// The per-robot clock that both fused CPU kernels step by (lattice/native_step.cpp,
// beam/native_step.cpp), as the eager paths compute it: t = k dt in float64, the
// actuation phase 2 pi frac(f t), whether the settle is over, and the step the robot
// takes (0 once it has finished or was frozen).
#pragma once
#include <cmath>
#include <cstdint>

template <typename T>
inline void robot_clock(int64_t step, double dt, double frequency, double settle,
                        int64_t end_step, bool frozen, T& sin_out, T& cos_out, T& actuating,
                        T& step_dt) {
  const double t = (double)step * dt;
  const double cycles = frequency * t;
  const double angle = 2.0 * M_PI * (cycles - std::floor(cycles));
  sin_out = (T)std::sin(angle);
  cos_out = (T)std::cos(angle);
  actuating = t >= settle - 1e-12 ? (T)1 : (T)0;
  step_dt = (step < end_step && !frozen) ? (T)dt : (T)0;
}
