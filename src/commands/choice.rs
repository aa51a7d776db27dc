//! Command-line value parsers for the core's named enums ([`Named`]): the possible values are
//! listed in `--help` and the names are the config file's, so the core needs no CLI crate.

use clap::builder::{PossibleValuesParser, TypedValueParser};

use crate::Named;

/// A `value_parser` that accepts exactly the names of `T`'s variants.
pub fn choice<T: Named + Clone + Send + Sync>() -> impl TypedValueParser<Value = T> {
    PossibleValuesParser::new(T::ALL.iter().map(|v| v.name()))
        .map(|name| T::from_name(&name).expect("clap only passes listed names"))
}
