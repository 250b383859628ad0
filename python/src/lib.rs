use pyo3::prelude::*;

mod app;
#[pymodule]
fn _scpg(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    app::register(m)?;
    Ok(())
}
