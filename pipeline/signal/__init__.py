"""Pure numpy/scipy kernels: arrays in, arrays out, no I/O. Units are SI unless a name says otherwise."""
