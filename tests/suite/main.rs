//! The integration suite, one test binary (the library is linked once, not fifteen
//! times): the binaries as users run them, the estimator, the eval's golden figures,
//! the independent checks against cantools, python-can, asammdf and opendbc, the car
//! profiles, fuzz corpora, the systemd unit and the house's own shape. The SocketCAN
//! scenarios in the qemu VM are a binary of their own (tests/vm/), so a TCG guest's
//! timing is never measured beside this suite's load.

#[macro_use]
mod util;

mod cantools;
mod cars;
mod cli;
mod codec_props;
mod daemon_loop;
mod e2e_opendbc;
mod estimator;
mod eval_golden;
mod friction;
mod fuzz_corpora;
mod layout;
mod log_formats;
mod maneuvers;
mod mu_hat_input;
mod packaging;
mod physics;
mod published_sigma;
mod recorded;
mod systemd;
