//! The wire's enumerations, written once: each variant with its code and name
//! ([`wire_enum`]). Statuses are small `Copy` enums on the hot path; on the wire they are
//! plain `u32` codes, decoded (never transmuted) by `from_code`.

/// A `Copy` enum carried on the wire as a `u32`: each variant with its code and name,
/// written once. Generates `ALL`, `code`, `from_code` (which refuses unknown codes: a value
/// from another process is decoded, never transmuted) and `name`.
macro_rules! wire_enum_impl {
    ($(#[$m:meta])* $vis:vis enum $name:ident {
        $($(#[$vm:meta])* $variant:ident = $code:literal => $text:literal,)+
    }) => {
        $(#[$m])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq)]
        $vis enum $name { $($(#[$vm])* $variant,)+ }

        impl $name {
            /// Every variant, in code order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)+];
            /// Wire code.
            pub const fn code(self) -> u32 {
                match self { $($name::$variant => $code,)+ }
            }
            /// From a wire code; `None` for a code this build does not know.
            pub fn from_code(c: u32) -> Option<Self> {
                match c { $($code => Some($name::$variant),)+ _ => None }
            }
            /// Name, as in `status --json` and the logs.
            pub const fn name(self) -> &'static str {
                match self { $($name::$variant => $text,)+ }
            }
        }
    };
}

/// [`wire_enum_impl`] under the name every layer imports.
pub(crate) use wire_enum_impl as wire_enum;
