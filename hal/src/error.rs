//! The error pattern every device trait of this crate shares, after
//! embedded-hal 1.0: a trait's driver picks its own error type, and that type
//! says which small, `#[non_exhaustive]` *kind* of failure it is, so generic
//! code (the firmware's runner, the core's fault handling) can react to kinds
//! without knowing the driver.
//!
//! `device_error_type!` writes the `Error` and
//! `ErrorType` traits of one device module, with the `&mut T` forwarding and
//! the "the kind is its own error" impl that lets simple implementations
//! (the simulator) use the kind enum directly as their error type.

/// Writes `pub trait Error`, `pub trait ErrorType` and their standard impls for
/// one device module whose kind enum is `$kind`.
macro_rules! device_error_type {
    ($kind:ident, $what:literal) => {
        #[doc = concat!("An error of ", $what, ": any driver error type, exposing its kind.")]
        pub trait Error: core::fmt::Debug {
            #[doc = concat!("The generic kind of this ", $what, " error.")]
            fn kind(&self) -> $kind;
        }

        impl Error for $kind {
            fn kind(&self) -> $kind {
                *self
            }
        }

        impl Error for core::convert::Infallible {
            fn kind(&self) -> $kind {
                match *self {}
            }
        }

        #[doc = concat!("The error type of a ", $what, " driver.")]
        pub trait ErrorType {
            /// The driver's error type.
            type Error: Error;
        }

        impl<T: ErrorType + ?Sized> ErrorType for &mut T {
            type Error = T::Error;
        }
    };
}
