// One fused pass over a pair list: the Hertz-Mindlin + history + rolling + Hamaker pair
// law of jaxdpi.dem.interactions._pair_terms, with its segment sums, for CPU.
//
// Why: XLA's CPU backend makes single-output loop fusions, so every array the pair law
// produces (force, torques, two histories, each segment-sum input) is its own kernel
// that re-evaluates the whole elementwise chain behind it (benchmarks/PROFILE_NOTES.md).
// Here each pair is evaluated once and every output written in the same pass.
//
// The arithmetic follows the JAX code operation by operation (same association, no
// contraction into FMAs: build with -ffp-contract=off), so the two paths agree to
// round-off; the accumulation order of the segment sums (in pair order, force by i minus
// force by j) is the one XLA's serial scatter uses.
//
// Inputs (f64 unless said): x, v, omega (N,3); radius, mass, weight (N,); i, j (P,) int32
// (slots with i >= N are empty); xi, roll (P,3) histories; scalars (16,), see kScalar*.
// Attributes: rolling_model (0 cdt, 1 epsd2, 2 none), tangential_cap (0 liggghts,
// 1 total), cohesion and scale_rolling (0/1).
// Outputs: force, torque (N,3) (this list's contribution only), xi, roll (P,3).

#include <cmath>
#include <cstdint>
#include <vector>

#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

enum Scalar {
  kYStar = 0,
  kGStar,
  kBeta,
  kMuS,
  kMuR,
  kHamaker,
  kSMin,
  kCohesionRange,
  kTheta,
  kSoftShift,
  kSoftGap,
  kDt,
  kSqrtFiveSixths,
  kNumScalars
};

struct V3 {
  double x, y, z;
};
inline V3 load(const double* a, int64_t k) { return {a[3 * k], a[3 * k + 1], a[3 * k + 2]}; }
inline void store(double* a, int64_t k, V3 v) {
  a[3 * k] = v.x;
  a[3 * k + 1] = v.y;
  a[3 * k + 2] = v.z;
}
inline V3 operator+(V3 a, V3 b) { return {a.x + b.x, a.y + b.y, a.z + b.z}; }
inline V3 operator-(V3 a, V3 b) { return {a.x - b.x, a.y - b.y, a.z - b.z}; }
inline V3 scale(double s, V3 a) { return {s * a.x, s * a.y, s * a.z}; }
inline V3 scale(V3 a, double s) { return {a.x * s, a.y * s, a.z * s}; }
inline V3 divide(V3 a, double s) { return {a.x / s, a.y / s, a.z / s}; }
inline double dot(V3 a, V3 b) { return (a.x * b.x + a.y * b.y) + a.z * b.z; }
inline V3 cross(V3 a, V3 b) {
  return {a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x};
}
inline V3 tangential_part(V3 v, V3 n) { return v - scale(dot(v, n), n); }
inline double safe_sqrt(double x) { return x > 0.0 ? std::sqrt(x) : 0.0; }
inline double safe_norm(V3 v) { return safe_sqrt(dot(v, v)); }
inline V3 select(bool c, V3 a, V3 b) {
  return {c ? a.x : b.x, c ? a.y : b.y, c ? a.z : b.z};
}
const V3 kZero = {0.0, 0.0, 0.0};

// Hamaker sphere-sphere magnitude, as jaxdpi.dem.forces.hamaker_sphere_sphere.
inline double hamaker_sphere_sphere(double a, double s, double ri, double rj) {
  double two_sum = 2.0 * (ri + rj) + s;
  double bracket = s * two_sum / ((2.0 * ri + s) * (2.0 * rj + s)) - 1.0;
  return (a / 3.0) * 2.0 * ri * rj * (ri + rj + s) / ((s * s) * (two_sum * two_sum)) *
         (bracket * bracket);
}

