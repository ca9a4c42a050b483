// Top function of the Quattro decoder kernel: AXI ports, the on-chip weight
// memories and the layer loop.
//
// Weights live in BRAM across calls (the paper's design keeps parameters in
// BRAM too): a board loads them once with mode = MODE_LOAD_WEIGHTS and then
// only moves seq_len * d_model words in and out per inference.
#include "qk_decoder.h"

namespace {

typedef qk::decoder_config cfg;

// The on-chip weight memories, one array per PyTorch tensor with the layer as
// the leading index. Their partitioning is declared in the top function.
qk::weight_t g_in_proj_w[cfg::n_layers][3 * cfg::d_model][cfg::d_model];
qk::weight_t g_in_proj_b[cfg::n_layers][3 * cfg::d_model];
qk::weight_t g_out_proj_w[cfg::n_layers][cfg::d_model][cfg::d_model];
qk::weight_t g_out_proj_b[cfg::n_layers][cfg::d_model];
qk::weight_t g_norm1_w[cfg::n_layers][cfg::d_model];
qk::weight_t g_norm1_b[cfg::n_layers][cfg::d_model];
qk::weight_t g_linear1_w[cfg::n_layers][cfg::d_ff][cfg::d_model];
qk::weight_t g_linear1_b[cfg::n_layers][cfg::d_ff];
qk::weight_t g_linear2_w[cfg::n_layers][cfg::d_model][cfg::d_ff];
qk::weight_t g_linear2_b[cfg::n_layers][cfg::d_model];
qk::weight_t g_norm2_w[cfg::n_layers][cfg::d_model];
qk::weight_t g_norm2_b[cfg::n_layers][cfg::d_model];

template <unsigned N>
void load_vector(const qk::io_t *src, unsigned long &at, qk::weight_t dst[N]) {
copy_vector:
    for (unsigned i = 0; i < N; ++i) {
#pragma HLS PIPELINE II = 1
        dst[i] = src[at + i];
    }
    at += N;
}

template <unsigned R, unsigned C>
void load_matrix(const qk::io_t *src, unsigned long &at, qk::weight_t dst[R][C]) {
copy_rows:
    for (unsigned r = 0; r < R; ++r) {
    copy_cols:
        for (unsigned c = 0; c < C; ++c) {
#pragma HLS PIPELINE II = 1
            dst[r][c] = src[at + c];
        }
        at += C;
    }
}

void load_weights(const qk::io_t *weights) {
    unsigned long at = 0;
load_layers:
    for (unsigned l = 0; l < cfg::n_layers; ++l) {
        load_matrix<3 * cfg::d_model, cfg::d_model>(weights, at, g_in_proj_w[l]);
        load_vector<3 * cfg::d_model>(weights, at, g_in_proj_b[l]);
        load_matrix<cfg::d_model, cfg::d_model>(weights, at, g_out_proj_w[l]);
        load_vector<cfg::d_model>(weights, at, g_out_proj_b[l]);
        load_vector<cfg::d_model>(weights, at, g_norm1_w[l]);
        load_vector<cfg::d_model>(weights, at, g_norm1_b[l]);
        load_matrix<cfg::d_ff, cfg::d_model>(weights, at, g_linear1_w[l]);
        load_vector<cfg::d_ff>(weights, at, g_linear1_b[l]);
        load_matrix<cfg::d_model, cfg::d_ff>(weights, at, g_linear2_w[l]);
        load_vector<cfg::d_model>(weights, at, g_linear2_b[l]);
        load_vector<cfg::d_model>(weights, at, g_norm2_w[l]);
        load_vector<cfg::d_model>(weights, at, g_norm2_b[l]);
    }
}

}  // namespace

