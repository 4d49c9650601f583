//! The iceoryx2 services of one SITL instance, their sizes, and how both sides open them.
//!
//! Per instance N: `sitl/N/frames` (publish-subscribe of [`Frame`], SITL publishes),
//! `sitl/N/residuals` (publish-subscribe of [`Residual`], the service publishes),
//! `sitl/N/alarms` (publish-subscribe of [`AlarmEvent`], the service publishes), and the event
//! services `sitl/N/frames/ready` and `sitl/N/residuals/ready` that wake a waiting peer. Both
//! sides open every service with the same sizes from here, so whichever starts first creates it.
//! Overflow is safe: a slow subscriber loses its oldest samples, a publisher never blocks.

use std::fmt::Debug;

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeOpenError, PublishSubscribeOpenOrCreateError,
};

use crate::claim::{ClaimError, InstanceClaim};
use crate::departure::SetupLock;
use crate::error::TransportError;
use crate::rendezvous::Rendezvous;
use crate::{AlarmEvent, Frame, FrameStamp, Residual};

/// Subscribers a frame service admits: the observer service and a few recorders.
pub const FRAME_SUBSCRIBERS: usize = 8;
/// Subscribers a residual service admits: dashboards, recorders, the shim.
pub const RESIDUAL_SUBSCRIBERS: usize = 32;
/// Publishers a service admits: one live peer, and room for a restarted one while its dead
/// predecessor is being cleaned up.
pub const PUBLISHERS: usize = 4;
/// Alarm events a subscriber can hold before the oldest is overwritten.
pub const SUBSCRIBER_BUFFER: usize = 64;
/// Residuals a subscriber can hold before the oldest is overwritten: about 1.3 s at SITL's
/// 1200 Hz, so that a dashboard or a recorder that the machine starves for a second loses none.
/// (Shared memory is taken as it is used: a subscriber that keeps up touches a few samples.)
pub const RESIDUAL_BUFFER: usize = 1536;
/// Frames the service can hold before the oldest is overwritten: about 0.85 s at SITL's 1200 Hz,
/// so that a service the machine stalls (or SITL far faster than real time) catches up rather
/// than loses frames.
pub const FRAME_BUFFER: usize = 1024;
/// Samples a late subscriber receives at once (the latest).
pub const HISTORY: usize = 1;
/// Nodes (processes) that may use one service.
pub const NODES: usize = 64;

/// The service names of one SITL instance.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceNames {
    /// Frames from SITL.
    pub frames: String,
    /// Residuals from the service.
    pub residuals: String,
    /// Alarm raises and clears from the service.
    pub alarms: String,
    /// Wake-up after a frame is published.
    pub frames_ready: String,
    /// Wake-up after a residual is published.
    pub residuals_ready: String,
}

impl ServiceNames {
    /// The names for SITL instance `instance` (`-I N`).
    pub fn for_instance(instance: u32) -> Self {
        let base = format!("sitl/{instance}");
        ServiceNames {
            frames: format!("{base}/frames"),
            residuals: format!("{base}/residuals"),
            alarms: format!("{base}/alarms"),
            frames_ready: format!("{base}/frames/ready"),
            residuals_ready: format!("{base}/residuals/ready"),
        }
    }
}

/// A publish-subscribe service of every SITL instance: what it carries, its name, and how many
/// subscribers it admits. [`Transport::publisher`] and [`Transport::subscriber`] open any of them
/// with the same sizes.
pub trait Topic {
    /// The payload.
    type Payload: Debug + ZeroCopySend + 'static;
    /// The user header each sample carries.
    type Header: Debug + ZeroCopySend + 'static;
    /// Subscribers the service admits.
    const SUBSCRIBERS: usize;
    /// Samples each subscriber holds before the oldest is overwritten.
    const BUFFER: usize;
    /// The service's name for `instance` (one of [`ServiceNames`]).
    fn name(&self, instance: u32) -> String;
}

/// `sitl/N/frames`: [`Frame`]s from SITL, stamped with [`FrameStamp`].
#[derive(Debug, Clone, Copy)]
pub struct Frames;

/// `sitl/N/residuals`: the service's [`Residual`] of each frame.
#[derive(Debug, Clone, Copy)]
pub struct Residuals;

/// `sitl/N/alarms`: the service's [`AlarmEvent`]s.
#[derive(Debug, Clone, Copy)]
pub struct Alarms;

impl Topic for Frames {
    type Payload = Frame;
    type Header = FrameStamp;
    const SUBSCRIBERS: usize = FRAME_SUBSCRIBERS;
    const BUFFER: usize = FRAME_BUFFER;
    fn name(&self, instance: u32) -> String {
        ServiceNames::for_instance(instance).frames
    }
}

