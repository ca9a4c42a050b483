// Residual add and layer norm: y = LN(a + b) * gamma + beta, per token.
//
// Post-norm as in PyTorch's TransformerEncoderLayer(norm_first=False):
// x = LN1(x + SA(x)); x = LN2(x + FF(x)). The sum is formed in nl_t (float)
// so that the residual cannot saturate a narrow fixed-point type before it is
// normalised; mean and biased variance (PyTorch's) are float too, with
// 1/sqrt(var + eps) taken once per token.
#ifndef QK_LAYERNORM_H
#define QK_LAYERNORM_H

#include "qk_types.h"

namespace qk {

// struct layernorm_config {
//   static const unsigned seq_len, d_model;
//   static constexpr float eps;
// };
template <class CFG>
void add_layernorm(const data_t a[CFG::seq_len][CFG::d_model], const data_t b[CFG::seq_len][CFG::d_model],
                   data_t y[CFG::seq_len][CFG::d_model], const weight_t gamma[CFG::d_model],
                   const weight_t beta[CFG::d_model]) {
    nl_t row[CFG::d_model];
tokens:
    for (unsigned t = 0; t < CFG::seq_len; ++t) {
        nl_t sum = 0;
    add:
        for (unsigned c = 0; c < CFG::d_model; ++c) {
#pragma HLS PIPELINE II = 1
            row[c] = nl_t(a[t][c]) + nl_t(b[t][c]);
            sum += row[c];
        }
        const nl_t mean = sum / nl_t(CFG::d_model);
        nl_t sq = 0;
    variance:
        for (unsigned c = 0; c < CFG::d_model; ++c) {
#pragma HLS PIPELINE II = 1
            const nl_t dev = row[c] - mean;
            sq += dev * dev;
        }
        const nl_t rstd = nl_t(1) / QK_SQRT(sq / nl_t(CFG::d_model) + nl_t(CFG::eps));
    scale:
        for (unsigned c = 0; c < CFG::d_model; ++c) {
#pragma HLS PIPELINE II = 1
            y[t][c] = data_t((row[c] - mean) * rstd * nl_t(gamma[c]) + nl_t(beta[c]));
        }
    }
}

}  // namespace qk

#endif  // QK_LAYERNORM_H