// Pass 1: the pair law for every slot, written per slot (f, t_i, t_j: (P,3)). No branches
// on data (selects only) and the options as template parameters, so the compiler can
// vectorise the loop (gathers of the particle data, AVX2/AVX-512 with -march=native).
template <int kRolling, int kCap, bool kCohesion, bool kScaleRolling>
void pair_law(int64_t n, int64_t npairs, const double* __restrict x,
              const double* __restrict v, const double* __restrict omega,
              const double* __restrict radius, const double* __restrict mass,
              const double* __restrict weight, const int32_t* __restrict pi,
              const int32_t* __restrict pj, const double* __restrict xi_in,
              const double* __restrict roll_in, const double* __restrict sc,
              double* __restrict f_out, double* __restrict ti_out, double* __restrict tj_out,
              double* __restrict xi_out, double* __restrict roll_out) {
  const double g_star = sc[kGStar], beta = sc[kBeta], y_star = sc[kYStar];
  const double mu_s = sc[kMuS], mu_r = sc[kMuR], hamaker = sc[kHamaker], s_min = sc[kSMin];
  const double cohesion_range = sc[kCohesionRange], theta = sc[kTheta];
  const double soft_shift = sc[kSoftShift], soft_gap = sc[kSoftGap], dt = sc[kDt];
  const double damp = -2.0 * sc[kSqrtFiveSixths] * beta;  // (-2 sqrt(5/6)) beta, as in JAX
  const double k_n_factor = (4.0 / 3.0) * y_star;
  const double s_n_factor = 2.0 * y_star;
  const double s_t_factor = 8.0 * g_star;
  const double theta_hamaker = theta * hamaker;

#pragma GCC ivdep
  for (int64_t k = 0; k < npairs; ++k) {
    const int32_t a_raw = pi[k], b_raw = pj[k];
    const bool valid = a_raw < n && a_raw >= 0 && b_raw >= 0 && b_raw < n;
    const int64_t a = valid ? a_raw : 0, b = valid ? b_raw : 0;  // empty slot: safe reads
    const V3 dx = load(x, a) - load(x, b);
    const double dist = std::sqrt(valid ? dot(dx, dx) : 1.0);
    const V3 nrm = divide(dx, dist);
    const double ri = radius[a], rj = radius[b];
    const double gap = dist - ri - rj;
    const double delta_raw = -gap;
    const double delta = valid ? delta_raw : -1.0;  // the contact law sees no contact
    const double r_star = ri * rj / (ri + rj);
    const double ma = mass[a], mb = mass[b];
    const double m_star = ma * mb / (ma + mb);

    // Hertz coefficients (forces.hertz_coefficients).
    const bool touching = delta > 0.0;
    const double root = safe_sqrt(r_star * delta);
    const double s_n = s_n_factor * root;
    const double s_t = s_t_factor * root;
    const double k_n = k_n_factor * root;
    const double gamma_n = damp * safe_sqrt(s_n * m_star);
    const double gamma_t = damp * safe_sqrt(s_t * m_star);
    const double k_t = s_t;

    const V3 wa = load(omega, a), wb = load(omega, b);
    const V3 v_rel = load(v, a) - load(v, b);
    const double v_n = dot(v_rel, nrm);
    const double elastic_n = k_n * delta;
    const double f_normal = touching ? elastic_n - gamma_n * v_n : 0.0;
    const double abs_f_normal = std::fabs(f_normal);

    const double c_i = ri - 0.5 * delta_raw, c_j = rj - 0.5 * delta_raw;
    const V3 spin = scale(c_i, wa) + scale(c_j, wb);
    const V3 v_t = tangential_part(v_rel, nrm) - cross(spin, nrm);

    V3 xi_new = tangential_part(load(xi_in, k), nrm) + scale(v_t, dt);
    const V3 spring = scale(-k_t, xi_new);
    const V3 trial = spring - scale(gamma_t, v_t);
    V3 f_t;
    if (kCap == 0) {  // 'liggghts'
      const double spring_mag = safe_norm(spring);
      const double limit = mu_s * abs_f_normal;
      const bool sliding = spring_mag > limit;
      const double s = sliding ? limit / (spring_mag > 0.0 ? spring_mag : 1.0) : 1.0;
      xi_new = scale(xi_new, s);
      f_t = select(sliding, scale(spring, s), trial);
    } else {  // 'total'
      const double trial_mag = safe_norm(trial);
      const double limit = mu_s * (f_normal > 0.0 ? f_normal : 0.0);
      const bool sliding = trial_mag > limit;
      const double s = sliding ? limit / (trial_mag > 0.0 ? trial_mag : 1.0) : 1.0;
      f_t = scale(trial, s);
      const double kt = k_t > 0.0 ? k_t : 1.0;
      xi_new = select(sliding, divide(scale(-1.0, f_t), kt), xi_new);
    }
    f_t = select(touching, f_t, kZero);
    xi_new = select(touching, xi_new, kZero);
    const V3 n_cross_ft = cross(nrm, f_t);
    const V3 torque_t_i = scale(-c_i, n_cross_ft);
    const V3 torque_t_j = scale(-c_j, n_cross_ft);

    const V3 omega_rel_t = tangential_part(wa - wb, nrm);
    V3 m_roll = kZero;
    V3 roll_new = load(roll_in, k);
    if (kRolling == 0) {  // 'cdt'
      const double magnitude = mu_r * elastic_n * r_star;
      const double norm = safe_norm(omega_rel_t);
      const V3 unit = divide(omega_rel_t, norm > 0.0 ? norm : 1.0);
      m_roll = scale(-magnitude, unit);
    } else if (kRolling == 1) {  // 'epsd2'
      const double k_r = k_t * (r_star * r_star);
      roll_new = tangential_part(roll_new, nrm) + scale(omega_rel_t, dt);
      const V3 r_trial = scale(-k_r, roll_new);
      const double trial_mag = safe_norm(r_trial);
      const double cap_normal =
          kCap == 0 ? abs_f_normal : (f_normal > 0.0 ? f_normal : 0.0);
      const double cap = mu_r * cap_normal * r_star;
      const double s = trial_mag > cap ? cap / (trial_mag > 0.0 ? trial_mag : 1.0) : 1.0;
      roll_new = scale(roll_new, s);
      m_roll = scale(r_trial, s);
    }
    m_roll = select(touching, m_roll, kZero);
    roll_new = select(touching, roll_new, kZero);

    V3 force_i = scale(nrm, f_normal) + f_t;
    if (kCohesion) {
      const double s_max = cohesion_range * r_star;
      const double inner = hamaker_sphere_sphere(theta_hamaker, s_min, ri, rj);
      const double shifted = gap - soft_shift;
      const double outer_gap = shifted > s_min ? shifted : s_min;
      const double outer = hamaker_sphere_sphere(hamaker, outer_gap, ri, rj);
      const double f = gap < soft_gap ? inner : outer;
      const double vdw = gap < s_max ? f : 0.0;
      force_i = force_i - scale(nrm, vdw);
    }
    const double w_max = weight[a] > weight[b] ? weight[a] : weight[b];
    const double w = valid ? w_max : 0.0;
    const double w_roll = kScaleRolling ? w : (valid ? 1.0 : 0.0);
    store(f_out, k, scale(w, force_i));
    store(ti_out, k, scale(w, torque_t_i) + scale(w_roll, m_roll));
    store(tj_out, k, scale(w, torque_t_j) - scale(w_roll, m_roll));
    store(xi_out, k, xi_new);
    store(roll_out, k, roll_new);
  }
}

