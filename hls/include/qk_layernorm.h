// Residual add and layer norm, in place: x = LN(x + b) * gamma + beta, per token.
//
// Post-norm as in PyTorch's TransformerEncoderLayer(norm_first=False):
// x = LN1(x + SA(x)); x = LN2(x + FF(x)). The sum is formed in nl_t (float)
// so that the residual cannot saturate a narrow fixed-point type before it is
// normalised; mean and biased variance (PyTorch's) are float too, with
// 1/sqrt(var + eps) taken once per token.
//
// Scheduling: the token loop is pipelined with II = d_model / ln_par and the
// work of one token is unrolled inside it, so the float sums become adder
// chains *within* an iteration (long latency, paid once) instead of
// loop-carried dependencies (which would force II = adder latency per
// element). Each token touches only its own row, so iterations are
// independent (the DEPENDENCE pragma tells HLS the in-place update is safe).
// An iteration reads d_model words of x, b, gamma and beta in II cycles:
// each is partitioned cyclically by at least ln_par (qk_decoder.cpp,
// qk_decoder_layer.h), which the cycle model's partition check verifies.
#ifndef QK_LAYERNORM_H
#define QK_LAYERNORM_H

#include "qk_types.h"

namespace qk {

// struct layernorm_config {
//   static const unsigned seq_len, d_model;
//   static const unsigned ln_reuse;  // d_model / ln_par: cycles per token (the II)
//   static constexpr float eps;
// };
template <class CFG>
void add_layernorm(data_t x[CFG::seq_len][CFG::d_model], const data_t b[CFG::seq_len][CFG::d_model],
                   const weight_t gamma[CFG::d_model], const weight_t beta[CFG::d_model]) {
tokens:
    for (unsigned t = 0; t < CFG::seq_len; ++t) {
#pragma HLS PIPELINE II = CFG::ln_reuse
#pragma HLS DEPENDENCE variable = x inter false
        nl_t row[CFG::d_model];
#pragma HLS ARRAY_PARTITION variable = row complete
        nl_t sum = 0;
    add:
        for (unsigned c = 0; c < CFG::d_model; ++c) {
            row[c] = nl_t(x[t][c]) + nl_t(b[t][c]);
            sum += row[c];
        }
        const nl_t mean = sum / nl_t(CFG::d_model);
        nl_t sq = 0;
    variance:
        for (unsigned c = 0; c < CFG::d_model; ++c) {
            const nl_t dev = row[c] - mean;
            sq += dev * dev;
        }
        const nl_t rstd = nl_t(1) / QK_SQRT(sq / nl_t(CFG::d_model) + nl_t(CFG::eps));
    scale:
        for (unsigned c = 0; c < CFG::d_model; ++c) {
            x[t][c] = data_t((row[c] - mean) * rstd * nl_t(gamma[c]) + nl_t(beta[c]));
        }
    }
}

}  // namespace qk

#endif  // QK_LAYERNORM_H
