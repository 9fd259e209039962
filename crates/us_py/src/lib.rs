//! `us_py`: the pyo3 module that exposes the simulator, the sonographer, the
//! robot model and the MCAP log reader to Python.
