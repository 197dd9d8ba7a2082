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
// 1 total), cohesion and scale_rolling (0/1), chunk_slots (pass 1 of a list of two or
// more chunks is shared over XLA's intra-op thread pool; every slot is evaluated on its
// own, so the outputs do not depend on it; pass 2 stays serial, in slot order).
// Outputs: force, torque (N,3) (this list's contribution only), xi, roll (P,3).
// xi and roll are updated in place (the caller aliases them to the inputs, so a compiled
// loop need not copy the histories every step): a slot reads its own old history before
// it writes the new one and touches no other slot's, hence no __restrict on those four.

#include <cmath>
#include <algorithm>
#include <atomic>
#include <cstdint>
#include <initializer_list>
#include <memory>
#include <thread>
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

// The Hertz-Mindlin contact law with tangential and rolling histories, for one slot, as
// jaxdpi.dem.forces.hertz_mindlin_contact (its hertz_coefficients with the factors
// (4/3) Y*, 2 Y*, 8 G* and -2 sqrt(5/6) beta precomputed by the caller). A wall contact
// is the same law with omega_j = 0 and c_j = 0. The force is the contact force on i
// without cohesion; torque_i, torque_j the tangential torques; m_roll the rolling torque
// on i (j gets minus it).
struct Contact {
  V3 force, torque_i, torque_j, m_roll, xi, roll;
};

// always_inline: GCC otherwise keeps the larger 'epsd2' instances as calls, and a loop
// with a call in it is not vectorised (4-8x slower per slot).
template <int kRolling, int kCap>
__attribute__((always_inline)) inline Contact contact_law(
    V3 nrm, double delta, V3 v_rel, V3 wa, V3 wb, double c_i, double c_j, double r_star,
    double m_star, double k_n_factor, double s_n_factor, double s_t_factor, double damp,
    double mu_s, double mu_r, double dt, V3 xi_old, V3 roll_old) {
  // Hertz coefficients (forces.hertz_coefficients).
  const bool touching = delta > 0.0;
  const double root = safe_sqrt(r_star * delta);
  const double s_n = s_n_factor * root;
  const double s_t = s_t_factor * root;
  const double k_n = k_n_factor * root;
  const double gamma_n = damp * safe_sqrt(s_n * m_star);
  const double gamma_t = damp * safe_sqrt(s_t * m_star);
  const double k_t = s_t;

  const double v_n = dot(v_rel, nrm);
  const double elastic_n = k_n * delta;
  const double f_normal = touching ? elastic_n - gamma_n * v_n : 0.0;
  const double abs_f_normal = std::fabs(f_normal);

  const V3 spin = scale(c_i, wa) + scale(c_j, wb);
  const V3 v_t = tangential_part(v_rel, nrm) - cross(spin, nrm);

  V3 xi_new = tangential_part(xi_old, nrm) + scale(v_t, dt);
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

  const V3 omega_rel_t = tangential_part(wa - wb, nrm);
  V3 m_roll = kZero;
  V3 roll_new = roll_old;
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
    const double cap_normal = kCap == 0 ? abs_f_normal : (f_normal > 0.0 ? f_normal : 0.0);
    const double cap = mu_r * cap_normal * r_star;
    const double s = trial_mag > cap ? cap / (trial_mag > 0.0 ? trial_mag : 1.0) : 1.0;
    roll_new = scale(roll_new, s);
    m_roll = scale(r_trial, s);
  }
  Contact out;
  out.force = scale(nrm, f_normal) + f_t;
  out.torque_i = scale(-c_i, n_cross_ft);
  out.torque_j = scale(-c_j, n_cross_ft);
  out.m_roll = select(touching, m_roll, kZero);
  out.roll = select(touching, roll_new, kZero);
  out.xi = xi_new;
  return out;
}

