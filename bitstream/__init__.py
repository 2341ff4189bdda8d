"""Bitstreams: board targets, the Yosys / nextpnr-ecp5 / ecppack flow and its reports."""
