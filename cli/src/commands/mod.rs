//! One module per subcommand: its flags, a call into the libraries, and what it prints.

pub mod bench;
pub mod bench_peer;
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

/// The most instances one process serves or watches.
pub const MAX_INSTANCES: usize = 64;

/// The instances an `--instances` flag lists, in its order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InstanceList(pub Vec<u32>);

/// An `--instances` list: instances and ranges separated by commas (`0-7`, `0,2,5`, `0-3,6`),
/// each once, at most [`MAX_INSTANCES`], in the order given.
pub fn instance_list(text: &str) -> Result<InstanceList, String> {
    let number = |s: &str| {
        s.trim()
            .parse::<u32>()
            .map_err(|_| format!("{s:?} is not an instance number (as `-I N` gives it)"))
    };
    let mut list = Vec::new();
    for part in text.split(',') {
        let (first, last) = match part.split_once('-') {
            Some((a, b)) => (number(a)?, number(b)?),
            None => (number(part)?, number(part)?),
        };
        if first > last {
            return Err(format!("{part:?}: a range runs upwards (`0-7`)"));
        }
        for n in first..=last {
            if list.contains(&n) {
                return Err(format!("instance {n} is listed twice"));
            }
            if list.len() == MAX_INSTANCES {
                return Err(format!(
                    "more than {MAX_INSTANCES} instances: run another process for the rest"
                ));
            }
            list.push(n);
        }
    }
    Ok(InstanceList(list))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instance_lists_take_ranges_and_refuse_what_is_not_one() {
        assert_eq!(instance_list("0-3,6").unwrap().0, vec![0, 1, 2, 3, 6]);
        assert_eq!(instance_list("5").unwrap().0, vec![5]);
        for (text, said) in [
            ("0-x", "not an instance number"),
            ("3-1", "runs upwards"),
            ("0-2,1", "listed twice"),
            ("0-100", "more than 64"),
            ("", "not an instance number"),
        ] {
            let err = instance_list(text).unwrap_err();
            assert!(err.contains(said), "{text:?}: {err}");
        }
    }
}