impl Topic for Residuals {
    type Payload = Residual;
    type Header = ();
    const SUBSCRIBERS: usize = RESIDUAL_SUBSCRIBERS;
    const BUFFER: usize = RESIDUAL_BUFFER;
    fn name(&self, instance: u32) -> String {
        ServiceNames::for_instance(instance).residuals
    }
}

impl Topic for Alarms {
    type Payload = AlarmEvent;
    type Header = ();
    const SUBSCRIBERS: usize = RESIDUAL_SUBSCRIBERS;
    const BUFFER: usize = SUBSCRIBER_BUFFER;
    fn name(&self, instance: u32) -> String {
        ServiceNames::for_instance(instance).alarms
    }
}

/// One process's access to the services: an iceoryx2 node, optionally under its own prefix.
#[derive(Debug)]
pub struct Transport {
    node: Node<ipc::Service>,
}

impl Transport {
    /// A node under the default iceoryx2 configuration, or under `prefix` (so that separate
    /// setups, such as parallel tests, never meet). Installs no signal handler: the host process
    /// (ArduPilot, the service) owns its signals.
    pub fn new(prefix: Option<&str>) -> Result<Self, TransportError> {
        Self::with_creation_timeout(prefix, Config::global_config().global.creation_timeout)
    }

    /// As [`new`](Self::new), waiting at most `timeout` for a service that another process is
    /// creating at the same moment.
    pub fn with_creation_timeout(
        prefix: Option<&str>,
        timeout: std::time::Duration,
    ) -> Result<Self, TransportError> {
        let config = setup_config(prefix, timeout)?;
        // a node appears while no last process of the setup is removing its files
        let _lock = SetupLock::take(&config);
        let node = NodeBuilder::new()
            .config(&config)
            .signal_handling_mode(SignalHandlingMode::Disabled)
            .create::<ipc::Service>()
            .map_err(|e| TransportError::Node(format!("{e:?}")))?;
        restrict_management_files(&config.global.prefix.to_string());
        Ok(Transport { node })
    }

    /// Claims `instance` for this process's observer service: refused while another process holds
    /// it (see [`crate::claim`]).
    pub fn claim_instance(&self, instance: u32) -> Result<InstanceClaim, ClaimError> {
        let global = &self.node.config().global;
        let _lock = SetupLock::take(self.node.config());
        InstanceClaim::take(
            &global.root_path().to_string(),
            &global.prefix.to_string(),
            instance,
        )
    }

    /// The [`Rendezvous`] of `instance` in this node's setup.
    pub fn rendezvous(&self, instance: u32) -> Result<Rendezvous, TransportError> {
        let _lock = SetupLock::take(self.node.config());
        Rendezvous::open(&self.node.config().global.prefix.to_string(), instance)
    }

    /// Removes what crashed processes left in shared memory; returns how many dead nodes were
    /// cleaned.
    pub fn clean_up_dead_peers(&self) -> u64 {
        self.node.try_cleanup_dead_nodes().cleanups
    }

    /// A publisher on `topic` of `instance`.
    pub fn publisher<T: Topic>(
        &self,
        topic: T,
        instance: u32,
    ) -> Result<Publisher<ipc::Service, T::Payload, T::Header>, TransportError> {
        let name = topic.name(instance);
        self.publish_subscribe(&topic, &name)?
            .publisher_builder()
            .create()
            .map_err(|e| port_error("publisher", &name, e))
    }

    /// A subscriber of `topic` of `instance`.
    pub fn subscriber<T: Topic>(
        &self,
        topic: T,
        instance: u32,
    ) -> Result<Subscriber<ipc::Service, T::Payload, T::Header>, TransportError> {
        let name = topic.name(instance);
        self.publish_subscribe(&topic, &name)?
            .subscriber_builder()
            .create()
            .map_err(|e| port_error("subscriber", &name, e))
    }

    /// How many publishers `topic` of `instance` has: for [`Residuals`], 0 when no observer
    /// service serves the instance (a dashboard's "service gone").
    pub fn publishers<T: Topic>(&self, topic: T, instance: u32) -> Result<usize, TransportError> {
        let name = topic.name(instance);
        let service = self.publish_subscribe(&topic, &name)?;
        Ok(service.dynamic_config().number_of_publishers())
    }

    /// A notifier on the event service `name` (one of [`ServiceNames`]' `*_ready`).
    pub fn notifier(&self, name: &str) -> Result<Notifier<ipc::Service>, TransportError> {
        let service = self.event(name)?;
        service
            .notifier_builder()
            .create()
            .map_err(|e| port_error("notifier", name, e))
    }

