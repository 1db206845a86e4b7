//! The integration tests of `fri-protocol`, as modules of one test binary (one link instead
//! of one a file): `cargo test -p fri-protocol --release --test it golden::` runs one. The
//! binary's global allocator is `assert_no_alloc`'s, which [`no_alloc`] reads; its count is
//! per thread.

#[global_allocator]
static ALLOCATOR: assert_no_alloc::AllocDisabler = assert_no_alloc::AllocDisabler;

mod errors;
mod geometry;
mod golden;
mod no_alloc;
mod roundtrip_props;
mod seq;
