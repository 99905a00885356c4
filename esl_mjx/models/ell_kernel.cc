// The reservoir's ELL matvec as an XLA FFI custom call for the CPU (built by ell_kernel.py).
//
//   out[g, m, i] = sum_j val[g, i, j] * x[g, m, idx[g, i, j]]
//
// x (*G, *M, N) float32, idx/val (*G, N, k): the matrix's leading group axes G come from
// vmap (size 1 where unbatched), M are the state's own batch axes. XLA:CPU's gather costs
// ~0.7 ns per element with its per-element index arithmetic; here one state is an AVX-512
// gathered loop (a scalar four-accumulator loop without AVX-512), and a batch gathers 16 states at once
// from a transposed (N, 16) block, so every stored entry is one contiguous 64-byte load and one
// FMA per 16 states (two 8-lane FMAs with AVX2).

#include <algorithm>
#include <cstdint>
#include <thread>
#include <vector>

#if defined(__AVX512F__) || defined(__AVX2__)
#include <immintrin.h>
#endif

#include "xla/ffi/api/ffi.h"

namespace ffi = xla::ffi;

namespace {

constexpr int64_t kBlock = 16;  // states per transposed block (one AVX-512 register of floats)

// Sixteen floats: one AVX-512 register, or two AVX / four SSE registers where that is the CPU.
typedef float Float16 __attribute__((vector_size(64)));

// One state: out (N) = W x. Each row is 16-lane gathers of x and FMAs into two register
// accumulators, the ragged end of the row one masked gather; rows are independent, so the
// out-of-order core overlaps them. (The auto-vectorised `omp simd` reduction kept its
// accumulator on the stack: a store-to-load chain of ~10 cycles per 8 entries, ~1.2 cycles per
// stored entry, half this CPU's read bandwidth.)
#if defined(__AVX512F__)
void MatvecOne(const float* x, const int32_t* idx, const float* val, int64_t n, int64_t k, float* out) {
  const int64_t k16 = k - k % 16;
  const __mmask16 tail = static_cast<__mmask16>((1u << (k - k16)) - 1u);
  for (int64_t i = 0; i < n; ++i) {
    const int32_t* ri = idx + i * k;
    const float* rv = val + i * k;
    __m512 a0 = _mm512_setzero_ps(), a1 = _mm512_setzero_ps();
    int64_t j = 0;
    for (; j + 32 <= k16; j += 32) {
      a0 = _mm512_fmadd_ps(_mm512_loadu_ps(rv + j), _mm512_i32gather_ps(_mm512_loadu_si512(ri + j), x, 4), a0);
      a1 = _mm512_fmadd_ps(_mm512_loadu_ps(rv + j + 16),
                           _mm512_i32gather_ps(_mm512_loadu_si512(ri + j + 16), x, 4), a1);
    }
    if (j < k16) {
      a0 = _mm512_fmadd_ps(_mm512_loadu_ps(rv + j), _mm512_i32gather_ps(_mm512_loadu_si512(ri + j), x, 4), a0);
    }
    if (tail) {  // masked lanes are neither loaded nor gathered
      const __m512i vi = _mm512_maskz_loadu_epi32(tail, ri + k16);
      const __m512 g = _mm512_mask_i32gather_ps(_mm512_setzero_ps(), tail, vi, x, 4);
      a1 = _mm512_fmadd_ps(_mm512_maskz_loadu_ps(tail, rv + k16), g, a1);
    }
    out[i] = _mm512_reduce_add_ps(_mm512_add_ps(a0, a1));
  }
}
#else
// Without AVX-512 (AVX2's 8-lane gather is slower than scalar loads on the AMD EPYC this was measured on):
// scalar loads, four independent accumulators, not auto-vectorised (GCC turns the loop into gathers
// and lane shuffles otherwise). x (N floats) stays in L1; each entry is three loads and one FMA.
#if defined(__GNUC__) && !defined(__clang__)
__attribute__((optimize("no-tree-vectorize")))
#endif
void MatvecOne(const float* x, const int32_t* idx, const float* val, int64_t n, int64_t k, float* out) {
  const int64_t k4 = k - k % 4;
  for (int64_t i = 0; i < n; ++i) {
    const int32_t* ri = idx + i * k;
    const float* rv = val + i * k;
    float a0 = 0.f, a1 = 0.f, a2 = 0.f, a3 = 0.f;
    for (int64_t j = 0; j < k4; j += 4) {
      a0 += rv[j] * x[ri[j]];
      a1 += rv[j + 1] * x[ri[j + 1]];
      a2 += rv[j + 2] * x[ri[j + 2]];
      a3 += rv[j + 3] * x[ri[j + 3]];
    }
    for (int64_t j = k4; j < k; ++j) a0 += rv[j] * x[ri[j]];
    out[i] = (a0 + a1) + (a2 + a3);
  }
}
#endif

// Block kBlock states of x (M, N) starting at state b (w of them; the rest of the block 0) into
// xt (N, kBlock): column c of the block is one contiguous 64-byte row.
void Transpose(const float* x, int64_t n, int64_t b, int64_t w, float* xt) {
  for (int64_t c = 0; c < n; ++c) {
    float* col = xt + c * kBlock;
    for (int64_t r = 0; r < kBlock; ++r) col[r] = r < w ? x[(b + r) * n + c] : 0.f;
  }
}

#if defined(__AVX2__) && defined(__FMA__) && !defined(__AVX512F__)
// AVX2: a stored entry (i, c) is a broadcast of val and two 8-lane FMAs with the block's row c;
// four entries in flight (eight accumulators) hide the FMA latency. GCC lowers the 64-byte
// vector type of the loop below to 16-byte halves through the stack here, 4-5x slower.
void BlockRows(const float* xt, const int32_t* idx, const float* val, int64_t n, int64_t k, float* acc) {
  for (int64_t i = 0; i < n; ++i) {
    const int32_t* ri = idx + i * k;
    const float* rv = val + i * k;
    __m256 a[4][2];
    for (auto& s : a) s[0] = s[1] = _mm256_setzero_ps();
    int64_t j = 0;
    for (; j + 4 <= k; j += 4) {
      for (int s = 0; s < 4; ++s) {
        const float* p = xt + static_cast<int64_t>(ri[j + s]) * kBlock;
        const __m256 v = _mm256_broadcast_ss(rv + j + s);
        a[s][0] = _mm256_fmadd_ps(v, _mm256_load_ps(p), a[s][0]);
        a[s][1] = _mm256_fmadd_ps(v, _mm256_load_ps(p + 8), a[s][1]);
      }
    }
    for (; j < k; ++j) {
      const float* p = xt + static_cast<int64_t>(ri[j]) * kBlock;
      const __m256 v = _mm256_broadcast_ss(rv + j);
      a[0][0] = _mm256_fmadd_ps(v, _mm256_load_ps(p), a[0][0]);
      a[0][1] = _mm256_fmadd_ps(v, _mm256_load_ps(p + 8), a[0][1]);
    }
    for (int h = 0; h < 2; ++h) {
      _mm256_store_ps(acc + i * kBlock + 8 * h,
                      _mm256_add_ps(_mm256_add_ps(a[0][h], a[1][h]), _mm256_add_ps(a[2][h], a[3][h])));
    }
  }
}
#else
// One 16-lane vector per stored entry (one AVX-512 register; other targets as the compiler splits
// it); four partial sums per row hide the FMA latency.
void BlockRows(const float* xt, const int32_t* idx, const float* val, int64_t n, int64_t k, float* acc) {
  const Float16* xv = reinterpret_cast<const Float16*>(xt);
  const int64_t k4 = k - k % 4;
  for (int64_t i = 0; i < n; ++i) {
    const int32_t* ri = idx + i * k;
    const float* rv = val + i * k;
    Float16 a0 = {}, a1 = {}, a2 = {}, a3 = {};
    for (int64_t j = 0; j < k4; j += 4) {
      a0 += rv[j] * xv[ri[j]];
      a1 += rv[j + 1] * xv[ri[j + 1]];
      a2 += rv[j + 2] * xv[ri[j + 2]];
      a3 += rv[j + 3] * xv[ri[j + 3]];
    }
    for (int64_t j = k4; j < k; ++j) a0 += rv[j] * xv[ri[j]];
    *reinterpret_cast<Float16*>(acc + i * kBlock) = (a0 + a1) + (a2 + a3);
  }
}
#endif

// States [b0, b1) of x (M, N) -> out (M, N), kBlock at a time: the block is transposed to
// (N, kBlock), so a stored entry (i, c) adds val * xt[c] (one load, one FMA for all states).
void MatvecRows(const float* x, const int32_t* idx, const float* val, int64_t n, int64_t k, int64_t b0,
                int64_t b1, float* out) {
  std::vector<Float16> xt(static_cast<size_t>(n)), acc(static_cast<size_t>(n));  // 64-byte aligned rows
  float* xf = reinterpret_cast<float*>(xt.data());
  float* af = reinterpret_cast<float*>(acc.data());
  for (int64_t b = b0; b < b1; b += kBlock) {
    const int64_t w = std::min(kBlock, b1 - b);
    Transpose(x, n, b, w, xf);
    BlockRows(xf, idx, val, n, k, af);
    for (int64_t r = 0; r < w; ++r) {
      for (int64_t i = 0; i < n; ++i) out[(b + r) * n + i] = af[i * kBlock + r];
    }
  }
}

// x (M, N) -> out (M, N) for one matrix; large batches split over the cores.
void Matvec(const float* x, const int32_t* idx, const float* val, int64_t m, int64_t n, int64_t k,
            float* out) {
  if (m == 1) return MatvecOne(x, idx, val, n, k, out);
  const int64_t blocks = (m + kBlock - 1) / kBlock;
  const int64_t threads = std::min<int64_t>(blocks / 2, std::max(1u, std::thread::hardware_concurrency()));
  if (threads <= 1) return MatvecRows(x, idx, val, n, k, 0, m, out);
  std::vector<std::thread> pool;
  for (int64_t t = 0; t < threads; ++t) {
    const int64_t b0 = std::min(m, (blocks * t / threads) * kBlock);
    const int64_t b1 = std::min(m, (blocks * (t + 1) / threads) * kBlock);
    pool.emplace_back(MatvecRows, x, idx, val, n, k, b0, b1, out);
  }
  for (auto& th : pool) th.join();
}

int64_t Prod(ffi::Span<const int64_t> d, size_t from, size_t to) {
  int64_t p = 1;
  for (size_t a = from; a < to; ++a) p *= d[a];
  return p;
}

ffi::Error EllMatvecImpl(ffi::Buffer<ffi::F32> x, ffi::Buffer<ffi::S32> idx, ffi::Buffer<ffi::F32> val,
                         ffi::ResultBuffer<ffi::F32> out) {
  const auto xd = x.dimensions(), id = idx.dimensions(), od = out->dimensions();
  if (id.size() < 2 || id.size() != val.dimensions().size() || xd.size() != od.size() ||
      xd.size() < id.size() - 1) {
    return ffi::Error::InvalidArgument("ell_matvec: x (*G, *M, N), idx/val (*G, N, k) expected");
  }
  const size_t groups = id.size() - 2;
  const int64_t n = id[groups], k = id[groups + 1];
  if (xd.back() != n || od.back() != n) {
    return ffi::Error::InvalidArgument("ell_matvec: state size differs from the matrix's N");
  }
  for (size_t a = 0; a < id.size(); ++a) {
    if (val.dimensions()[a] != id[a]) return ffi::Error::InvalidArgument("ell_matvec: idx and val shapes differ");
  }
  const int64_t go = Prod(od, 0, groups), gx = Prod(xd, 0, groups), gi = Prod(id, 0, groups);
  const int64_t m = Prod(od, groups, od.size() - 1);
  if ((gx != 1 && gx != go) || (gi != 1 && gi != go) || Prod(xd, groups, xd.size() - 1) != m) {
    return ffi::Error::InvalidArgument("ell_matvec: group axes of x, idx and out do not broadcast");
  }
  for (int64_t g = 0; g < go; ++g) {
    Matvec(x.typed_data() + (gx == 1 ? 0 : g * m * n), idx.typed_data() + (gi == 1 ? 0 : g * n * k),
           val.typed_data() + (gi == 1 ? 0 : g * n * k), m, n, k, out->typed_data() + g * m * n);
  }
  return ffi::Error::Success();
}

}  // namespace

XLA_FFI_DEFINE_HANDLER_SYMBOL(EslEllMatvec, EllMatvecImpl,
                              ffi::Ffi::Bind()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Arg<ffi::Buffer<ffi::S32>>()
                                  .Arg<ffi::Buffer<ffi::F32>>()
                                  .Ret<ffi::Buffer<ffi::F32>>());
