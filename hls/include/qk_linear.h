// Linear layer over a sequence: y[t][o] = b[o] + sum_k x[t][k] * w[o][k].
//
// Weights keep PyTorch's [out][in] layout so the exported buffer is a plain
// concatenation of the state dict. Scheduling: both dimensions of the weight
// matrix are tiled. Each pipeline iteration computes par_out outputs side by
// side (the `lanes` loop), each a dot product whose n_in terms are unrolled
// onto par multipliers reused n_in / par times (hls4ml's "reuse factor"):
// II = n_in / par, par * par_out MACs per cycle, one tile of outputs leaving
// every II cycles. The rows x tiles nest is perfect, so HLS flattens it and
// pays the pipeline depth once; there is no loop-carried accumulator between
// tiles, which lets the float build keep the same II as the fixed one. Per
// cycle it reads par words of x[t] and a par_out x par block of w: x is
// partitioned cyclically by at least par along its columns and w by par_out
// along its rows and par along its columns (qk_decoder.cpp,
// qk_decoder_layer.h, qk_feedforward.h); y takes par_out consecutive words.
//
// Numbers: every output's sum runs over k in the same order whatever the
// tiling, so the tiling changes no bit of either build.
#ifndef QK_LINEAR_H
#define QK_LINEAR_H

#include "qk_csim_fast.h"
#include "qk_types.h"

namespace qk {

// struct linear_config {
//   static const unsigned seq_len, n_in, n_out, par, par_out;
//   static const unsigned reuse;   // n_in / par: cycles per tile of par_out outputs (the II)
//   static const bool relu;
// };
// A ready-made linear_config for layers composed from a bigger config.
template <unsigned SEQ, unsigned IN, unsigned OUT, unsigned PAR, unsigned PAR_OUT, bool RELU>
struct linear_shape {
    static const unsigned seq_len = SEQ, n_in = IN, n_out = OUT, par = PAR, par_out = PAR_OUT, reuse = IN / PAR;
    static const bool relu = RELU;
};

template <class CFG>
void linear(const data_t x[CFG::seq_len][CFG::n_in], data_t y[CFG::seq_len][CFG::n_out],
            const weight_t w[CFG::n_out][CFG::n_in], const weight_t b[CFG::n_out]) {
    static_assert(CFG::n_in % CFG::par == 0, "the parallelism must divide the input width");
    static_assert(CFG::reuse * CFG::par == CFG::n_in, "reuse must be n_in / par");
    static_assert(CFG::n_out % CFG::par_out == 0, "the output parallelism must divide the output width");
#if QK_CSIM_FAST
    // C simulation only: the same sums on raw integers (qk_csim_fast.h), with
    // each weight row converted once and reused over the tokens.
    static long long xr[CFG::seq_len][CFG::n_in];
    long long wr[CFG::n_in];
    for (unsigned t = 0; t < CFG::seq_len; ++t)
        for (unsigned k = 0; k < CFG::n_in; ++k) xr[t][k] = csim::raw(x[t][k]);
    for (unsigned o = 0; o < CFG::n_out; ++o) {
        for (unsigned k = 0; k < CFG::n_in; ++k) wr[k] = csim::raw(w[o][k]);
        const csim::uacc_t init = csim::bias_word(b[o]);
        for (unsigned t = 0; t < CFG::seq_len; ++t) {
            accum_t acc = csim::dot<CFG::n_in>(xr[t], wr, init);
            if (CFG::relu && acc < accum_t(0)) acc = 0;
            y[t][o] = data_t(acc);
        }
    }
    return;
#endif
rows:
    for (unsigned t = 0; t < CFG::seq_len; ++t) {
    tiles:
        for (unsigned o0 = 0; o0 < CFG::n_out; o0 += CFG::par_out) {
#pragma HLS PIPELINE II = CFG::reuse
        lanes:
            for (unsigned u = 0; u < CFG::par_out; ++u) {
                const unsigned o = o0 + u;
                accum_t acc = b[o];
            chunks:
                for (unsigned k = 0; k < CFG::n_in; ++k) {
                    // Products are exact (ap_fixed<2W,2I>, held exactly by accum_t); the sum is widened.
                    const accum_t prod = x[t][k] * w[o][k];
#if defined(QK_FIXED) && QK_FIXED
                    // Narrow fixed-point multipliers in LUTs: the four linear instances would
                    // otherwise need 4 * par * par_out DSPs, more than a Kintex part holds.
#pragma HLS BIND_OP variable = prod op = mul impl = fabric
#endif
                    acc += prod;
                }
                if (CFG::relu && acc < accum_t(0)) acc = 0;
                y[t][o] = data_t(acc);
            }
        }
    }
}

}  // namespace qk

#endif  // QK_LINEAR_H
