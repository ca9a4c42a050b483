# Vitis HLS flow for the Quattro decoder kernel: csim, csynth, cosim, export IP.
#
# NOT RUN IN THIS REPOSITORY'S CI OR DEVELOPMENT MACHINES: Vitis HLS is not
# installed there. This script is written against the documented Vitis HLS
# 2022.x-2024.x Tcl commands and has never been executed by the authors; treat
# the first run as a bring-up. See hls/README.md.
#
# Usage (from hls/):
#   vitis_hls -f scripts/vitis_hls.tcl -tclargs CONFIG_DIR VECTORS_DIR [fixed W I] [PART] [CLOCK_NS] [STEPS]
#     CONFIG_DIR   folder with quattro_config.h (quattro export-hls --out)
#     VECTORS_DIR  folder with weights.bin, test_inputs.bin, test_expected.bin (--vectors N)
#     fixed W I    ap_fixed<W,I> build (default: float; W I default 12 5, the narrowest width that
#                  keeps iLQR-TF's quality in `quattro bench fpga`). Its testbench tolerance is read
#                  from VECTORS_DIR/tolerance_fixedW_I.txt (export with --fixed W,I --vectors N).
#     PART         default xcku15p-ffve1517-2-e (the Kintex UltraScale+ of the resource estimate)
#     CLOCK_NS     default 12.5 (80 MHz, the paper's cart-pole clock); 5 for 200 MHz
#     STEPS        any of csim,csynth,cosim,export (default all four)
#   Environment: QK_PAR, QK_PAR_OUT (default 32 and 16: the latency-oriented build of the cycle
#   and resource ESTIMATE, python hls/cycle_model.py), QK_LN_PAR (default 8).

set here [file normalize [file dirname [info script]]/..]
set argv_ $argv
proc arg {i default} { global argv_; if {[llength $argv_] > $i} { return [lindex $argv_ $i] } { return $default } }

set config_dir  [file normalize [arg 0 "$here/configs/cartpole_paper"]]
set vectors_dir [file normalize [arg 1 $config_dir]]
set numtype float
proc env_or {name default} { if {[info exists ::env($name)]} { return $::env($name) } { return $default } }
set flags "-std=c++14 -I$here/include -I$config_dir"
append flags " -DQK_PAR=[env_or QK_PAR 32] -DQK_PAR_OUT=[env_or QK_PAR_OUT 16] -DQK_LN_PAR=[env_or QK_LN_PAR 8]"
set rest 2
if {[arg 2 ""] eq "fixed"} {
    set numtype fixed
    set fixed_w [arg 3 12]
    set fixed_i [arg 4 5]
    append flags " -DQK_FIXED=1 -DQK_W=$fixed_w -DQK_I=$fixed_i"
    set rest 5
}
set part     [arg $rest "xcku15p-ffve1517-2-e"]
set clock_ns [arg [expr {$rest + 1}] 12.5]
set steps    [split [arg [expr {$rest + 2}] "csim,csynth,cosim,export"] ","]

open_project -reset quattro_decoder_prj
set_top quattro_decoder
add_files $here/src/qk_decoder.cpp -cflags $flags
add_files -tb $here/tb/qk_tb.cpp -cflags $flags
open_solution -reset "sol_$numtype" -flow_target vivado
set_part $part
create_clock -period $clock_ns -name default

set tb_args "$vectors_dir/weights.bin $vectors_dir/test_inputs.bin $vectors_dir/test_expected.bin"
# The float kernel must match PyTorch to 1e-4; fixed point to the error its bit-exact emulation
# has on these vectors (+25 %), written by `quattro export-hls --fixed W,I --vectors N`.
if {$numtype eq "float"} {
    append tb_args " 1e-4"
} else {
    set tol_file "$vectors_dir/tolerance_fixed${fixed_w}_${fixed_i}.txt"
    if {![file exists $tol_file]} {
        puts "ERROR: $tol_file missing: quattro export-hls --fixed $fixed_w,$fixed_i --vectors N --out $vectors_dir"
        exit 2
    }
    set fh [open $tol_file]
    append tb_args " [string trim [read $fh]]"
    close $fh
}

if {"csim" in $steps}   { csim_design -argv $tb_args }
if {"csynth" in $steps} { csynth_design }
if {"cosim" in $steps}  { cosim_design -argv $tb_args -trace_level none }
# The IP's driver header (impl/ip/drivers/.../x*_hw.h) holds the register
# offsets the pynq transport assumes (quattro_ros/inference/fpga/transports.py: DEFAULT_REGISTERS).
if {"export" in $steps} { export_design -format ip_catalog -rtl verilog }
exit
