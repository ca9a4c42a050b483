// One post-norm decoder layer, PyTorch's
// nn.TransformerEncoderLayer(norm_first=False, activation="relu") in eval mode
// applied with a causal mask:
//   x = LN1(x + out_proj(attention(in_proj(x))))
//   x = LN2(x + linear2(relu(linear1(x))))
#ifndef QK_DECODER_LAYER_H
#define QK_DECODER_LAYER_H

#include "qk_attention.h"
#include "qk_feedforward.h"
#include "qk_layernorm.h"
#include "qk_linear.h"

namespace qk {

// Weights come in PyTorch's names and [out][in] layouts.
// struct decoder_config {
//   static const unsigned seq_len, d_model, n_head, head_dim, d_ff, par, par_out;
//   static const unsigned part;  // max(par, par_out): the words per cycle a linear reads or writes
//   static constexpr float eps;
// };
template <class CFG>
void decoder_layer(data_t x[CFG::seq_len][CFG::d_model],
                   const weight_t in_proj_w[3 * CFG::d_model][CFG::d_model], const weight_t in_proj_b[3 * CFG::d_model],
                   const weight_t out_proj_w[CFG::d_model][CFG::d_model], const weight_t out_proj_b[CFG::d_model],
                   const weight_t norm1_w[CFG::d_model], const weight_t norm1_b[CFG::d_model],
                   const weight_t linear1_w[CFG::d_ff][CFG::d_model], const weight_t linear1_b[CFG::d_ff],
                   const weight_t linear2_w[CFG::d_model][CFG::d_ff], const weight_t linear2_b[CFG::d_model],
                   const weight_t norm2_w[CFG::d_model], const weight_t norm2_b[CFG::d_model]) {
    typedef linear_shape<CFG::seq_len, CFG::d_model, 3 * CFG::d_model, CFG::par, CFG::par_out, false> qkv_cfg;
    typedef linear_shape<CFG::seq_len, CFG::d_model, CFG::d_model, CFG::par, CFG::par_out, false> proj_cfg;
    static data_t qkv[CFG::seq_len][3 * CFG::d_model];
    static data_t heads[CFG::seq_len][CFG::d_model];
    static data_t branch[CFG::seq_len][CFG::d_model];
    // The attention reads q_i and k_j of every head (d_model columns each,
    // column c of q and of k in one dual-port bank) and writes all heads of
    // one output row per cycle; every linear reads par and writes par_out
    // consecutive columns.
#pragma HLS ARRAY_PARTITION variable = qkv cyclic factor = CFG::d_model dim = 2
#pragma HLS ARRAY_PARTITION variable = heads cyclic factor = CFG::d_model dim = 2
#pragma HLS ARRAY_PARTITION variable = branch cyclic factor = CFG::part dim = 2

    linear<qkv_cfg>(x, qkv, in_proj_w, in_proj_b);
    causal_attention<CFG>(qkv, heads);
    linear<proj_cfg>(heads, branch, out_proj_w, out_proj_b);
    add_layernorm<CFG>(x, branch, norm1_w, norm1_b);
    feedforward<CFG>(x, branch, linear1_w, linear1_b, linear2_w, linear2_b);
    add_layernorm<CFG>(x, branch, norm2_w, norm2_b);
}

}  // namespace qk

#endif  // QK_DECODER_LAYER_H
