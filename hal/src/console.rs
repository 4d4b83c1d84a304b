//! The byte-stream console the operator steps the state machine from: any
//! `embedded-io` [`Read`] + [`Write`] stream (a UART, stdin/stdout, a serial
//! port, a pipe in tests). Its errors expose `embedded_io::Error::kind()`,
//! `embedded_io::ErrorKind` being the kind enum, as for every trait here.
//!
//! [`ConsoleReady`] adds the non-blocking check a sans-IO runner needs before
//! reading ([`embedded_io::ReadReady`]).

pub use embedded_io::{Error, ErrorKind, ErrorType, Read, ReadReady, Write};

/// A console: bytes in, bytes out.
pub trait Console: Read + Write {}

impl<T: Read + Write + ?Sized> Console for T {}

/// A console that can say whether a read would block.
pub trait ConsoleReady: Console + ReadReady {}

impl<T: Console + ReadReady + ?Sized> ConsoleReady for T {}
