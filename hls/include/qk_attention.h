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
// Numbers: q.k is accumulated in accum_t (exact for fixed point) and
// converted once to nl_t (float); exp, the softmax sums and the final
// division are float in both builds (see qk_types.h).
//
// Scheduling, per head:
//   scores   (i, j <= i) triangle, PIPELINE II=1, hd MACs unrolled; the row
//            max is a compare-select carried from j to j+1.
//   exp      the same triangle, II=1: e_ij = exp(s_ij - max_i), kept in a
//            [L][L] buffer.
//   weighted j outer, i inner over the full square (entries i < j add zero):
//            acc[i][:] += e_ij * v_j and sum[i] += e_ij. Consecutive
//            iterations update different rows i, and the same row comes back
//            only after seq_len iterations, so the float accumulation is not
//            a loop-carried dependency at II=1 (hence DEPENDENCE ... false;
//            valid while seq_len exceeds the adder latency, see the
//            static_assert). Visiting the square instead of the triangle
//            doubles the trip count but removes an II = adder-latency stall,
//            which costs more.
//   normalise one reciprocal per query row, hd multiplies, II=1.
#ifndef QK_ATTENTION_H
#define QK_ATTENTION_H

#include "qk_csim_fast.h"
#include "qk_types.h"

namespace qk {

// struct attention_config {
//   static const unsigned seq_len, d_model, n_head, head_dim;
//   static const unsigned avg_keys;  // (seq_len + 1) / 2, the mean keys per query
// };
template <class CFG>
void causal_attention(const data_t qkv[CFG::seq_len][3 * CFG::d_model],
                      data_t out[CFG::seq_len][CFG::d_model]) {
    static_assert(CFG::head_dim * CFG::n_head == CFG::d_model, "d_model must be n_head * head_dim");
    static_assert(CFG::seq_len >= 8, "the weighted-sum loop relies on >= 8 iterations between updates of a row");
    const nl_t scale = nl_t(1) / QK_SQRT(nl_t(CFG::head_dim));
    static nl_t prob[CFG::seq_len][CFG::seq_len];
    static nl_t acc[CFG::seq_len][CFG::head_dim];
    static nl_t total[CFG::seq_len];
    data_t qrow[CFG::head_dim];
#pragma HLS ARRAY_PARTITION variable = acc complete dim = 2
#pragma HLS ARRAY_PARTITION variable = qrow complete
#if QK_CSIM_FAST
    // C simulation only: q and k as raw integers for csim::dot (qk_csim_fast.h).
    static long long qkr[CFG::seq_len][2 * CFG::d_model];
    for (unsigned t = 0; t < CFG::seq_len; ++t)
        for (unsigned c = 0; c < 2 * CFG::d_model; ++c) qkr[t][c] = csim::raw(qkv[t][c]);
#endif

heads:
    for (unsigned h = 0; h < CFG::n_head; ++h) {
        const unsigned qo = h * CFG::head_dim;
        const unsigned ko = CFG::d_model + h * CFG::head_dim;
        const unsigned vo = 2 * CFG::d_model + h * CFG::head_dim;
    queries:
        for (unsigned i = 0; i < CFG::seq_len; ++i) {
            // q_i is reused by every key: keep it in registers.
        load_q:
            for (unsigned c = 0; c < CFG::head_dim; ++c) {
#pragma HLS UNROLL
                qrow[c] = qkv[i][qo + c];
            }
            nl_t m = -INFINITY;
        scores:
            for (unsigned j = 0; j <= i; ++j) {
#pragma HLS LOOP_TRIPCOUNT min = 1 max = CFG::seq_len avg = CFG::avg_keys
#pragma HLS PIPELINE II = 1
#if QK_CSIM_FAST
                const accum_t dot = csim::dot<CFG::head_dim>(&qkr[i][qo], &qkr[j][ko], 0);
#else
                accum_t dot = 0;
            dot_lanes:
                for (unsigned c = 0; c < CFG::head_dim; ++c) {
#pragma HLS UNROLL
                    dot += qrow[c] * qkv[j][ko + c];
                }
#endif
                const nl_t s = nl_t(dot) * scale;
                prob[i][j] = s;
                if (s > m) m = s;
            }
        softmax_exp:
            for (unsigned j = 0; j <= i; ++j) {
#pragma HLS LOOP_TRIPCOUNT min = 1 max = CFG::seq_len avg = CFG::avg_keys
#pragma HLS PIPELINE II = 1
                prob[i][j] = QK_EXP(prob[i][j] - m);
            }
            total[i] = 0;
        clear:
            for (unsigned c = 0; c < CFG::head_dim; ++c) {
#pragma HLS UNROLL
                acc[i][c] = 0;
            }
        }
    keys:
        for (unsigned j = 0; j < CFG::seq_len; ++j) {
        rows:
            for (unsigned i = 0; i < CFG::seq_len; ++i) {
#pragma HLS PIPELINE II = 1
#pragma HLS DEPENDENCE variable = acc inter false
#pragma HLS DEPENDENCE variable = total inter false
                if (i >= j) {
                    const nl_t e = prob[i][j];
                    total[i] += e;
                value_lanes:
                    for (unsigned c = 0; c < CFG::head_dim; ++c) {
                        acc[i][c] += e * nl_t(qkv[j][vo + c]);
                    }
                }
            }
        }
    normalise:
        for (unsigned i = 0; i < CFG::seq_len; ++i) {
#pragma HLS PIPELINE II = 1
            const nl_t inv = nl_t(1) / total[i];
        out_lanes:
            for (unsigned c = 0; c < CFG::head_dim; ++c) {
                out[i][qo + c] = data_t(acc[i][c] * inv);
            }
        }
    }
}

}  // namespace qk

#endif  // QK_ATTENTION_H
