//! Enums that users choose by name (config files, command lines).
//!
//! The core names its choices once, here; the CLI builds its value parsers from
//! [`Named::ALL`] and [`Named::name`], so the core needs no CLI crate.

/// An enum whose variants have user-facing names (the same names serde uses).
pub trait Named: Sized + Copy + PartialEq + 'static {
    /// Every variant, in the order they are listed to users.
    const ALL: &'static [Self];

    /// The variant's user-facing name.
    fn name(self) -> &'static str;

    /// The variant called `name`, if any.
    fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|v| v.name() == name)
    }
}

/// Implements [`Named`] for a fieldless enum from `Variant => "name"` pairs.
macro_rules! named {
    ($ty:ty { $($variant:ident => $name:literal),+ $(,)? }) => {
        impl $crate::named::Named for $ty {
            const ALL: &'static [Self] = &[$(<$ty>::$variant),+];
            fn name(self) -> &'static str {
                match self {
                    $(<$ty>::$variant => $name),+
                }
            }
        }
    };
}
pub(crate) use named;

#[cfg(test)]
mod tests {
    use super::Named;
    use crate::quarter_car::Hold;
    use crate::strain_life::LifeModel;

    /// The names are serde's names, so a config file and a flag take the same word.
    #[test]
    fn names_round_trip_and_match_serde() {
        use serde::de::{value::Error, value::StrDeserializer, Deserialize};
        fn serde_name(name: &str) -> StrDeserializer<'_, Error> {
            StrDeserializer::new(name)
        }
        for &h in Hold::ALL {
            assert_eq!(Hold::from_name(h.name()), Some(h));
            assert_eq!(Hold::deserialize(serde_name(h.name())), Ok(h));
        }
        for &m in LifeModel::ALL {
            assert_eq!(LifeModel::deserialize(serde_name(m.name())), Ok(m));
        }
        assert_eq!(Hold::from_name("nope"), None);
    }
}
