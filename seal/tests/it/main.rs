//! The seal's tests, one test binary: round trips and refusals, and
//! interoperability with the reference `age` binary.

mod common;

mod interop;
mod seal;