// Pass 1: the pair law for every slot, written per slot (f, t_i, t_j: (P,3)). No branches
// on data (selects only) and the options as template parameters, so the compiler can
// vectorise the loop (gathers of the particle data, AVX2/AVX-512 with -march=native).
template <int kRolling, int kCap, bool kCohesion, bool kScaleRolling>
void pair_law(int64_t n, int64_t npairs, const double* __restrict x,
              const double* __restrict v, const double* __restrict omega,
              const double* __restrict radius, const double* __restrict mass,
              const double* __restrict weight, const int32_t* __restrict pi,
              const int32_t* __restrict pj, const double* xi_in,
              const double* roll_in, const double* __restrict sc,
              double* __restrict f_out, double* __restrict ti_out, double* __restrict tj_out,
              double* xi_out, double* roll_out) {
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
    const double c_i = ri - 0.5 * delta_raw, c_j = rj - 0.5 * delta_raw;
    const Contact ct = contact_law<kRolling, kCap>(
        nrm, delta, load(v, a) - load(v, b), load(omega, a), load(omega, b), c_i, c_j, r_star,
        m_star, k_n_factor, s_n_factor, s_t_factor, damp, mu_s, mu_r, dt, load(xi_in, k),
        load(roll_in, k));

    V3 force_i = ct.force;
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
    store(ti_out, k, scale(w, ct.torque_i) + scale(w_roll, ct.m_roll));
    store(tj_out, k, scale(w, ct.torque_j) - scale(w_roll, ct.m_roll));
    store(xi_out, k, ct.xi);
    store(roll_out, k, ct.roll);
  }
}

// The law's options are template parameters; these pick the instance for run-time
// options (Law::fn<rolling, cap, cohesion, scale_rolling> is a pointer to it).
template <class Law, int kRolling, int kCap>
auto pick_flags(bool cohesion, bool scale_rolling) {
  if (cohesion) {
    return scale_rolling ? Law::template fn<kRolling, kCap, true, true>
                         : Law::template fn<kRolling, kCap, true, false>;
  }
  return scale_rolling ? Law::template fn<kRolling, kCap, false, true>
                       : Law::template fn<kRolling, kCap, false, false>;
}

template <class Law>
auto pick_law(int64_t rolling, int64_t cap, bool cohesion, bool scale_rolling) {
  if (rolling == 0) {
    return cap == 0 ? pick_flags<Law, 0, 0>(cohesion, scale_rolling)
                    : pick_flags<Law, 0, 1>(cohesion, scale_rolling);
  }
  if (rolling == 1) {
    return cap == 0 ? pick_flags<Law, 1, 0>(cohesion, scale_rolling)
                    : pick_flags<Law, 1, 1>(cohesion, scale_rolling);
  }
  return cap == 0 ? pick_flags<Law, 2, 0>(cohesion, scale_rolling)
                  : pick_flags<Law, 2, 1>(cohesion, scale_rolling);
}

struct PairLaw {
  template <int kRolling, int kCap, bool kCohesion, bool kScaleRolling>
  static constexpr auto fn = &pair_law<kRolling, kCap, kCohesion, kScaleRolling>;
};

// Pass 1 of a large list spread over XLA's intra-op thread pool: ``body(k0, k1)``
// evaluates slots [k0, k1), each slot on its own, so the result does not depend on how
// the slots were shared out. The caller takes chunks too and then waits only for chunks
// a helper has started; a helper that starts late finds nothing left and touches
// nothing but the shared counters (kept alive by its own reference).
// ``chunk`` (slots per chunk, the kernels' chunk_slots attribute): a list of fewer than
// two chunks runs on the calling thread alone.
template <typename Body>
void for_slot_ranges(ffi::ThreadPool& pool, int64_t total, int64_t chunk, const Body& body) {
  chunk = chunk < 1 ? 1 : chunk;
  const int64_t chunks = (total + chunk - 1) / chunk;
  const int64_t helpers = std::min<int64_t>(pool.num_threads(), chunks) - 1;
  if (helpers < 1) {
    body(0, total);
    return;
  }
  struct Counters {
    std::atomic<int64_t> next{0}, done{0};
  };
  auto counters = std::make_shared<Counters>();
  auto run_chunks = [counters, chunks, chunk, total, &body]() {
    for (int64_t c = counters->next.fetch_add(1); c < chunks; c = counters->next.fetch_add(1)) {
      body(c * chunk, std::min(total, (c + 1) * chunk));
      counters->done.fetch_add(1, std::memory_order_release);
    }
  };
  for (int64_t h = 0; h < helpers; ++h) {
    auto task = run_chunks;  // a copy: its own reference to the counters
    pool.Schedule(std::move(task));
  }
  run_chunks();
  while (counters->done.load(std::memory_order_acquire) < chunks) std::this_thread::yield();
}

// Pass 1 skips blocks of empty slots: a block of kSkipBlock slots none of which is listed
// (every index outside [0, N)) is not evaluated but given what the law gives an empty slot
// (zero histories; its force and torques are dropped by the segment sums). Lists keep their
// filled slots first (a packed batch's wall lists: one such prefix per member), so most of
// a list's spare capacity costs an index test per slot instead of an evaluation of the
// law. Every slot that is evaluated is evaluated on its own, as before, so the outputs do
// not change, bit for bit.
constexpr int64_t kSkipBlock = 16;

