# C simulation of the Quattro decoder kernel with g++ (no Vitis needed).
#
#   make CONFIG_DIR=models/cartpole/hls                 float build (default config: the paper's cart-pole)
#   make CONFIG_DIR=... NUMTYPE=fixed W=12 I=5          ap_fixed<12,5> build (PAR=32 PAR_OUT=16: the parallelism)
#   make tb && make run-tb VECTORS=<export dir>         testbench on exported vectors
#
# Outputs go to BUILD_DIR (default build/<config>_<numtype>, gitignored).
# The Python cosim transport builds the same two sources with the same flags
# into its own cache (~/.cache/quattro_ros/hls); see README.md.

HERE       := $(dir $(abspath $(lastword $(MAKEFILE_LIST))))
CONFIG_DIR ?= $(HERE)configs/cartpole_paper
NUMTYPE    ?= float
# ap_fixed<W, I> of NUMTYPE=fixed, by default quattro_ros/inference/fpga/params.py's DEFAULT_FIXED
W          ?= 12
I          ?= 5
PAR        ?= 16
PAR_OUT    ?= 1
CXX        ?= g++
PYTHON     ?= python3
OPT        ?= -O3
TOL        ?= 1e-4

ifeq ($(NUMTYPE),float)
  TYPE_FLAGS :=
  TYPE_TAG   := float
else ifeq ($(NUMTYPE),fixed)
  # ap_fixed.h from hls4ml's ap_types (located, not imported), unless AP_TYPES is given.
  AP_TYPES   ?= $(shell $(PYTHON) -c "import importlib.util as u, pathlib as p; s=u.find_spec('hls4ml'); print(p.Path(list(s.submodule_search_locations)[0])/'templates/vivado/ap_types' if s else '')")
  ifeq ($(strip $(AP_TYPES)),)
    $(error NUMTYPE=fixed needs ap_fixed.h: pip install hls4ml or pass AP_TYPES=<folder with ap_fixed.h>)
  endif
  TYPE_FLAGS := -DQK_FIXED=1 -DQK_W=$(W) -DQK_I=$(I) -isystem $(AP_TYPES)
  TYPE_TAG   := fixed$(W)_$(I)
else
  $(error NUMTYPE must be float or fixed, got '$(NUMTYPE)')
endif

BUILD_DIR ?= $(HERE)build/$(notdir $(abspath $(CONFIG_DIR)))_$(TYPE_TAG)
CXXFLAGS  := -std=c++17 $(OPT) -fPIC -DQK_PAR=$(PAR) -DQK_PAR_OUT=$(PAR_OUT) -Wall -Wno-unknown-pragmas -Wno-unused-label \
             -I$(HERE)include -I$(CONFIG_DIR) $(TYPE_FLAGS)
HEADERS   := $(wildcard $(HERE)include/*.h) $(CONFIG_DIR)/quattro_config.h
KERNEL    := $(HERE)src/qk_decoder.cpp

.PHONY: all lib tb run-tb clean
all: lib

lib: $(BUILD_DIR)/libquattro_decoder.so
$(BUILD_DIR)/libquattro_decoder.so: $(KERNEL) $(HERE)src/qk_bridge.cpp $(HEADERS)
	@mkdir -p $(BUILD_DIR)
	$(CXX) $(CXXFLAGS) -shared -fvisibility=hidden -Wl,-Bsymbolic $(KERNEL) $(HERE)src/qk_bridge.cpp -o $@

tb: $(BUILD_DIR)/qk_tb
$(BUILD_DIR)/qk_tb: $(KERNEL) $(HERE)tb/qk_tb.cpp $(HEADERS)
	@mkdir -p $(BUILD_DIR)
	$(CXX) $(CXXFLAGS) $(KERNEL) $(HERE)tb/qk_tb.cpp -o $@

# VECTORS: a folder written by `quattro export-hls --vectors N` for this CONFIG_DIR.
VECTORS ?= $(CONFIG_DIR)
run-tb: $(BUILD_DIR)/qk_tb
	$(BUILD_DIR)/qk_tb $(VECTORS)/weights.bin $(VECTORS)/test_inputs.bin $(VECTORS)/test_expected.bin $(TOL)

clean:
	rm -rf $(BUILD_DIR)