    /// A listener on the event service `name` (one of [`ServiceNames`]' `*_ready`).
    pub fn listener(&self, name: &str) -> Result<Listener<ipc::Service>, TransportError> {
        let service = self.event(name)?;
        service
            .listener_builder()
            .create()
            .map_err(|e| port_error("listener", name, e))
    }

    fn publish_subscribe<T: Topic>(
        &self,
        _topic: &T,
        name: &str,
    ) -> Result<
        iceoryx2::service::port_factory::publish_subscribe::PortFactory<
            ipc::Service,
            T::Payload,
            T::Header,
        >,
        TransportError,
    > {
        self.node
            .service_builder(&service_name(name)?)
            .publish_subscribe::<T::Payload>()
            .user_header::<T::Header>()
            .max_publishers(PUBLISHERS)
            .max_subscribers(T::SUBSCRIBERS)
            .max_nodes(NODES)
            .history_size(HISTORY)
            .subscriber_max_buffer_size(T::BUFFER)
            .enable_safe_overflow(true)
            .open_or_create()
            .map_err(|e| match e {
                PublishSubscribeOpenOrCreateError::PublishSubscribeOpenError(
                    PublishSubscribeOpenError::IncompatibleTypes,
                ) => TransportError::IncompatibleType {
                    service: name.to_owned(),
                    // SAFETY: returns the name the derive wrote (unsafe to implement, not to call)
                    expected: unsafe { <T::Payload as ZeroCopySend>::type_name() },
                },
                other => TransportError::Service {
                    service: name.to_owned(),
                    reason: format!("{other:?}"),
                },
            })
    }

    fn event(
        &self,
        name: &str,
    ) -> Result<iceoryx2::service::port_factory::event::PortFactory<ipc::Service>, TransportError>
    {
        self.node
            .service_builder(&service_name(name)?)
            .event()
            .max_nodes(NODES)
            .max_notifiers(RESIDUAL_SUBSCRIBERS)
            .max_listeners(RESIDUAL_SUBSCRIBERS)
            .open_or_create()
            .map_err(|e| TransportError::Service {
                service: name.to_owned(),
                reason: format!("{e:?}"),
            })
    }
}

/// The configuration of the setup under `prefix` (iceoryx2's default without one), waiting at
/// most `timeout` for a service another process is creating.
pub(crate) fn setup_config(
    prefix: Option<&str>,
    timeout: std::time::Duration,
) -> Result<Config, TransportError> {
    let mut config = Config::global_config().clone();
    config.global.creation_timeout = timeout;
    if let Some(prefix) = prefix {
        config.global.prefix =
            FileName::new(prefix.as_bytes()).map_err(|e| TransportError::Name {
                name: prefix.to_owned(),
                reason: format!("{e:?}"),
            })?;
    }
    Ok(config)
}

/// Closes the setup's global management files that this user owns to other users (mode 0600, as
/// iceoryx2 makes its other files). iceoryx2 0.10 creates them world-writable (`*.global_mgmt` in
/// /dev/shm, 16 bytes: the counter that node ids are drawn from), so any local user could
/// overwrite one and make every later node of the setup fail with `UnableToGenerateUniqueNodeId`. SITL and the service run as
/// one user (README, Who may talk to the service), so nobody else needs to write them.
fn restrict_management_files(prefix: &str) {
    use std::os::unix::fs::{MetadataExt, PermissionsExt};
    let Ok(entries) = std::fs::read_dir("/dev/shm") else {
        return;
    };
    let me = crate::sys::effective_uid();
    for entry in entries.flatten() {
        let name = entry.file_name();
        let name = name.to_string_lossy();
        if !(name.starts_with(prefix) && name.ends_with(".global_mgmt")) {
            continue;
        }
        if let Ok(meta) = entry.metadata() {
            let mode = meta.permissions().mode();
            if meta.uid() == me && mode & 0o077 != 0 {
                let tightened = std::fs::Permissions::from_mode(mode & !0o077);
                let _ = std::fs::set_permissions(entry.path(), tightened);
            }
        }
    }
}

