//! The integration tests of `lwrd`, as modules of one test binary (one link instead of one
//! a file; `cargo test --workspace --release` builds it once). Each module is what was one
//! test file and keeps its name: `cargo test --release --test it daemon_safety::` runs one.
//! The shared helpers are in [`common`]; the one global allocator of the binary, which the
//! zero-allocation tests read, is [`common::alloc`]. The tests that change the whole process
//! (its environment, signal dispositions, a thread's capabilities) are in `tests/process`.

mod common;

#[global_allocator]
static ALLOCATOR: common::alloc::Counting = common::alloc::Counting;

mod app_config;
mod bench_loop;
mod cli_control;
mod cli_model;
mod control_config;
mod control_flexible;
mod control_gains;
mod control_law;
mod control_no_alloc;
mod control_regression;
mod control_singularity;
mod daemon_config;
mod daemon_hostile;
mod daemon_link;
mod daemon_loop_no_alloc;
mod daemon_no_alloc;
mod daemon_peer;
mod daemon_realtime;
mod daemon_run;
mod daemon_safety;
mod daemon_session;
mod demo_tempdir;
mod deploy_check;
mod deploy_krl;
mod deploy_units;
mod ipc_ctl;
mod ipc_fuzz;
mod ipc_limits;
mod ipc_liveness;
mod ipc_protocol;
mod ipc_record;
mod ipc_socket;
mod ipc_teach;
mod ipc_vanish;
mod lab_day;
mod layout;
mod live_layout;
mod live_view;
mod model_dynamics;
mod model_no_alloc;
mod model_reference;
mod model_urdf;
mod paper_claims;
mod paper_montecarlo;
mod paper_robustness;
mod python_client;
mod record_losses;
mod record_mcap;
mod record_plot;
mod rt_channels;
mod rt_no_alloc;
mod rt_socket;
mod rt_stats;
mod rt_thread;
mod sim_elastic;
mod sim_flexible_udp;
mod sim_krc;
mod sim_no_alloc;
mod sim_peer;
mod sim_plant;
mod trajectory_errors;
mod trajectory_exp1;
mod trajectory_joints;
mod trajectory_no_alloc;
mod trajectory_props;
mod trajectory_quintic;
