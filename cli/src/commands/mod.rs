//! One module per subcommand: its flags, a call into the libraries, and what it prints.

pub mod bench;
pub mod bench_peer;
pub mod bridge;
pub mod calibrate;
pub mod dashboard;
pub mod demo;
pub mod evaluate;
pub mod export;
pub mod gain;
pub mod identify;
pub mod place;
pub mod plot;
pub mod recover;
pub mod replay;
pub mod serve;
pub mod sim;
pub mod watch;

use std::sync::Arc;
use std::sync::atomic::AtomicBool;

use anyhow::{Context, Result};
use faer::c64;
use service::wait::WaitStrategy;

/// A complex number as the `[re, im]` pair the JSON interfaces use.
pub fn pair(z: c64) -> [f64; 2] {
    [z.re, z.im]
}

/// Options shared by the commands that use shared memory.
#[derive(Debug, Clone, clap::Args)]
pub struct Shm {
    /// iceoryx2 prefix of a separate setup (several demos side by side, tests); the shim joins it
    /// with `SITL_SHIM_PREFIX`.
    #[arg(long, value_name = "PREFIX")]
    pub iceoryx_prefix: Option<String>,
}

/// Options of the commands that can show a remote host's residuals (`watch`, `dashboard`).
#[derive(Debug, Clone, clap::Args)]
pub struct Remote {
    /// Show the residuals of another machine, whose `sitl-observer bridge --zenoh-listen
    /// ENDPOINT` listens at ENDPOINT (`tcp/HOST:7447`), rather than this machine's service.
    #[arg(long, value_name = "ENDPOINT", conflicts_with = "iceoryx_prefix")]
    pub remote: Option<String>,
    /// With --remote: the host whose instances to show (its bridge's --host; default: the first
    /// heard of each instance).
    #[arg(long, value_name = "NAME", requires = "remote")]
    pub remote_host: Option<String>,
}

impl Remote {
    /// The iceoryx2 setup to read `instances` from: this machine's (`shm`'s), or with --remote a
    /// mirror of the remote host's, on a setup of its own, while the mirror returned runs.
    pub fn setup(
        &self,
        shm: &Shm,
        instances: &[u32],
    ) -> Result<(Option<String>, Option<bridge::Mirror>)> {
        match &self.remote {
            None => Ok((shm.iceoryx_prefix.clone(), None)),
            Some(endpoint) => {
                let mirror =
                    bridge::Mirror::start(endpoint, self.remote_host.as_deref(), instances)?;
                Ok((Some(mirror.prefix.clone()), Some(mirror)))
            }
        }
    }
}

/// The simulated vehicle of a `--vehicle FILE` flag: the lab drone without one.
pub fn vehicle(file: Option<&std::path::Path>) -> Result<Option<simulator::airframe::Airframe>> {
    file.map(|path| {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the vehicle file {}", path.display()))?;
        simulator::airframe::Airframe::from_toml_str(&text)
            .with_context(|| format!("invalid vehicle file {}", path.display()))
    })
    .transpose()
}

/// The `--wait` flag's parser: one of the wait strategies, by name.
pub fn wait_strategy() -> impl clap::builder::TypedValueParser<Value = WaitStrategy> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(WaitStrategy::ALL.map(WaitStrategy::name)).map(
        |name| {
            name.parse::<WaitStrategy>()
                .expect("one of the possible values")
        },
    )
}

/// A flag that turns true on SIGINT or SIGTERM.
pub fn stop_flag() -> Result<Arc<AtomicBool>> {
    let stop = Arc::new(AtomicBool::new(false));
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(signal, Arc::clone(&stop))
            .context("cannot install the SIGINT and SIGTERM handlers")?;
    }
    Ok(stop)
}