using PairLawFn = decltype(&pair_law<0, 0, true, true>);

template <int kRolling, int kCap>
PairLawFn pick(bool cohesion, bool scale_rolling) {
  if (cohesion) {
    return scale_rolling ? pair_law<kRolling, kCap, true, true>
                         : pair_law<kRolling, kCap, true, false>;
  }
  return scale_rolling ? pair_law<kRolling, kCap, false, true>
                       : pair_law<kRolling, kCap, false, false>;
}

PairLawFn pick(int64_t rolling, int64_t cap, bool cohesion, bool scale_rolling) {
  if (rolling == 0) {
    return cap == 0 ? pick<0, 0>(cohesion, scale_rolling) : pick<0, 1>(cohesion, scale_rolling);
  }
  if (rolling == 1) {
    return cap == 0 ? pick<1, 0>(cohesion, scale_rolling) : pick<1, 1>(cohesion, scale_rolling);
  }
  return cap == 0 ? pick<2, 0>(cohesion, scale_rolling) : pick<2, 1>(cohesion, scale_rolling);
}

ffi::Error PairForcesImpl(ffi::Buffer<ffi::F64> x_buf, ffi::Buffer<ffi::F64> v_buf,
                          ffi::Buffer<ffi::F64> omega_buf, ffi::Buffer<ffi::F64> radius_buf,
                          ffi::Buffer<ffi::F64> mass_buf, ffi::Buffer<ffi::F64> weight_buf,
                          ffi::Buffer<ffi::S32> i_buf, ffi::Buffer<ffi::S32> j_buf,
                          ffi::Buffer<ffi::F64> xi_buf, ffi::Buffer<ffi::F64> roll_buf,
                          ffi::Buffer<ffi::F64> scalar_buf, int64_t rolling_model,
                          int64_t tangential_cap, int64_t cohesion, int64_t scale_rolling,
                          ffi::ResultBuffer<ffi::F64> force_buf,
                          ffi::ResultBuffer<ffi::F64> torque_buf,
                          ffi::ResultBuffer<ffi::F64> xi_out_buf,
                          ffi::ResultBuffer<ffi::F64> roll_out_buf) {
  const int64_t n = radius_buf.element_count();
  const int64_t npairs = i_buf.element_count();
  if (x_buf.element_count() != 3 * n || xi_buf.element_count() != 3 * npairs ||
      scalar_buf.element_count() != kNumScalars) {
    return ffi::Error::InvalidArgument("jaxdpi_pair_forces: inconsistent input shapes");
  }
  if (rolling_model < 0 || rolling_model > 2 || tangential_cap < 0 || tangential_cap > 1) {
    return ffi::Error::InvalidArgument("jaxdpi_pair_forces: bad rolling_model/tangential_cap");
  }
  std::vector<double> f(3 * npairs), t_i(3 * npairs), t_j(3 * npairs);
  pick(rolling_model, tangential_cap, cohesion != 0, scale_rolling != 0)(
      n, npairs, x_buf.typed_data(), v_buf.typed_data(), omega_buf.typed_data(),
      radius_buf.typed_data(), mass_buf.typed_data(), weight_buf.typed_data(),
      i_buf.typed_data(), j_buf.typed_data(), xi_buf.typed_data(), roll_buf.typed_data(),
      scalar_buf.typed_data(), f.data(), t_i.data(), t_j.data(), xi_out_buf->typed_data(),
      roll_out_buf->typed_data());

  // Pass 2: the segment sums, in slot order, by i and by j apart as XLA keeps them
  // (force = by_i - by_j, torque = by_i + by_j). Empty slots (i >= N) are dropped.
  const int32_t* pi = i_buf.typed_data();
  const int32_t* pj = j_buf.typed_data();
  std::vector<double> f_by_i(3 * n, 0.0), f_by_j(3 * n, 0.0);
  std::vector<double> t_by_i(3 * n, 0.0), t_by_j(3 * n, 0.0);
  for (int64_t k = 0; k < npairs; ++k) {
    const int64_t a = pi[k], b = pj[k];
    if (a < 0 || a >= n || b < 0 || b >= n) continue;
    for (int c = 0; c < 3; ++c) {
      f_by_i[3 * a + c] += f[3 * k + c];
      f_by_j[3 * b + c] += f[3 * k + c];
      t_by_i[3 * a + c] += t_i[3 * k + c];
      t_by_j[3 * b + c] += t_j[3 * k + c];
    }
  }
  double* force = force_buf->typed_data();
  double* torque = torque_buf->typed_data();
  for (int64_t q = 0; q < 3 * n; ++q) {
    force[q] = f_by_i[q] - f_by_j[q];
    torque[q] = t_by_i[q] + t_by_j[q];
  }
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxdpiPairForces, PairForcesImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::F64>>()  // x
                                  .Arg<ffi::Buffer<ffi::F64>>()  // v
                                  .Arg<ffi::Buffer<ffi::F64>>()  // omega
                                  .Arg<ffi::Buffer<ffi::F64>>()  // radius
                                  .Arg<ffi::Buffer<ffi::F64>>()  // mass
                                  .Arg<ffi::Buffer<ffi::F64>>()  // weight
                                  .Arg<ffi::Buffer<ffi::S32>>()  // i
                                  .Arg<ffi::Buffer<ffi::S32>>()  // j
                                  .Arg<ffi::Buffer<ffi::F64>>()  // xi
                                  .Arg<ffi::Buffer<ffi::F64>>()  // roll
                                  .Arg<ffi::Buffer<ffi::F64>>()  // scalars
                                  .Attr<int64_t>("rolling_model")
                                  .Attr<int64_t>("tangential_cap")
                                  .Attr<int64_t>("cohesion")
                                  .Attr<int64_t>("scale_rolling")
                                  .Ret<ffi::Buffer<ffi::F64>>()  // force
                                  .Ret<ffi::Buffer<ffi::F64>>()  // torque
                                  .Ret<ffi::Buffer<ffi::F64>>()  // xi
                                  .Ret<ffi::Buffer<ffi::F64>>()  // roll
);
