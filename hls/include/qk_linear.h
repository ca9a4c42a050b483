// Linear layer over a sequence: y[t][o] = b[o] + sum_k x[t][k] * w[o][k].
//
// Weights keep PyTorch's [out][in] layout so the exported buffer is a plain
// concatenation of the state dict. The dot product is split into chunks of
// CFG::par lanes; one chunk per cycle (PIPELINE II=1 on the chunk loop) and
// the lanes unrolled into a adder tree. That needs CFG::par words of x[t] and
// w[o] per cycle, hence the cyclic partition of both along the input
// dimension by CFG::par (declared where the arrays live: qk_decoder.cpp).
#ifndef QK_LINEAR_H
#define QK_LINEAR_H

#include "qk_types.h"

namespace qk {

// struct linear_config {
//   static const unsigned seq_len, n_in, n_out, par;
//   static const bool relu;
// };
// A ready-made linear_config for layers composed from a bigger config.
template <unsigned SEQ, unsigned IN, unsigned OUT, unsigned PAR, bool RELU>
struct linear_shape {
    static const unsigned seq_len = SEQ, n_in = IN, n_out = OUT, par = PAR;
    static const bool relu = RELU;
};

template <class CFG>
void linear(const data_t x[CFG::seq_len][CFG::n_in], data_t y[CFG::seq_len][CFG::n_out],
            const weight_t w[CFG::n_out][CFG::n_in], const weight_t b[CFG::n_out]) {
    static_assert(CFG::n_in % CFG::par == 0, "the parallelism must divide the input width");
rows:
    for (unsigned t = 0; t < CFG::seq_len; ++t) {
    cols:
        for (unsigned o = 0; o < CFG::n_out; ++o) {
            accum_t acc = b[o];
        chunks:
            for (unsigned k0 = 0; k0 < CFG::n_in; k0 += CFG::par) {
#pragma HLS PIPELINE II = 1
                accum_t part = 0;
            lanes:
                for (unsigned u = 0; u < CFG::par; ++u) {
#pragma HLS UNROLL
                    part += x[t][k0 + u] * w[o][k0 + u];  // exact product, widened on the add
                }
                acc += part;
            }
            if (CFG::relu && acc < accum_t(0)) acc = 0;
            y[t][o] = data_t(acc);
        }
    }
}

}  // namespace qk

#endif  // QK_LINEAR_H
