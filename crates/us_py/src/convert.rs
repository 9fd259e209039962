//! Checks and conversions of arrays at the Python boundary.
//!
//! The shape logic is plain Rust (`check_shape`), so it is unit-tested
//! without an interpreter; the pyo3 wrappers only fetch the data.

use numpy::{PyArrayDyn, PyArrayMethods, PyUntypedArrayMethods};
use pyo3::prelude::*;

use crate::errors::value_error;

/// Checks that `got` matches `expected`, where `None` accepts any length;
/// the error names the argument and both shapes in numpy notation.
pub fn check_shape(name: &str, got: &[usize], expected: &[Option<usize>]) -> Result<(), String> {
    let ok = got.len() == expected.len()
        && got
            .iter()
            .zip(expected)
            .all(|(g, e)| e.is_none_or(|e| e == *g));
    if ok {
        Ok(())
    } else {
        Err(format!(
            "{name} must have shape {}, got shape {}",
            fmt_shape(
                expected
                    .iter()
                    .map(|e| e.map_or("n".to_string(), |v| v.to_string()))
            ),
            fmt_shape(got.iter().map(|g| g.to_string())),
        ))
    }
}

/// Formats a shape like numpy does: `(7,)`, `(n, 7)`.
fn fmt_shape(dims: impl Iterator<Item = String>) -> String {
    let dims: Vec<String> = dims.collect();
    if dims.len() == 1 {
        format!("({},)", dims[0])
    } else {
        format!("({})", dims.join(", "))
    }
}

/// Checks that every value is finite; the error names the argument and the
/// first bad index.
pub fn check_finite(name: &str, values: &[f64]) -> Result<(), String> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) => Err(format!(
            "{name} must be finite, got {} at flat index {i}",
            values[i]
        )),
    }
}

/// Converts any array-like (numpy array of any numeric dtype, list, tuple)
/// to a row-major `Vec<f64>` of the expected shape; returns it with its shape.
pub fn f64_array(
    obj: &Bound<'_, PyAny>,
    name: &str,
    expected: &[Option<usize>],
) -> PyResult<(Vec<f64>, Vec<usize>)> {
    let py = obj.py();
    let np = numpy::get_array_module(py)?;
    let arr = np
        .call_method1("ascontiguousarray", (obj, "float64"))
        .map_err(|e| value_error(format!("{name} must be a float array: {e}")))?;
    let arr = arr
        .cast_into::<PyArrayDyn<f64>>()
        .map_err(|e| value_error(format!("{name} must be a float array: {e}")))?;
    let shape = arr.shape().to_vec();
    check_shape(name, &shape, expected).map_err(value_error)?;
    let ro = arr.readonly();
    let data = ro
        .as_slice()
        .map_err(|e| value_error(format!("{name}: {e}")))?
        .to_vec();
    Ok((data, shape))
}

/// A fixed-size `[f64; N]` from an array-like of shape `(N,)`, checked finite.
pub fn f64_vector<const N: usize>(obj: &Bound<'_, PyAny>, name: &str) -> PyResult<[f64; N]> {
    let (data, _) = f64_array(obj, name, &[Some(N)])?;
    check_finite(name, &data).map_err(value_error)?;
    let mut out = [0.0; N];
    out.copy_from_slice(&data);
    Ok(out)
}

/// Checks that an integer is a valid seed, `0 <= s < 2^64`.
pub fn check_seed(name: &str, s: i128) -> Result<u64, String> {
    u64::try_from(s).map_err(|_| format!("{name} must be an integer in [0, 2^64), got {s}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shape_match_accepts_wildcards() {
        assert!(check_shape("a", &[5, 7], &[None, Some(7)]).is_ok());
        assert!(check_shape("a", &[7], &[Some(7)]).is_ok());
    }

    #[test]
    fn shape_mismatch_names_argument_and_both_shapes() {
        let e = check_shape("action", &[3], &[Some(7)]).unwrap_err();
        assert_eq!(e, "action must have shape (7,), got shape (3,)");
        let e = check_shape("actions", &[4, 6], &[None, Some(7)]).unwrap_err();
        assert_eq!(e, "actions must have shape (n, 7), got shape (4, 6)");
        let e = check_shape("q", &[2, 3], &[Some(6)]).unwrap_err();
        assert!(e.contains("(2, 3)"), "{e}");
    }

    #[test]
    fn seeds_must_fit_u64() {
        assert_eq!(check_seed("s", 7), Ok(7));
        assert_eq!(check_seed("s", u64::MAX as i128), Ok(u64::MAX));
        let e = check_seed("phantom_seed", -1).unwrap_err();
        assert_eq!(e, "phantom_seed must be an integer in [0, 2^64), got -1");
        assert!(check_seed("s", 1i128 << 64).is_err());
    }

    #[test]
    fn non_finite_is_reported_with_its_index() {
        assert!(check_finite("q", &[0.0, 1.0]).is_ok());
        let e = check_finite("q", &[0.0, f64::NAN]).unwrap_err();
        assert!(e.contains("index 1") && e.contains("NaN"), "{e}");
    }
}
