"""Running gateware in simulation: Verilog export, cocotb testbenches and their runner, stream drivers."""
