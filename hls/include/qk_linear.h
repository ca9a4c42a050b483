// Linear layer over a sequence: y[t][o] = b[o] + sum_k x[t][k] * w[o][k].
//
// Weights keep PyTorch's [out][in] layout so the exported buffer is a plain
// concatenation of the state dict. Scheduling (hls4ml's "reuse factor" idea):
// the output loop is pipelined with II = n_in / par, and the dot product
// inside it is unrolled, so HLS builds par multipliers and reuses each of them
// n_in / par times per output. One output leaves every II cycles, the loop
// nest (rows x cols, a perfect nest that HLS flattens) pays its pipeline depth
// once, and there is no loop-carried accumulator between outputs -- which is
// what lets the float build keep the same II as the fixed one. It needs par
// words of x[t] and of w[o] per cycle: both are partitioned cyclically by par
// along the input dimension (where they are declared: qk_decoder.cpp,
// qk_decoder_layer.h, qk_feedforward.h).
#ifndef QK_LINEAR_H
#define QK_LINEAR_H

#include "qk_csim_fast.h"
#include "qk_types.h"

namespace qk {

// struct linear_config {
//   static const unsigned seq_len, n_in, n_out, par;
//   static const unsigned reuse;   // n_in / par: cycles per output (the II)
//   static const bool relu;
// };
// A ready-made linear_config for layers composed from a bigger config.
template <unsigned SEQ, unsigned IN, unsigned OUT, unsigned PAR, bool RELU>
struct linear_shape {
    static const unsigned seq_len = SEQ, n_in = IN, n_out = OUT, par = PAR, reuse = IN / PAR;
    static const bool relu = RELU;
};

template <class CFG>
void linear(const data_t x[CFG::seq_len][CFG::n_in], data_t y[CFG::seq_len][CFG::n_out],
            const weight_t w[CFG::n_out][CFG::n_in], const weight_t b[CFG::n_out]) {
    static_assert(CFG::n_in % CFG::par == 0, "the parallelism must divide the input width");
    static_assert(CFG::reuse * CFG::par == CFG::n_in, "reuse must be n_in / par");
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
    cols:
        for (unsigned o = 0; o < CFG::n_out; ++o) {
#pragma HLS PIPELINE II = CFG::reuse
            accum_t acc = b[o];
        chunks:
            for (unsigned k = 0; k < CFG::n_in; ++k) {
                // Products are exact (ap_fixed<2W,2I>); the sum is widened to accum_t.
                acc += x[t][k] * w[o][k];
            }
            if (CFG::relu && acc < accum_t(0)) acc = 0;
            y[t][o] = data_t(acc);
        }
    }
}

}  // namespace qk

#endif  // QK_LINEAR_H
