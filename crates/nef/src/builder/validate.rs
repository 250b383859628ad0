//! Checks and small conversions shared by the build's parts: errors naming the object,
//! slices, transform shapes, endpoint sizes.

use crate::error::BuildError;
use crate::network::*;
use std::ops::Range;

pub(crate) fn invalid(
    object: &str,
    field: &str,
    value: impl std::fmt::Display,
    allowed: &str,
) -> BuildError {
    BuildError::InvalidParameter {
        object: object.to_string(),
        field: field.to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

pub(crate) fn resolve_slice(
    object: &str,
    slice: &Option<Range<usize>>,
    size: usize,
) -> Result<Range<usize>, BuildError> {
    match slice {
        None => Ok(0..size),
        Some(r) if r.start <= r.end && r.end <= size => Ok(r.clone()),
        Some(r) => Err(BuildError::SliceOutOfRange {
            object: object.to_string(),
            start: r.start,
            end: r.end,
            size,
        }),
    }
}

/// Checks a function output: right length, finite.
pub(crate) fn check_output(y: &[f64], expected: usize) -> Result<(), String> {
    if y.len() != expected {
        return Err(format!("returned {} values, expected {expected}", y.len()));
    }
    if let Some((i, v)) = y.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(format!("returned non-finite value {v} at index {i}"));
    }
    Ok(())
}

/// [`check_output`], and in [`crate::Precision::F32`] every value within the f32 range (a
/// larger finite double would become ±inf in the f32 state, then NaN).
pub(crate) fn check_output_in(
    y: &[f64],
    expected: usize,
    precision: crate::precision::Precision,
) -> Result<(), String> {
    check_output(y, expected)?;
    if precision == crate::precision::Precision::F32 {
        if let Some((i, v)) = y
            .iter()
            .enumerate()
            .find(|(_, v)| v.abs() > f32::MAX as f64)
        {
            return Err(format!(
                "returned value {v:e} at index {i}, outside the f32 range (|x| <= {:e}) of \
                 precision 32",
                f32::MAX
            ));
        }
    }
    Ok(())
}

pub(crate) fn transform_shape(
    object: &str,
    t: &Transform,
    fsize: usize,
) -> Result<usize, BuildError> {
    match t {
        Transform::Identity => Ok(fsize),
        Transform::Scalar(s) => {
            if !s.is_finite() {
                return Err(invalid(object, "transform", s, "finite"));
            }
            Ok(fsize)
        }
        Transform::Dense { rows, cols, data } => {
            if data.len() != rows * cols {
                return Err(BuildError::DimensionMismatch {
                    object: object.to_string(),
                    what: "dense transform entries (rows x cols)".into(),
                    expected: rows * cols,
                    got: data.len(),
                });
            }
            if *cols != fsize {
                return Err(BuildError::DimensionMismatch {
                    object: object.to_string(),
                    what: "transform columns vs function output size".into(),
                    expected: fsize,
                    got: *cols,
                });
            }
            if let Some(v) = data.iter().find(|v| !v.is_finite()) {
                return Err(invalid(object, "transform entry", v, "finite"));
            }
            Ok(*rows)
        }
    }
}

/// Applies a transform to `x`, writing `out` (len = transform rows).
pub fn apply_transform(t: &Transform, x: &[f64], out: &mut [f64]) {
    match t {
        Transform::Identity => out.copy_from_slice(x),
        Transform::Scalar(s) => {
            for (o, v) in out.iter_mut().zip(x) {
                *o = s * v;
            }
        }
        Transform::Dense { cols, data, .. } => {
            for (o, row) in out.iter_mut().zip(data.chunks_exact((*cols).max(1))) {
                *o = row.iter().zip(x).map(|(a, b)| a * b).sum();
            }
            if *cols == 0 {
                out.fill(0.0);
            }
        }
    }
}

/// Size of a connection's post end: a node's input size, else as [`endpoint_size`].
pub(crate) fn post_endpoint_size(net: &Network, t: &Target) -> Result<usize, BuildError> {
    match t {
        Target::Node(n) => {
            net.nodes
                .get(n.0)
                .map(|x| x.size_in())
                .ok_or(BuildError::UnknownHandle {
                    kind: "node",
                    index: n.0,
                })
        }
        _ => endpoint_size(net, t),
    }
}

/// Size of an object's output (a node's output size, an ensemble's dimensions, its neurons).
pub(crate) fn endpoint_size(net: &Network, t: &Target) -> Result<usize, BuildError> {
    match t {
        Target::Ensemble(e) => {
            net.ensembles
                .get(e.0)
                .map(|x| x.dimensions)
                .ok_or(BuildError::UnknownHandle {
                    kind: "ensemble",
                    index: e.0,
                })
        }
        Target::Neurons(e) => {
            let x = net.ensembles.get(e.0).ok_or(BuildError::UnknownHandle {
                kind: "ensemble",
                index: e.0,
            })?;
            Ok(match x.neuron_type {
                NeuronModel::Direct => 0,
                NeuronModel::Neural(_) => x.n_neurons,
            })
        }
        Target::Node(n) => {
            net.nodes
                .get(n.0)
                .map(|x| x.size_out())
                .ok_or(BuildError::UnknownHandle {
                    kind: "node",
                    index: n.0,
                })
        }
    }
}
