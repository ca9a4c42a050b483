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
// Scheduling: the heads are independent, so every loop below handles all
// n_head heads in the same iteration (the head loops are unrolled, the
// per-head buffers partitioned by head). Three pipelines, II = 1 each:
//   scores   the causal triangle (i, j <= i) flattened into one loop of
//            seq_len (seq_len + 1) / 2 iterations, so the pipeline fills
//            once per layer instead of once per query; hd MACs per head
//            unrolled; the row max is a compare-select carried from j to
//            j + 1 and restarted at j = 0.
//   weighted j outer, i inner over the full square (entries i < j add
//            nothing), row_par rows i per iteration. The softmax's exp is taken here, where e_ij is
//            consumed: e_ij = exp(s_ij - max_i), total[i] += e_ij,
//            acc[i][:] += e_ij v_j (an exp core per head, no separate exp
//            pass). Consecutive iterations update different rows i, and the
//            same row comes back only after seq_len iterations, so the float
//            accumulation is not a loop-carried dependency at II = 1 (hence
//            DEPENDENCE ... false; valid while seq_len / row_par exceeds the
//            adder latency, see the static_assert). Visiting the square instead of
//            the triangle doubles the trip count but removes an II =
//            adder-latency stall, which costs more.
//   normalise one reciprocal per query row and head, hd multiplies each,
//            spread over norm_reuse cycles (fewer float multipliers).
// Every sum runs over j in increasing order, as in the sequential loops of
// quattro_ros/inference/fpga/emulation.py, so the reordering of the loops changes no bit.
#ifndef QK_ATTENTION_H
#define QK_ATTENTION_H

#include "qk_csim_fast.h"
#include "qk_types.h"

namespace qk {

// struct attention_config {
//   static const unsigned seq_len, d_model, n_head, head_dim;
//   static const unsigned triangle;    // seq_len * (seq_len + 1) / 2, the causal (i, j) pairs
//   static const unsigned row_par;     // query rows of the weighted sum per cycle
//   static const unsigned norm_reuse;  // cycles per row of the normalisation
//                                      // (head_dim / norm_reuse multipliers per head)
// };
template <class CFG>
void causal_attention(const data_t qkv[CFG::seq_len][3 * CFG::d_model],
                      data_t out[CFG::seq_len][CFG::d_model]) {
    static_assert(CFG::head_dim * CFG::n_head == CFG::d_model, "d_model must be n_head * head_dim");
    static_assert(CFG::seq_len >= 8 * CFG::row_par,
                  "the weighted sum relies on >= 8 iterations between updates of a row");
    static_assert(CFG::triangle * 2 == CFG::seq_len * (CFG::seq_len + 1), "triangle must be L (L + 1) / 2");
    const nl_t scale = nl_t(1) / QK_SQRT(nl_t(CFG::head_dim));
    static nl_t score[CFG::n_head][CFG::seq_len][CFG::seq_len];
    static nl_t row_max[CFG::n_head][CFG::seq_len];
    static nl_t acc[CFG::n_head][CFG::seq_len][CFG::head_dim];
    static nl_t total[CFG::n_head][CFG::seq_len];
    nl_t m[CFG::n_head];
#pragma HLS ARRAY_PARTITION variable = score complete dim = 1
#pragma HLS ARRAY_PARTITION variable = score cyclic factor = CFG::row_par dim = 2
#pragma HLS ARRAY_PARTITION variable = row_max complete dim = 1
#pragma HLS ARRAY_PARTITION variable = row_max cyclic factor = CFG::row_par dim = 2
#pragma HLS ARRAY_PARTITION variable = acc complete dim = 1
#pragma HLS ARRAY_PARTITION variable = acc cyclic factor = CFG::row_par dim = 2
#pragma HLS ARRAY_PARTITION variable = acc complete dim = 3
#pragma HLS ARRAY_PARTITION variable = total complete dim = 1
#pragma HLS ARRAY_PARTITION variable = total cyclic factor = CFG::row_par dim = 2
#pragma HLS ARRAY_PARTITION variable = m complete
#if QK_CSIM_FAST
    // C simulation only: q and k as raw integers for csim::dot (qk_csim_fast.h).
    static long long qkr[CFG::seq_len][2 * CFG::d_model];
    for (unsigned t = 0; t < CFG::seq_len; ++t)
        for (unsigned c = 0; c < 2 * CFG::d_model; ++c) qkr[t][c] = csim::raw(qkv[t][c]);
#endif

    unsigned i = 0, j = 0;
scores:
    for (unsigned n = 0; n < CFG::triangle; ++n) {
#pragma HLS PIPELINE II = 1
    score_heads:
        for (unsigned h = 0; h < CFG::n_head; ++h) {
            const unsigned qo = h * CFG::head_dim;
            const unsigned ko = CFG::d_model + h * CFG::head_dim;
#if QK_CSIM_FAST
            const accum_t dot = csim::dot<CFG::head_dim>(&qkr[i][qo], &qkr[j][ko], 0);
#else
            accum_t dot = 0;
        dot_lanes:
            for (unsigned c = 0; c < CFG::head_dim; ++c) {
                dot += qkv[i][qo + c] * qkv[j][ko + c];
            }
#endif
            const nl_t s = nl_t(dot) * scale;
            score[h][i][j] = s;
            if (j == 0 || s > m[h]) m[h] = s;
            if (j == i) row_max[h][i] = m[h];
        }
        if (j == i) {
            ++i;
            j = 0;
        } else {
            ++j;
        }
    }
keys:
    for (unsigned jj = 0; jj < CFG::seq_len; ++jj) {
    rows:
        for (unsigned i0 = 0; i0 < CFG::seq_len; i0 += CFG::row_par) {
#pragma HLS PIPELINE II = 1
#pragma HLS DEPENDENCE variable = acc inter false
#pragma HLS DEPENDENCE variable = total inter false
        row_lanes:
            for (unsigned r = 0; r < CFG::row_par; ++r) {
                const unsigned ii = i0 + r;
            weight_heads:
                for (unsigned h = 0; h < CFG::n_head; ++h) {
                    if (ii < CFG::seq_len && ii >= jj) {
                        const unsigned vo = 2 * CFG::d_model + h * CFG::head_dim;
                        const nl_t e = QK_EXP(score[h][ii][jj] - row_max[h][ii]);
                        // 0 + e, as a cleared accumulator would give: the same bits.
                        total[h][ii] = (jj == 0 ? nl_t(0) : total[h][ii]) + e;
                    value_lanes:
                        for (unsigned c = 0; c < CFG::head_dim; ++c) {
                            acc[h][ii][c] = (jj == 0 ? nl_t(0) : acc[h][ii][c]) + e * nl_t(qkv[jj][vo + c]);
                        }
                    }
                }
            }
        }
    }
normalise:
    for (unsigned ii = 0; ii < CFG::seq_len; ++ii) {
#pragma HLS PIPELINE II = CFG::norm_reuse
    out_heads:
        for (unsigned h = 0; h < CFG::n_head; ++h) {
            const nl_t inv = nl_t(1) / total[h][ii];
        out_lanes:
            for (unsigned c = 0; c < CFG::head_dim; ++c) {
                out[ii][h * CFG::head_dim + c] = data_t(acc[h][ii][c] * inv);
            }
        }
    }
}

}  // namespace qk

#endif  // QK_ATTENTION_H