inline bool listed(int32_t k, int64_t n) { return k >= 0 && k < n; }

// Calls law_run(k0, k1) on each maximal run of blocks of [begin, end) that hold a listed
// slot (listed in ``first`` and, for pairs, in ``second``; ``second`` may be null) and
// empty_run(k0, k1) on the runs between them.
template <typename LawRun, typename EmptyRun>
void for_filled_runs(const int32_t* first, const int32_t* second, int64_t n, int64_t begin,
                     int64_t end, const LawRun& law_run, const EmptyRun& empty_run) {
  int64_t start = begin;
  bool start_filled = false;
  auto flush = [&](int64_t stop) {
    if (stop <= start) return;
    if (start_filled) {
      law_run(start, stop);
    } else {
      empty_run(start, stop);
    }
  };
  for (int64_t k0 = begin; k0 < end; k0 += kSkipBlock) {
    const int64_t k1 = std::min(end, k0 + kSkipBlock);
    bool filled = false;
    for (int64_t k = k0; k < k1; ++k) {
      filled |= listed(first[k], n) && (second == nullptr || listed(second[k], n));
    }
    if (k0 == begin) {
      start_filled = filled;
    } else if (filled != start_filled) {
      flush(k0);
      start = k0;
      start_filled = filled;
    }
  }
  flush(end);
}

// What the law writes for slots [k0, k1) that are all empty: zero histories and terms.
inline void zero_slots(int64_t k0, int64_t k1, std::initializer_list<double*> outputs) {
  for (double* out : outputs) std::fill(out + 3 * k0, out + 3 * k1, 0.0);
}

ffi::Error PairForcesImpl(ffi::ThreadPool pool, ffi::Buffer<ffi::F64> x_buf, ffi::Buffer<ffi::F64> v_buf,
                          ffi::Buffer<ffi::F64> omega_buf, ffi::Buffer<ffi::F64> radius_buf,
                          ffi::Buffer<ffi::F64> mass_buf, ffi::Buffer<ffi::F64> weight_buf,
                          ffi::Buffer<ffi::S32> i_buf, ffi::Buffer<ffi::S32> j_buf,
                          ffi::Buffer<ffi::F64> xi_buf, ffi::Buffer<ffi::F64> roll_buf,
                          ffi::Buffer<ffi::F64> scalar_buf, int64_t rolling_model,
                          int64_t tangential_cap, int64_t cohesion, int64_t scale_rolling,
                          int64_t chunk_slots, ffi::ResultBuffer<ffi::F64> force_buf,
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
  // Scratch kept per thread between calls (no allocation per step once sized).
  thread_local std::vector<double> f, t_i, t_j, f_by_j, t_by_j;
  f.resize(3 * npairs);
  t_i.resize(3 * npairs);
  t_j.resize(3 * npairs);
  const auto law =
      pick_law<PairLaw>(rolling_model, tangential_cap, cohesion != 0, scale_rolling != 0);
  // Plain pointers: inside the lambda the name of a thread_local would mean the running
  // thread's own (empty) scratch, not this call's.
  double* const f_p = f.data();
  double* const ti_p = t_i.data();
  double* const tj_p = t_j.data();
  double* const xi_o = xi_out_buf->typed_data();
  double* const roll_o = roll_out_buf->typed_data();
  auto law_run = [&](int64_t k0, int64_t k1) {
    law(n, k1 - k0, x_buf.typed_data(), v_buf.typed_data(), omega_buf.typed_data(),
        radius_buf.typed_data(), mass_buf.typed_data(), weight_buf.typed_data(),
        i_buf.typed_data() + k0, j_buf.typed_data() + k0, xi_buf.typed_data() + 3 * k0,
        roll_buf.typed_data() + 3 * k0, scalar_buf.typed_data(), f_p + 3 * k0, ti_p + 3 * k0,
        tj_p + 3 * k0, xi_o + 3 * k0, roll_o + 3 * k0);
  };
  auto empty_run = [&](int64_t k0, int64_t k1) {
    zero_slots(k0, k1, {f_p, ti_p, tj_p, xi_o, roll_o});
  };
  for_slot_ranges(pool, npairs, chunk_slots, [&](int64_t k0, int64_t k1) {
    for_filled_runs(i_buf.typed_data(), j_buf.typed_data(), n, k0, k1, law_run, empty_run);
  });

  // Pass 2: the segment sums, in slot order, by i and by j apart as XLA keeps them
  // (force = by_i - by_j, torque = by_i + by_j; the sums by i go straight into the
  // outputs). Empty slots (i >= N) are dropped.
  const int32_t* pi = i_buf.typed_data();
  const int32_t* pj = j_buf.typed_data();
  double* force = force_buf->typed_data();
  double* torque = torque_buf->typed_data();
  std::fill(force, force + 3 * n, 0.0);
  std::fill(torque, torque + 3 * n, 0.0);
  f_by_j.assign(3 * n, 0.0);
  t_by_j.assign(3 * n, 0.0);
  for (int64_t k = 0; k < npairs; ++k) {
    const int64_t a = pi[k], b = pj[k];
    if (a < 0 || a >= n || b < 0 || b >= n) continue;
    for (int c = 0; c < 3; ++c) {
      force[3 * a + c] += f[3 * k + c];
      f_by_j[3 * b + c] += f[3 * k + c];
      torque[3 * a + c] += t_i[3 * k + c];
      t_by_j[3 * b + c] += t_j[3 * k + c];
    }
  }
  for (int64_t q = 0; q < 3 * n; ++q) {
    force[q] = force[q] - f_by_j[q];
    torque[q] = torque[q] + t_by_j[q];
  }
  return ffi::Error::Success();
}


