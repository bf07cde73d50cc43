//! The one place numbers become source text.
//!
//! Rust's `{:?}` for `f64` prints the shortest decimal that parses back to the
//! same bits, so a constant in the spec reaches the generated code unchanged.
//! Infinities (open state bounds) are spelled as the `f64` constants; NaN is
//! refused, because a NaN in generated code is always a bug upstream.

use proc_macro2::{Literal, TokenStream};
use quote::quote;
use std::str::FromStr;

/// A number that cannot be written as source.
#[derive(Debug, thiserror::Error, PartialEq)]
#[error("cannot write NaN as a constant in generated code (while formatting {context})")]
pub struct NanConstant {
    /// What was being formatted.
    pub context: String,
}

/// Source text of `v`, round-tripping bit for bit.
pub fn float(v: f64, context: &str) -> Result<String, NanConstant> {
    if v.is_nan() {
        return Err(NanConstant { context: context.to_string() });
    }
    Ok(if v == f64::INFINITY {
        "f64::INFINITY".into()
    } else if v == f64::NEG_INFINITY {
        "f64::NEG_INFINITY".into()
    } else {
        let s = format!("{v:?}");
        debug_assert_eq!(s.parse::<f64>().map(f64::to_bits), Ok(v.to_bits()));
        s
    })
}

/// Tokens of a finite, non-negative constant (callers negate separately so
/// precedence stays explicit).
pub fn float_tokens(v: f64, context: &str) -> Result<TokenStream, NanConstant> {
    let text = float(v.abs(), context)?;
    if v.is_infinite() {
        return Ok(if v > 0.0 { quote!(f64::INFINITY) } else { quote!(f64::NEG_INFINITY) });
    }
    let lit = Literal::from_str(&text).map_err(|_| NanConstant { context: format!("{context}: `{text}`") })?;
    Ok(if v.is_sign_negative() && v != 0.0 { quote!(-#lit) } else { quote!(#lit) })
}

/// A Rust array literal of numbers, e.g. `[1.0, 2.5]`.
pub fn float_array(values: &[f64], context: &str) -> Result<String, NanConstant> {
    let items: Result<Vec<String>, _> = values.iter().map(|v| float(*v, context)).collect();
    Ok(format!("[{}]", items?.join(", ")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_bit_exactly() {
        for v in [0.1, 5.33, 1e-300, 6.02e23, -0.0, 1.0 / 3.0, f64::MIN_POSITIVE, 2.25, 18.0] {
            let s = float(v, "test").unwrap();
            assert_eq!(s.parse::<f64>().unwrap().to_bits(), v.to_bits(), "{s}");
            assert!(s.contains('.') || s.contains('e'), "{s} must read as a float literal");
        }
        assert_eq!(float(f64::INFINITY, "t").unwrap(), "f64::INFINITY");
        assert!(float(f64::NAN, "t").is_err());
        assert_eq!(float_tokens(-0.5, "t").unwrap().to_string(), "- 0.5");
    }
}
