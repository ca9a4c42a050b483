// C-simulation speed-up of the fixed-point dot products (never synthesised).
//
// In software, ap_fixed arithmetic goes through ap_private, whose wide
// accumulators (accum_t = ap_fixed<2W+8, 2I+8>, 72 bits at W=32) cost tens of
// instructions per multiply-add. The functions here compute the *same*
// numbers on the raw two's-complement integers instead:
//
//   - the product of two data_t values is exact in 2W-1 bits, i.e. in an
//     int64 for W <= 32;
//   - accum_t wraps (AP_TRN, AP_WRAP) modulo 2^(2W+8), and has exactly the
//     product's 2(W-I) fractional bits, so `acc += x * w` is addition modulo
//     2^(2W+8) of integers. Adding modulo 2^64 (or 2^128 when 2W+8 > 64) and
//     keeping the low 2W+8 bits at the end gives the identical bit pattern
//     for every input, in any order (2^(2W+8) divides the word's modulus);
//   - the bias is converted exactly: accum_t holds b with F more fractional
//     bits, i.e. raw(b) << F.
//
// The kernel's loops stay the specification: qk_linear.h and qk_attention.h
// use these helpers only when QK_CSIM_FAST is 1, which needs a g++/clang
// C simulation (not __SYNTHESIS__), a fixed-point build and W <= 32.
// test/fpga/test_csim_fast.py checks bit-identical outputs against the
// plain loops (-DQK_CSIM_FAST=0) on recorded inputs.
#ifndef QK_CSIM_FAST_H
#define QK_CSIM_FAST_H

#include "qk_types.h"

#if !defined(QK_CSIM_FAST)
#if defined(QK_FIXED) && QK_FIXED && !defined(__SYNTHESIS__) && QK_W <= 32
#define QK_CSIM_FAST 1
#else
#define QK_CSIM_FAST 0
#endif
#endif

#if QK_CSIM_FAST
#if !(defined(QK_FIXED) && QK_FIXED) || defined(__SYNTHESIS__) || QK_W > 32
#error "QK_CSIM_FAST needs a fixed-point C simulation with QK_W <= 32"
#endif
namespace qk {
namespace csim {

static const int kFrac = QK_W - QK_I;       // fractional bits of data_t
static const int kAccW = 2 * QK_W + 8;      // accum_t width
static_assert(accum_t::width == kAccW && accum_t::iwidth == 2 * QK_I + 8, "accum_t is not ap_fixed<2W+8, 2I+8>");

#if 2 * QK_W + 8 <= 64
typedef unsigned long long uacc_t;
#else
typedef unsigned __int128 uacc_t;
#endif

// The sign-extended raw integer of a data_t (value * 2^kFrac).
inline long long raw(const data_t &v) { return v.V.to_int64(); }

// The accum_t whose low kAccW bits are those of s (the wrap of accum_t).
inline accum_t to_accum(uacc_t s) {
    accum_t acc;
#if 2 * QK_W + 8 <= 64
    acc.V = ap_int<kAccW>(static_cast<long long>(s)).V;
#else
    ap_int<kAccW> hi = static_cast<long long>(static_cast<unsigned long long>(s >> 64));
    ap_int<kAccW> lo = ap_uint<64>(static_cast<unsigned long long>(s));
    acc.V = ((hi << 64) | lo).V;
#endif
    return acc;
}

// init + sum_k a[k] * b[k] in accum_t, on raw integers.
template <unsigned N>
inline accum_t dot(const long long *a, const long long *b, uacc_t init) {
    uacc_t s = init;
    for (unsigned k = 0; k < N; ++k) s += static_cast<uacc_t>(static_cast<long long>(a[k] * b[k]));
    return to_accum(s);
}

// accum_t(b) as a raw accumulator word: b's value with kFrac more fractional bits.
inline uacc_t bias_word(const data_t &b) { return static_cast<uacc_t>(static_cast<long long>(raw(b))) << kFrac; }

}  // namespace csim
}  // namespace qk
#endif  // QK_CSIM_FAST

#endif  // QK_CSIM_FAST_H