// ---------------------------------------------------------------------------- walls
// The wall law of jaxdpi.dem.interactions._wall_law_xla for every slot of the
// concatenated wall lists, with its segment sums. The walls' geometry (distance d and
// unit normal per slot) is evaluated by JAX; the law here is the pair law's contact with
// the wall as partner (omega_j = 0, c_i = max(d, 0), c_j = 0, R* = r, m* = m) and the
// sphere-flat-wall Hamaker force A r / (6 s^2).
//
// Inputs: v, omega (N,3); radius, mass, weight (N,); species (N,) int32; idx (P,) int32
// (slots with idx >= N are empty); d (P,); nrm (P,3); cohesive (P,) int32 (0/1, the slot's
// wall); xi, roll (P,3); star (2S,): Y* of species 0..S-1 against the wall, then G*;
// scalars (kNumWallScalars,), see kW*. Attributes as the pair kernel's (cohesion: any
// wall cohesive). Outputs: force, torque (N,3), xi, roll (P,3).
enum WallScalar {
  kWBeta = 0,
  kWMuS,
  kWMuR,
  kWHamaker,
  kWSMin,
  kWCohesionRange,
  kWTheta,
  kWSoftShift,
  kWSoftGap,
  kWDt,
  kWSqrtFiveSixths,
  kNumWallScalars
};

inline double hamaker_sphere_wall(double a, double s, double r) { return a * r / (6.0 * (s * s)); }

