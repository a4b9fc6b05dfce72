//! The integration tests: one binary, one module per subsystem.

mod env;
