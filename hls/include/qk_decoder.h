// The kernel's compile-time shape and its top function.
//
// QK_CONFIG_HEADER names the generated config (default "quattro_config.h",
// found through -I<config dir>): it fixes the sequence length, widths, heads
// and layer count of one checkpoint. Everything else follows from it.
#ifndef QK_DECODER_H
#define QK_DECODER_H

#ifndef QK_CONFIG_HEADER
#define QK_CONFIG_HEADER "quattro_config.h"
#endif
#include QK_CONFIG_HEADER

#include "qk_decoder_layer.h"

namespace qk {

struct decoder_config {
    static const unsigned seq_len = QK_SEQ_LEN;
    static const unsigned d_model = QK_D_MODEL;
    static const unsigned n_head = QK_N_HEAD;
    static const unsigned head_dim = QK_D_MODEL / QK_N_HEAD;
    static const unsigned d_ff = QK_D_FF;
    static const unsigned n_layers = QK_N_LAYERS;
    static const unsigned par = QK_PAR;
    static const unsigned par_out = QK_PAR_OUT;
    static const unsigned part = QK_PAR > QK_PAR_OUT ? QK_PAR : QK_PAR_OUT;
    static const unsigned triangle = QK_SEQ_LEN * (QK_SEQ_LEN + 1) / 2;
    // The attention's weighted sum takes 2 query rows per cycle where the sequence is long enough
    // for the float accumulation's dependence distance; its normalisation 4 cycles per row.
    static const unsigned row_par = QK_SEQ_LEN >= 32 ? 2 : 1;
    static const unsigned norm_reuse = 4;
    static const unsigned ln_reuse = QK_D_MODEL / QK_LN_PAR;
    static constexpr float eps = QK_LN_EPS;
};

static_assert(QK_D_MODEL % QK_N_HEAD == 0, "d_model must be a multiple of n_head");
static_assert(QK_D_MODEL % QK_PAR == 0 && QK_D_FF % QK_PAR == 0, "QK_PAR must divide d_model and d_ff");
static_assert(QK_D_MODEL % QK_LN_PAR == 0 && QK_LN_PAR <= decoder_config::part, "QK_LN_PAR must divide d_model");
static_assert(QK_D_MODEL % QK_PAR_OUT == 0 && QK_D_FF % QK_PAR_OUT == 0, "QK_PAR_OUT must divide d_model and d_ff");

// Words of one layer's weights in the exported buffer, in this order:
// in_proj_w, in_proj_b, out_proj_w, out_proj_b, norm1_w, norm1_b,
// linear1_w, linear1_b, linear2_w, linear2_b, norm2_w, norm2_b.
static const unsigned long kLayerWords =
    3ul * QK_D_MODEL * QK_D_MODEL + 3ul * QK_D_MODEL + 1ul * QK_D_MODEL * QK_D_MODEL + QK_D_MODEL +
    2ul * QK_D_MODEL + 1ul * QK_D_FF * QK_D_MODEL + QK_D_FF + 1ul * QK_D_MODEL * QK_D_FF + QK_D_MODEL +
    2ul * QK_D_MODEL;
static const unsigned long kWeightWords = kLayerWords * QK_N_LAYERS;
static const unsigned long kTokenWords = 1ul * QK_SEQ_LEN * QK_D_MODEL;
static_assert(kWeightWords == QK_WEIGHT_WORDS, "config header's QK_WEIGHT_WORDS disagrees with the layout");
static_assert(kTokenWords == QK_TOKEN_WORDS, "config header's QK_TOKEN_WORDS disagrees with the shape");

// Control word of the top function.
enum mode_t { MODE_DECODE = 0, MODE_LOAD_WEIGHTS = 1 };

}  // namespace qk

// Top function.
//   mode == MODE_LOAD_WEIGHTS: copy kWeightWords words from `weights` into the
//     on-chip weight memories (once per checkpoint); tokens are not touched.
//   mode == MODE_DECODE: tokens_out = decode(tokens_in), both [seq_len][d_model]
//     row-major; `weights` is not read.
extern "C" void quattro_decoder(const qk::io_t *tokens_in, qk::io_t *tokens_out, const qk::io_t *weights,
                                int mode);

#endif  // QK_DECODER_H