template <int kRolling, int kCap, bool kCohesion, bool kScaleRolling>
void wall_law(int64_t n, int64_t nslots, int64_t nspecies, const double* __restrict v,
              const double* __restrict omega, const double* __restrict radius,
              const double* __restrict mass, const double* __restrict weight,
              const int32_t* __restrict species, const int32_t* __restrict idx,
              const double* __restrict d_in, const double* __restrict nrm_in,
              const int32_t* __restrict cohesive, const double* xi_in,
              const double* roll_in, const double* __restrict star,
              const double* __restrict sc, double* __restrict f_out, double* __restrict t_out,
              double* xi_out, double* roll_out) {
  const double beta = sc[kWBeta], mu_s = sc[kWMuS], mu_r = sc[kWMuR];
  const double hamaker = sc[kWHamaker], s_min = sc[kWSMin];
  const double cohesion_range = sc[kWCohesionRange], theta = sc[kWTheta];
  const double soft_shift = sc[kWSoftShift], soft_gap = sc[kWSoftGap], dt = sc[kWDt];
  const double damp = -2.0 * sc[kWSqrtFiveSixths] * beta;
  const double theta_hamaker = theta * hamaker;

#pragma GCC ivdep
  for (int64_t k = 0; k < nslots; ++k) {
    const int32_t a_raw = idx[k];
    const double d_raw = d_in[k];
    const bool listed = a_raw < n && a_raw >= 0;
    const bool reachable = listed && std::isfinite(d_raw);
    const int64_t a = listed ? a_raw : 0;  // empty slot: safe reads, masked below
    const double d = reachable ? d_raw : 1.0;  // finite stand-in, as in JAX
    const double r = radius[a];
    const double gap = d - r;
    const double delta = reachable ? -gap : -1.0;
    int32_t s = species[a];
    s = s < 0 ? 0 : (s >= nspecies ? nspecies - 1 : s);  // clamped, as XLA gathers
    const double y_star = star[s], g_star = star[nspecies + s];
    const V3 nrm = load(nrm_in, k);
    const double c_i = d > 0.0 ? d : 0.0;
    const Contact ct = contact_law<kRolling, kCap>(
        nrm, delta, load(v, a), load(omega, a), kZero, c_i, 0.0, r, mass[a],
        (4.0 / 3.0) * y_star, 2.0 * y_star, 8.0 * g_star, damp, mu_s, mu_r, dt, load(xi_in, k),
        load(roll_in, k));
    V3 force_i = ct.force;
    if (kCohesion) {
      const double s_max = cohesion_range * r;
      const double inner = hamaker_sphere_wall(theta_hamaker, s_min, r);
      const double shifted = gap - soft_shift;
      const double outer_gap = shifted > s_min ? shifted : s_min;
      const double outer = hamaker_sphere_wall(hamaker, outer_gap, r);
      const double f = gap < soft_gap ? inner : outer;
      const double vdw = gap < s_max ? f : 0.0;
      const double vdw_here = (reachable && cohesive[k] != 0) ? vdw : 0.0;
      force_i = force_i - scale(vdw_here, nrm);
    }
    const double w = reachable ? weight[a] : 0.0;
    const double w_roll = kScaleRolling ? w : (reachable ? 1.0 : 0.0);
    store(f_out, k, scale(w, force_i));
    store(t_out, k, scale(w, ct.torque_i) + scale(w_roll, ct.m_roll));
    store(xi_out, k, ct.xi);
    store(roll_out, k, ct.roll);
  }
}

struct WallLaw {
  template <int kRolling, int kCap, bool kCohesion, bool kScaleRolling>
  static constexpr auto fn = &wall_law<kRolling, kCap, kCohesion, kScaleRolling>;
};

