//! The predictor's integration tests, one binary: one module per theme, and the shared kit
//! `common`.

mod common;

mod ar;
mod multirate;
mod no_alloc;
mod rls;
