// C-callable bridge to the C-simulation of the kernel, for Python's ctypes.
//
// Python speaks float32; the bridge converts to and from the kernel's io_t
// (the identity for the float build, round-to-nearest + saturation for
// ap_fixed), then calls the very top function that Vitis would synthesise.
// The kernel keeps one set of weights (its on-chip memories are globals), so
// one loaded library serves one checkpoint at a time; the Python side reloads
// the weights when another model takes over the library.
#include <cmath>
#include <vector>

#include "qk_decoder.h"

#define QK_STR2(x) #x
#define QK_STR(x) QK_STR2(x)

namespace {
const int kAbiVersion = 2;
}

// The library is built with -fvisibility=hidden so that two of them (two
// checkpoint shapes) can live in one process without one's kernel symbols
// interposing the other's; only the bridge is exported.
#define QK_EXPORT __attribute__((visibility("default")))

extern "C" {

// Writes the compiled shape into out[0..n) and returns how many fields exist:
//   0 abi version, 1 seq_len, 2 d_model, 3 n_head, 4 d_ff, 5 n_layers,
//   6 number type (0 float, 1 ap_fixed), 7 total width W, 8 integer bits I,
//   9 QK_PAR, 10 weight words (low 31 bits; see qk_weight_words), 11 QK_PAR_OUT.
QK_EXPORT int qk_dims(int *out, int n) {
    const int fields[] = {kAbiVersion,
                          QK_SEQ_LEN,
                          QK_D_MODEL,
                          QK_N_HEAD,
                          QK_D_FF,
                          QK_N_LAYERS,
                          qk::kNumberType,
                          qk::kWidth,
                          qk::kIntBits,
                          QK_PAR,
                          static_cast<int>(qk::kWeightWords & 0x7fffffff),
                          QK_PAR_OUT};
    const int count = static_cast<int>(sizeof(fields) / sizeof(fields[0]));
    for (int i = 0; i < n && i < count; ++i) out[i] = fields[i];
    return count;
}

QK_EXPORT long qk_weight_words(void) { return static_cast<long>(qk::kWeightWords); }

QK_EXPORT const char *qk_build_info(void) {
#if defined(QK_FIXED) && QK_FIXED
    return "quattro decoder C-sim, ap_fixed<" QK_STR(QK_W) "," QK_STR(QK_I) ">, par " QK_STR(QK_PAR) "x" QK_STR(
        QK_PAR_OUT);
#else
    return "quattro decoder C-sim, float, par " QK_STR(QK_PAR) "x" QK_STR(QK_PAR_OUT);
#endif
}

// Returns 0, or -1 when n is not the compiled weight count.
QK_EXPORT int qk_load_weights(const float *weights, long n) {
    if (n != static_cast<long>(qk::kWeightWords)) return -1;
    std::vector<qk::io_t> words(qk::kWeightWords);
    for (unsigned long i = 0; i < qk::kWeightWords; ++i) words[i] = qk::io_t(weights[i]);
    quattro_decoder(nullptr, nullptr, words.data(), qk::MODE_LOAD_WEIGHTS);
    return 0;
}

// tokens_in, tokens_out: [batch][seq_len][d_model] float32. Returns 0, or -1
// for a bad batch size.
QK_EXPORT int qk_decode(const float *tokens_in, float *tokens_out, int batch) {
    if (batch < 0) return -1;
    std::vector<qk::io_t> in(qk::kTokenWords), out(qk::kTokenWords);
    for (int b = 0; b < batch; ++b) {
        const float *src = tokens_in + static_cast<unsigned long>(b) * qk::kTokenWords;
        float *dst = tokens_out + static_cast<unsigned long>(b) * qk::kTokenWords;
        for (unsigned long i = 0; i < qk::kTokenWords; ++i) in[i] = qk::io_t(src[i]);
        quattro_decoder(in.data(), out.data(), nullptr, qk::MODE_DECODE);
        for (unsigned long i = 0; i < qk::kTokenWords; ++i) dst[i] = static_cast<float>(out[i]);
    }
    return 0;
}

}  // extern "C"