ffi::Error WallForcesImpl(ffi::ThreadPool pool, ffi::Buffer<ffi::F64> v_buf, ffi::Buffer<ffi::F64> omega_buf,
                          ffi::Buffer<ffi::F64> radius_buf, ffi::Buffer<ffi::F64> mass_buf,
                          ffi::Buffer<ffi::F64> weight_buf, ffi::Buffer<ffi::S32> species_buf,
                          ffi::Buffer<ffi::S32> idx_buf, ffi::Buffer<ffi::F64> d_buf,
                          ffi::Buffer<ffi::F64> nrm_buf, ffi::Buffer<ffi::S32> cohesive_buf,
                          ffi::Buffer<ffi::F64> xi_buf, ffi::Buffer<ffi::F64> roll_buf,
                          ffi::Buffer<ffi::F64> star_buf, ffi::Buffer<ffi::F64> scalar_buf,
                          int64_t rolling_model, int64_t tangential_cap, int64_t cohesion,
                          int64_t scale_rolling, int64_t chunk_slots,
                          ffi::ResultBuffer<ffi::F64> force_buf,
                          ffi::ResultBuffer<ffi::F64> torque_buf,
                          ffi::ResultBuffer<ffi::F64> xi_out_buf,
                          ffi::ResultBuffer<ffi::F64> roll_out_buf) {
  const int64_t n = radius_buf.element_count();
  const int64_t nslots = idx_buf.element_count();
  const int64_t nspecies = star_buf.element_count() / 2;
  if (v_buf.element_count() != 3 * n || species_buf.element_count() != n ||
      d_buf.element_count() != nslots || nrm_buf.element_count() != 3 * nslots ||
      cohesive_buf.element_count() != nslots || xi_buf.element_count() != 3 * nslots ||
      nspecies < 1 || scalar_buf.element_count() != kNumWallScalars) {
    return ffi::Error::InvalidArgument("jaxdpi_wall_forces: inconsistent input shapes");
  }
  if (rolling_model < 0 || rolling_model > 2 || tangential_cap < 0 || tangential_cap > 1) {
    return ffi::Error::InvalidArgument("jaxdpi_wall_forces: bad rolling_model/tangential_cap");
  }
  thread_local std::vector<double> f, t;
  f.resize(3 * nslots);
  t.resize(3 * nslots);
  const auto law =
      pick_law<WallLaw>(rolling_model, tangential_cap, cohesion != 0, scale_rolling != 0);
  double* const f_p = f.data();  // plain pointers, as in the pair kernel
  double* const t_p = t.data();
  double* const xi_o = xi_out_buf->typed_data();
  double* const roll_o = roll_out_buf->typed_data();
  auto law_run = [&](int64_t k0, int64_t k1) {
    law(n, k1 - k0, nspecies, v_buf.typed_data(), omega_buf.typed_data(),
        radius_buf.typed_data(), mass_buf.typed_data(), weight_buf.typed_data(),
        species_buf.typed_data(), idx_buf.typed_data() + k0, d_buf.typed_data() + k0,
        nrm_buf.typed_data() + 3 * k0, cohesive_buf.typed_data() + k0,
        xi_buf.typed_data() + 3 * k0, roll_buf.typed_data() + 3 * k0, star_buf.typed_data(),
        scalar_buf.typed_data(), f_p + 3 * k0, t_p + 3 * k0, xi_o + 3 * k0, roll_o + 3 * k0);
  };
  auto empty_run = [&](int64_t k0, int64_t k1) { zero_slots(k0, k1, {f_p, t_p, xi_o, roll_o}); };
  for_slot_ranges(pool, nslots, chunk_slots, [&](int64_t k0, int64_t k1) {
    for_filled_runs(idx_buf.typed_data(), nullptr, n, k0, k1, law_run, empty_run);
  });
  // The segment sums, in slot order (empty slots dropped), as XLA's serial scatter.
  double* force = force_buf->typed_data();
  double* torque = torque_buf->typed_data();
  std::fill(force, force + 3 * n, 0.0);
  std::fill(torque, torque + 3 * n, 0.0);
  const int32_t* pidx = idx_buf.typed_data();
  for (int64_t k = 0; k < nslots; ++k) {
    const int64_t a = pidx[k];
    if (a < 0 || a >= n) continue;
    for (int c = 0; c < 3; ++c) {
      force[3 * a + c] += f[3 * k + c];
      torque[3 * a + c] += t[3 * k + c];
    }
  }
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxdpiPairForces, PairForcesImpl,
                              ffi::Ffi::Bind()
                                  .Ctx<ffi::ThreadPool>()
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
                                  .Attr<int64_t>("chunk_slots")
                                  .Ret<ffi::Buffer<ffi::F64>>()  // force
                                  .Ret<ffi::Buffer<ffi::F64>>()  // torque
                                  .Ret<ffi::Buffer<ffi::F64>>()  // xi
                                  .Ret<ffi::Buffer<ffi::F64>>()  // roll
);

XLA_FFI_DEFINE_HANDLER_SYMBOL(JaxdpiWallForces, WallForcesImpl,
                              ffi::Ffi::Bind()
                                  .Ctx<ffi::ThreadPool>()
                                  .Arg<ffi::Buffer<ffi::F64>>()  // v
                                  .Arg<ffi::Buffer<ffi::F64>>()  // omega
                                  .Arg<ffi::Buffer<ffi::F64>>()  // radius
                                  .Arg<ffi::Buffer<ffi::F64>>()  // mass
                                  .Arg<ffi::Buffer<ffi::F64>>()  // weight
                                  .Arg<ffi::Buffer<ffi::S32>>()  // species
                                  .Arg<ffi::Buffer<ffi::S32>>()  // idx
                                  .Arg<ffi::Buffer<ffi::F64>>()  // d
                                  .Arg<ffi::Buffer<ffi::F64>>()  // nrm
                                  .Arg<ffi::Buffer<ffi::S32>>()  // cohesive
                                  .Arg<ffi::Buffer<ffi::F64>>()  // xi
                                  .Arg<ffi::Buffer<ffi::F64>>()  // roll
                                  .Arg<ffi::Buffer<ffi::F64>>()  // star
                                  .Arg<ffi::Buffer<ffi::F64>>()  // scalars
                                  .Attr<int64_t>("rolling_model")
                                  .Attr<int64_t>("tangential_cap")
                                  .Attr<int64_t>("cohesion")
                                  .Attr<int64_t>("scale_rolling")
                                  .Attr<int64_t>("chunk_slots")
                                  .Ret<ffi::Buffer<ffi::F64>>()  // force
                                  .Ret<ffi::Buffer<ffi::F64>>()  // torque
                                  .Ret<ffi::Buffer<ffi::F64>>()  // xi
                                  .Ret<ffi::Buffer<ffi::F64>>()  // roll
);
