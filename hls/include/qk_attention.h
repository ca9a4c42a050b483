// Causal multi-head self-attention, PyTorch's nn.MultiheadAttention semantics.
//
//   [q | k | v] = x W_in^T + b_in         (one linear, W_in = in_proj_weight)
//   per head h (columns h*hd .. h*hd+hd-1, hd = d_model / n_head):
//     s_ij = (q_i . k_j) / sqrt(hd)        for j <= i (the causal mask: the
//                                          masked scores are -inf in PyTorch,
//                                          i.e. they contribute exp(-inf) = 0,
//                                          so they are simply not visited)
//     p_ij = exp(s_ij - max_j s_ij) / sum_j exp(s_ij - max_j s_ij)
//     o_i  = sum_j p_ij v_j
//   out = concat_h(o) W_out^T + b_out     (done by the caller with linear<>)
//
// Scores and probabilities are nl_t (float): q.k is accumulated in accum_t
// (exact for fixed point), then converted once; exp, the running sum and the
// final division are float. Token i visits i+1 keys, so the score loops have
// a variable trip count (LOOP_TRIPCOUNT tells the scheduler the mean).
#ifndef QK_ATTENTION_H
#define QK_ATTENTION_H

#include "qk_types.h"

namespace qk {

// struct attention_config {
//   static const unsigned seq_len, d_model, n_head, head_dim;
// };
template <class CFG>
void causal_attention(const data_t qkv[CFG::seq_len][3 * CFG::d_model],
                      data_t out[CFG::seq_len][CFG::d_model]) {
    static_assert(CFG::head_dim * CFG::n_head == CFG::d_model, "d_model must be n_head * head_dim");
    const nl_t scale = nl_t(1) / QK_SQRT(nl_t(CFG::head_dim));
    nl_t score[CFG::seq_len];
    nl_t acc[CFG::head_dim];
#pragma HLS ARRAY_PARTITION variable = acc complete

heads:
    for (unsigned h = 0; h < CFG::n_head; ++h) {
        const unsigned qo = h * CFG::head_dim;
        const unsigned ko = CFG::d_model + h * CFG::head_dim;
        const unsigned vo = 2 * CFG::d_model + h * CFG::head_dim;
    queries:
        for (unsigned i = 0; i < CFG::seq_len; ++i) {
            nl_t best = -INFINITY;
        scores:
            for (unsigned j = 0; j <= i; ++j) {
#pragma HLS LOOP_TRIPCOUNT min = 1 max = CFG::seq_len avg = (CFG::seq_len + 1) / 2
#pragma HLS PIPELINE II = 1
                accum_t dot = 0;
            dot_lanes:
                for (unsigned c = 0; c < CFG::head_dim; ++c) {
#pragma HLS UNROLL
                    dot += qkv[i][qo + c] * qkv[j][ko + c];
                }
                const nl_t s = nl_t(dot) * scale;
                score[j] = s;
                if (s > best) best = s;
            }
            nl_t total = 0;
        softmax_exp:
            for (unsigned j = 0; j <= i; ++j) {
#pragma HLS LOOP_TRIPCOUNT min = 1 max = CFG::seq_len avg = (CFG::seq_len + 1) / 2
#pragma HLS PIPELINE II = 1
                const nl_t e = QK_EXP(score[j] - best);
                score[j] = e;
                total += e;
            }
        clear:
            for (unsigned c = 0; c < CFG::head_dim; ++c) {
#pragma HLS UNROLL
                acc[c] = 0;
            }
        weighted_values:
            for (unsigned j = 0; j <= i; ++j) {
#pragma HLS LOOP_TRIPCOUNT min = 1 max = CFG::seq_len avg = (CFG::seq_len + 1) / 2
#pragma HLS PIPELINE II = 1
            value_lanes:
                for (unsigned c = 0; c < CFG::head_dim; ++c) {
#pragma HLS UNROLL
                    acc[c] += score[j] * nl_t(qkv[j][vo + c]);
                }
            }
            // One reciprocal per query row instead of head_dim divisions.
            const nl_t inv = nl_t(1) / total;
        normalise:
            for (unsigned c = 0; c < CFG::head_dim; ++c) {
#pragma HLS UNROLL
                out[i][qo + c] = data_t(acc[c] * inv);
            }
        }
    }
}

}  // namespace qk

#endif  // QK_ATTENTION_H
