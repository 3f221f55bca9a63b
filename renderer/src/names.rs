//! Command-line names of small enums: one table per enum gives `name()`, `Display` and
//! `FromStr` (with an error that lists the accepted names).

/// Implements `ALL`, `name()`, `Display` and `FromStr` for a fieldless enum from a table
/// of `Variant => "name"` pairs; `$what` names the enum in errors.
macro_rules! named_enum {
    ($t:ty, $what:literal, { $($v:ident => $n:literal),+ $(,)? }) => {
        impl $t {
            /// Every value, in the order the command line lists them.
            pub const ALL: &'static [$t] = &[$(<$t>::$v),+];

            /// The name used on the command line.
            pub fn name(self) -> &'static str {
                match self {
                    $(<$t>::$v => $n),+
                }
            }
        }

        impl std::fmt::Display for $t {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }

        impl std::str::FromStr for $t {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                Self::ALL.iter().copied().find(|v| v.name() == s).ok_or_else(|| {
                    let names: Vec<&str> = Self::ALL.iter().map(|v| v.name()).collect();
                    format!(concat!("unknown ", $what, " `{}` (expected {})"), s, names.join(", "))
                })
            }
        }
    };
}

pub(crate) use named_enum;
