"""The fault matrix (tests/faults/): one suite, a file per part (camera, openDAQ, Teensy), every row a fault
with its exact expected outcome."""
