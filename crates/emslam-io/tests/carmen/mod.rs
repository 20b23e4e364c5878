//! CARMEN reader and writer: the bad-input corpus, compressed input, round trips,
//! and a property test that no input makes the reader panic.

mod compressed;
mod corpus;
mod no_panic;
mod round_trip;
