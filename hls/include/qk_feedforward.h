// Position-wise feed-forward block: linear2(relu(linear1(x))).
//
// PyTorch's TransformerEncoderLayer with activation="relu"; dropout is the
// identity in eval mode, so there is none here. The hidden activations stay
// on chip ([seq_len][d_ff], partitioned like every linear input).
#ifndef QK_FEEDFORWARD_H
#define QK_FEEDFORWARD_H

#include "qk_linear.h"

namespace qk {

// struct feedforward_config {
//   static const unsigned seq_len, d_model, d_ff, par, par_out, part;
// };
template <class CFG>
void feedforward(const data_t x[CFG::seq_len][CFG::d_model], data_t y[CFG::seq_len][CFG::d_model],
                 const weight_t w1[CFG::d_ff][CFG::d_model], const weight_t b1[CFG::d_ff],
                 const weight_t w2[CFG::d_model][CFG::d_ff], const weight_t b2[CFG::d_model]) {
    typedef linear_shape<CFG::seq_len, CFG::d_model, CFG::d_ff, CFG::par, CFG::par_out, true> up_cfg;
    typedef linear_shape<CFG::seq_len, CFG::d_ff, CFG::d_model, CFG::par, CFG::par_out, false> down_cfg;
    static data_t hidden[CFG::seq_len][CFG::d_ff];
#pragma HLS ARRAY_PARTITION variable = hidden cyclic factor = CFG::part dim = 2
    linear<up_cfg>(x, hidden, w1, b1);
    linear<down_cfg>(hidden, y, w2, b2);
}

}  // namespace qk

#endif  // QK_FEEDFORWARD_H