extern "C" void quattro_decoder(const qk::io_t *tokens_in, qk::io_t *tokens_out, const qk::io_t *weights,
                                int mode) {
#pragma HLS INTERFACE m_axi port = tokens_in offset = slave bundle = gmem_act depth = QK_TOKEN_WORDS max_widen_bitwidth = 512
#pragma HLS INTERFACE m_axi port = tokens_out offset = slave bundle = gmem_act depth = QK_TOKEN_WORDS max_widen_bitwidth = 512
#pragma HLS INTERFACE m_axi port = weights offset = slave bundle = gmem_w depth = QK_WEIGHT_WORDS
#pragma HLS INTERFACE s_axilite port = tokens_in bundle = control
#pragma HLS INTERFACE s_axilite port = tokens_out bundle = control
#pragma HLS INTERFACE s_axilite port = weights bundle = control
#pragma HLS INTERFACE s_axilite port = mode bundle = control
#pragma HLS INTERFACE s_axilite port = return bundle = control
    // A linear layer reads a par_out x par block of its weight matrix per
    // cycle: par_out rows (cyclic partition of dim 2) of par consecutive
    // input columns, packed into one wide word (reshape of dim 3: one bank
    // per row group instead of par narrow ones, which would waste BRAM).
#pragma HLS ARRAY_RESHAPE variable = g_in_proj_w cyclic factor = QK_PAR dim = 3
#pragma HLS ARRAY_RESHAPE variable = g_out_proj_w cyclic factor = QK_PAR dim = 3
#pragma HLS ARRAY_RESHAPE variable = g_linear1_w cyclic factor = QK_PAR dim = 3
#pragma HLS ARRAY_RESHAPE variable = g_linear2_w cyclic factor = QK_PAR dim = 3
#pragma HLS ARRAY_PARTITION variable = g_in_proj_w cyclic factor = QK_PAR_OUT dim = 2
#pragma HLS ARRAY_PARTITION variable = g_out_proj_w cyclic factor = QK_PAR_OUT dim = 2
#pragma HLS ARRAY_PARTITION variable = g_linear1_w cyclic factor = QK_PAR_OUT dim = 2
#pragma HLS ARRAY_PARTITION variable = g_linear2_w cyclic factor = QK_PAR_OUT dim = 2
    // Biases: par_out per cycle; layer-norm gamma and beta: d_model words per
    // token in d_model / ln_par cycles.
#pragma HLS ARRAY_PARTITION variable = g_in_proj_b cyclic factor = QK_PAR_OUT dim = 2
#pragma HLS ARRAY_PARTITION variable = g_out_proj_b cyclic factor = QK_PAR_OUT dim = 2
#pragma HLS ARRAY_PARTITION variable = g_linear1_b cyclic factor = QK_PAR_OUT dim = 2
#pragma HLS ARRAY_PARTITION variable = g_linear2_b cyclic factor = QK_PAR_OUT dim = 2
#pragma HLS ARRAY_PARTITION variable = g_norm1_w cyclic factor = QK_LN_PAR dim = 2
#pragma HLS ARRAY_PARTITION variable = g_norm1_b cyclic factor = QK_LN_PAR dim = 2
#pragma HLS ARRAY_PARTITION variable = g_norm2_w cyclic factor = QK_LN_PAR dim = 2
#pragma HLS ARRAY_PARTITION variable = g_norm2_b cyclic factor = QK_LN_PAR dim = 2

    if (mode == qk::MODE_LOAD_WEIGHTS) {
        load_weights(weights);
        return;
    }

    static qk::data_t x[cfg::seq_len][cfg::d_model];
#pragma HLS ARRAY_PARTITION variable = x cyclic factor = cfg::part dim = 2

    // par consecutive words per cycle: a burst that HLS widens up to the
    // 512-bit m_axi port (the cycle model charges the narrower of the two).
read_tokens:
    for (unsigned t = 0; t < cfg::seq_len; ++t) {
    read_words:
        for (unsigned c0 = 0; c0 < cfg::d_model; c0 += cfg::par) {
#pragma HLS PIPELINE II = 1
        read_lanes:
            for (unsigned u = 0; u < cfg::par; ++u) x[t][c0 + u] = tokens_in[t * cfg::d_model + c0 + u];
        }
    }

    // The layers run one after another on the same hardware: a loop, not an
    // unrolled chain, which keeps DSP use to one layer's worth.
layers:
    for (unsigned l = 0; l < cfg::n_layers; ++l) {
        qk::decoder_layer<cfg>(x, g_in_proj_w[l], g_in_proj_b[l], g_out_proj_w[l], g_out_proj_b[l], g_norm1_w[l],
                               g_norm1_b[l], g_linear1_w[l], g_linear1_b[l], g_linear2_w[l], g_linear2_b[l],
                               g_norm2_w[l], g_norm2_b[l]);
    }

write_tokens:
    for (unsigned t = 0; t < cfg::seq_len; ++t) {
    write_words:
        for (unsigned c0 = 0; c0 < cfg::d_model; c0 += cfg::par) {
#pragma HLS PIPELINE II = 1
        write_lanes:
            for (unsigned u = 0; u < cfg::par; ++u) tokens_out[t * cfg::d_model + c0 + u] = x[t][c0 + u];
        }
    }
}
