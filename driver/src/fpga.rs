//! FPGA manager loading.
