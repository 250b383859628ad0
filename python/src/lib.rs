//! `scpg._scpg`: the Rust half of the `scpg` Python package (see python/README.md).

use pyo3::prelude::*;

mod app;
mod sim;

#[pymodule]
fn _scpg(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    sim::register(m)?;
    app::register(m)?;
    Ok(())
}
