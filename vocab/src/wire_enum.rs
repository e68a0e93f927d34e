//! The one shape of the named choices: a `#[repr(u32)]` enum with its wire values, its names
//! (the first one canonical, the others aliases), and the conversions every one of them needs.

/// Declares a named choice carried as a `u32` header field. The request's choices are optional: 0 on the
/// wire is "the service's default" (`None` in the protocol's `RegisterOptions`), so none of their
/// variants uses it.
macro_rules! wire_enum {
    (
        $(#[$meta:meta])*
        pub enum $name:ident {
            $( $(#[$vmeta:meta])* $variant:ident = $value:literal => [$canonical:literal $(, $alias:literal)*], )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        #[repr(u32)]
        pub enum $name {
            $( $(#[$vmeta])* $variant = $value, )+
        }

        impl $name {
            /// Every variant, in wire order.
            pub const ALL: &'static [Self] = &[$(Self::$variant),+];

            /// Decodes the header field; `None` for an unknown value.
            pub fn from_wire(value: u32) -> Option<Self> {
                match value {
                    $( $value => Some(Self::$variant), )+
                    _ => None,
                }
            }

            /// Parses the canonical name or an alias.
            pub fn from_name(name: &str) -> Option<Self> {
                match name {
                    $( $canonical $(| $alias)* => Some(Self::$variant), )+
                    _ => None,
                }
            }

            /// The canonical name.
            pub fn name(self) -> &'static str {
                match self {
                    $( Self::$variant => $canonical, )+
                }
            }

            /// The canonical names, comma-separated (for error messages and `--help`).
            pub fn names() -> String {
                Self::ALL.iter().map(|v| v.name()).collect::<Vec<_>>().join(", ")
            }
        }

        impl From<$name> for u32 {
            fn from(v: $name) -> u32 {
                v as u32
            }
        }

        impl std::fmt::Display for $name {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl std::str::FromStr for $name {
            type Err = crate::UnknownName;
            fn from_str(s: &str) -> Result<Self, Self::Err> {
                Self::from_name(s).ok_or_else(|| crate::UnknownName {
                    what: stringify!($name),
                    name: s.to_owned(),
                    known: Self::names(),
                })
            }
        }
    };
}

pub(crate) use wire_enum;

/// A name that is not one of a choice's names.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown {what} {name:?} (one of: {known})")]
pub struct UnknownName {
    /// The type: `Preset`, `MatchSource`, ...
    pub what: &'static str,
    /// What was given.
    pub name: String,
    /// The canonical names.
    pub known: String,
}

#[cfg(test)]
mod tests {
    use crate::{Estimator, MatchSource, PoseSource, Preset};

    /// Every choice's wire value and names decode to it, its name parses back, and an unknown name is
    /// refused with the known ones; the request's choices leave 0 to "the service's default".
    #[test]
    fn every_choice_round_trips_through_its_wire_value_and_names() {
        fn laws<T: Copy + PartialEq + std::fmt::Debug + std::fmt::Display + std::str::FromStr>(
            all: &[T],
            wire: fn(T) -> u32,
            from_wire: fn(u32) -> Option<T>,
            optional: bool,
        ) where
            T::Err: std::fmt::Display,
        {
            for &v in all {
                assert_eq!(from_wire(wire(v)), Some(v));
                assert_eq!(v.to_string().parse::<T>().ok(), Some(v));
                assert!(!optional || wire(v) != 0, "{v:?} uses the wire's 'default' value");
            }
            let e = "nonsense".parse::<T>().err().map(|e| e.to_string()).unwrap_or_default();
            assert!(all.iter().all(|v| e.contains(&v.to_string())), "{e}");
            assert_eq!(from_wire(99), None);
        }
        laws(Preset::ALL, |v| v as u32, Preset::from_wire, true);
        laws(MatchSource::ALL, |v| v as u32, MatchSource::from_wire, true);
        laws(Estimator::ALL, |v| v as u32, Estimator::from_wire, true);
        laws(PoseSource::ALL, |v| v as u32, PoseSource::from_wire, false);
        assert_eq!(Preset::from_name("3dmatch"), Some(Preset::IndoorThreeDMatch));
    }
}