/// The files a setup under `prefix` has in iceoryx2's directories (its shared memory, its nodes'
/// and services' entries, the instance claims), and the directories of its nodes' details (named
/// by node id, with the setup's files inside).
pub fn setup_files(prefix: &str) -> Vec<std::path::PathBuf> {
    let ours = |entry: &std::fs::DirEntry| entry.file_name().to_string_lossy().starts_with(prefix);
    let mut found = Vec::new();
    for dir in [
        "/dev/shm",
        "/tmp/iceoryx2",
        "/tmp/iceoryx2/nodes",
        "/tmp/iceoryx2/services",
    ] {
        let Ok(entries) = std::fs::read_dir(dir) else {
            continue;
        };
        found.extend(
            entries
                .flatten()
                .filter(|e| {
                    ours(e)
                        || (dir.ends_with("nodes")
                            && std::fs::read_dir(e.path())
                                .is_ok_and(|inside| inside.flatten().any(|f| ours(&f))))
                })
                .map(|e| e.path()),
        );
    }
    found
}

/// Removes the files a throwaway setup under `prefix` left in iceoryx2's directories (its global
/// management segments outlive the nodes by design). For tools and tests that create such setups;
/// call it only when no process uses the prefix any more.
pub fn remove_setup_files(prefix: &str) {
    for path in setup_files(prefix) {
        let _ = if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
    }
}

/// Removes the files a setup under `prefix` keeps once its nodes are gone: its global
/// management segments, its instances' rendezvous segments (in /dev/shm) and claims (in `root`),
/// named exactly so (a setup whose prefix merely starts with `prefix` keeps its own); how many.
pub(crate) fn remove_setup_files_named(prefix: &str, root: &str) -> usize {
    let instance_file = |rest: &str, suffix: &str| {
        rest.strip_prefix("sitl_")
            .and_then(|r| r.strip_suffix(suffix))
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
    };
    let management = |rest: &str| {
        rest.len() > 40
            && rest.as_bytes()[..40].iter().all(u8::is_ascii_hexdigit)
            && rest[40..].starts_with("_node.")
            && rest.ends_with(".global_mgmt")
    };
    let shm = |rest: &str| management(rest) || instance_file(rest, ".rendezvous1");
    remove_named("/dev/shm", prefix, shm)
        + remove_named(root, prefix, |rest| instance_file(rest, "_observer.claim"))
}

/// Removes the files of `dir` named `prefix` then a rest that `named` accepts; how many.
fn remove_named(dir: &str, prefix: &str, named: impl Fn(&str) -> bool) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    entries
        .flatten()
        .filter(|entry| {
            entry
                .file_name()
                .to_str()
                .and_then(|n| n.strip_prefix(prefix))
                .is_some_and(&named)
        })
        .filter(|entry| std::fs::remove_file(entry.path()).is_ok())
        .count()
}

fn service_name(name: &str) -> Result<ServiceName, TransportError> {
    ServiceName::new(name).map_err(|e| TransportError::Name {
        name: name.to_owned(),
        reason: format!("{e:?}"),
    })
}

fn port_error(port: &'static str, service: &str, e: impl Debug) -> TransportError {
    TransportError::Port {
        port,
        service: service.to_owned(),
        reason: format!("{e:?}"),
    }
}

/// The most instances one process serves or follows.
pub const MAX_INSTANCES: usize = 64;

/// The instances an `--instances` flag lists, in its order.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InstanceList(pub Vec<u32>);

/// `instances` as an `--instances` flag takes them: `0,1,2`.
pub fn instance_list(instances: &[u32]) -> String {
    instances
        .iter()
        .map(u32::to_string)
        .collect::<Vec<_>>()
        .join(",")
}

/// An `--instances` list: instances and ranges separated by commas (`0-7`, `0,2,5`, `0-3,6`),
/// each once, at most [`MAX_INSTANCES`], in the order given.
pub fn parse_instances(text: &str) -> Result<InstanceList, String> {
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn instance_lists_take_ranges_and_refuse_what_is_not_one() {
        assert_eq!(parse_instances("0-3,6").unwrap().0, vec![0, 1, 2, 3, 6]);
        assert_eq!(parse_instances("5").unwrap().0, vec![5]);
        for (text, said) in [
            ("0-x", "not an instance number"),
            ("3-1", "runs upwards"),
            ("0-2,1", "listed twice"),
            ("0-100", "more than 64"),
            ("", "not an instance number"),
        ] {
            let err = parse_instances(text).unwrap_err();
            assert!(err.contains(said), "{text:?}: {err}");
        }
    }

    #[test]
    fn names_are_per_instance() {
        let n = ServiceNames::for_instance(3);
        assert_eq!(n.frames, "sitl/3/frames");
        assert_eq!(n.residuals, "sitl/3/residuals");
        assert_eq!(n.alarms, "sitl/3/alarms");
        assert_ne!(ServiceNames::for_instance(0).frames, n.frames);
    }
}
