// Testbench: runs the kernel on inputs exported from PyTorch and reports the
// largest deviation from PyTorch's outputs.
//
//   qk_tb WEIGHTS.bin INPUTS.bin EXPECTED.bin [TOLERANCE]
//
// The files are those written by `quattro export-hls --vectors N`:
//   weights.bin  "QKWEIGHT" header + float32 words (see hls/README.md)
//   *.bin        "QKTENSOR" header (u32 rank, u32 dims[rank]) + float32 data
// Exit status 0 when max |error| <= TOLERANCE (default 1e-4), 1 otherwise,
// 2 on a file or shape problem. Vitis runs it as the csim/cosim testbench.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <vector>

#include "qk_decoder.h"

namespace {

bool read_exact(FILE *f, void *dst, size_t bytes) { return std::fread(dst, 1, bytes, f) == bytes; }

// Weight file header: magic[8], then u32 version, dtype, width, int_bits,
// seq_len, d_model, n_head, d_ff, n_layers, reserved; u64 words. 56 bytes.
bool read_weights(const char *path, std::vector<float> &out) {
    FILE *f = std::fopen(path, "rb");
    if (!f) return std::fprintf(stderr, "cannot open %s\n", path), false;
    char magic[8];
    uint32_t h[10];
    uint64_t words = 0;
    bool ok = read_exact(f, magic, 8) && std::memcmp(magic, "QKWEIGHT", 8) == 0 && read_exact(f, h, sizeof h) &&
              read_exact(f, &words, sizeof words);
    if (!ok || h[1] != 0) {
        std::fprintf(stderr, "%s: not a float32 QKWEIGHT file\n", path);
        std::fclose(f);
        return false;
    }
    const uint32_t want[5] = {QK_SEQ_LEN, QK_D_MODEL, QK_N_HEAD, QK_D_FF, QK_N_LAYERS};
    if (std::memcmp(h + 4, want, sizeof want) != 0 || words != qk::kWeightWords) {
        std::fprintf(stderr,
                     "%s: weights for seq_len %u d_model %u n_head %u d_ff %u n_layers %u (%llu words), kernel "
                     "compiled for %u %u %u %u %u (%lu words)\n",
                     path, h[4], h[5], h[6], h[7], h[8], (unsigned long long)words, want[0], want[1], want[2],
                     want[3], want[4], qk::kWeightWords);
        std::fclose(f);
        return false;
    }
    out.resize(words);
    ok = read_exact(f, out.data(), words * sizeof(float));
    std::fclose(f);
    return ok;
}

bool read_tensor(const char *path, std::vector<uint32_t> &dims, std::vector<float> &out) {
    FILE *f = std::fopen(path, "rb");
    if (!f) return std::fprintf(stderr, "cannot open %s\n", path), false;
    char magic[8];
    uint32_t rank = 0;
    bool ok = read_exact(f, magic, 8) && std::memcmp(magic, "QKTENSOR", 8) == 0 && read_exact(f, &rank, 4) &&
              rank > 0 && rank <= 8;
    size_t count = 1;
    if (ok) {
        dims.resize(rank);
        ok = read_exact(f, dims.data(), rank * 4);
        for (uint32_t d : dims) count *= d;
    }
    if (ok) {
        out.resize(count);
        ok = read_exact(f, out.data(), count * sizeof(float));
    }
    std::fclose(f);
    if (!ok) std::fprintf(stderr, "%s: not a QKTENSOR file\n", path);
    return ok;
}

}  // namespace

int main(int argc, char **argv) {
    if (argc < 4) {
        std::fprintf(stderr, "usage: %s WEIGHTS.bin INPUTS.bin EXPECTED.bin [TOLERANCE]\n", argv[0]);
        return 2;
    }
    const double tol = argc > 4 ? std::atof(argv[4]) : 1e-4;
    std::vector<float> weights, inputs, expected;
    std::vector<uint32_t> in_dims, ex_dims;
    if (!read_weights(argv[1], weights) || !read_tensor(argv[2], in_dims, inputs) ||
        !read_tensor(argv[3], ex_dims, expected))
        return 2;
    if (in_dims.size() != 3 || in_dims != ex_dims || in_dims[1] != QK_SEQ_LEN || in_dims[2] != QK_D_MODEL) {
        std::fprintf(stderr, "inputs/expected must both be [N][%d][%d]\n", QK_SEQ_LEN, QK_D_MODEL);
        return 2;
    }

    // Every port gets a real buffer in both modes: RTL co-simulation sizes its
    // AXI memory models from them.
    std::vector<qk::io_t> w(weights.begin(), weights.end());
    std::vector<qk::io_t> in(qk::kTokenWords), out(qk::kTokenWords);
    quattro_decoder(in.data(), out.data(), w.data(), qk::MODE_LOAD_WEIGHTS);
    double max_err = 0, sq = 0;
    size_t worst = 0;
    for (uint32_t n = 0; n < in_dims[0]; ++n) {
        const size_t base = n * qk::kTokenWords;
        for (size_t i = 0; i < qk::kTokenWords; ++i) in[i] = qk::io_t(inputs[base + i]);
        quattro_decoder(in.data(), out.data(), w.data(), qk::MODE_DECODE);
        for (size_t i = 0; i < qk::kTokenWords; ++i) {
            const double e = std::fabs(double(float(out[i])) - double(expected[base + i]));
            if (!(e <= max_err)) max_err = e, worst = base + i;  // NaN counts as worst
            sq += e * e;
        }
    }
    const double mse = sq / double(expected.size());
    std::printf("samples %u  max_abs_error %.3e (at word %zu)  mse %.3e  tolerance %.1e  %s\n", in_dims[0], max_err,
                worst, mse, tol, max_err <= tol ? "PASS" : "FAIL");
    return max_err <= tol ? 0 : 1;
}
