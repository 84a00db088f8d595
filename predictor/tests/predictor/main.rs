//! The predictor's integration tests, one binary: one module per theme.

mod ar;
mod no_alloc;
mod rls;
