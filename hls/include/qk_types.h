// Number types of the Quattro decoder kernel.
//
// One macro picks the arithmetic of the whole kernel:
//   QK_FIXED undefined or 0 -> IEEE float everywhere (bit-for-bit comparable
//                              with PyTorch up to summation order).
//   QK_FIXED=1              -> activations and weights in ap_fixed<QK_W, QK_I>
//                              (round to nearest even, saturate on overflow),
//                              dot products accumulated in a wider ap_fixed
//                              that holds every product exactly.
//
// The non-linear parts -- exp and the division of the softmax, the mean,
// variance, sqrt and reciprocal of layer norm -- are computed in `nl_t`,
// which is float in both builds. Fixed-point exp/rsqrt would need lookup
// tables whose range depends on the trained weights; float keeps the
// semantics identical to PyTorch's and costs a handful of floating-point
// cores (one exp, one divider, one sqrt) that are shared across the loop.
// Vitis maps them to its floating-point IP; the cycle model (cycle_model.py)
// charges their latency once per row.
#ifndef QK_TYPES_H
#define QK_TYPES_H

#include <cmath>

#if defined(__SYNTHESIS__)
#include <hls_math.h>
#define QK_EXP(x) hls::exp(x)
#define QK_SQRT(x) hls::sqrt(x)
#else
#define QK_EXP(x) std::exp(x)
#define QK_SQRT(x) std::sqrt(x)
#endif

#if defined(QK_FIXED) && QK_FIXED
#include <ap_fixed.h>
// No default width here: every build passes QK_W and QK_I (Makefile, scripts/vitis_hls.tcl, the
// cosim transport), and their default is quattro_ros/inference/fpga/params.py's DEFAULT_FIXED.
#if !defined(QK_W) || !defined(QK_I)
#error "QK_FIXED=1 needs -DQK_W=<width> -DQK_I=<integer bits>"
#endif
namespace qk {
typedef ap_fixed<QK_W, QK_I, AP_RND_CONV, AP_SAT> data_t;
typedef data_t weight_t;
// Products of two data_t are exact in 2W bits; 8 more integer bits leave
// room for 256 products of maximal size before the sum could overflow.
typedef ap_fixed<2 * QK_W + 8, 2 * QK_I + 8> accum_t;
typedef float nl_t;
static const int kNumberType = 1;
static const int kWidth = QK_W;
static const int kIntBits = QK_I;
}  // namespace qk
#else
namespace qk {
typedef float data_t;
typedef float weight_t;
typedef float accum_t;
typedef float nl_t;
static const int kNumberType = 0;
static const int kWidth = 32;
static const int kIntBits = 0;
}  // namespace qk
#endif

// What travels over the AXI ports: the kernel's own number type, so a board
// reads exactly the words `quattro export-hls` packs.
namespace qk {
typedef data_t io_t;
}

// Parallelism of every linear layer: QK_PAR input columns (the unroll factor
// of each dot product) times QK_PAR_OUT outputs (dot products side by side)
// per cycle, i.e. QK_PAR * QK_PAR_OUT MACs per cycle. QK_PAR must divide
// d_model and d_ff, QK_PAR_OUT must divide d_model and d_ff too (3 d_model
// follows).
#ifndef QK_PAR
#define QK_PAR 16
#endif
#ifndef QK_PAR_OUT
#define QK_PAR_OUT 1
#endif
// Elements of a token that layer norm handles per cycle (its II is
// d_model / QK_LN_PAR). Its float lanes cost ~19 DSP each, so it has its own
// knob; must divide d_model and be at most max(QK_PAR, QK_PAR_OUT).
#ifndef QK_LN_PAR
#define QK_LN_PAR 8
#endif

#endif  // QK_TYPES_H
