//! Building the DDS participant and ros2-client context Crossway's nodes use.
//!
//! Discovery stays on this host by default: the participant is built with
//! RustDDS's `with_only_networks` on 127.0.0.1 (never `Context::new()`).
//! `--discovery subnet` or `ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET` opens it to
//! the local networks for a real deployment; `ROS_DOMAIN_ID` is honoured.
//! Signals are blocked while RustDDS starts its threads (see
//! [`crate::ros::signals`]) and the threads are watched afterwards
//! ([`crate::ros::health`]).

use std::{net::Ipv4Addr, str::FromStr};

use ros2_client::{Context, Node, NodeName, NodeOptions};
use rustdds::DomainParticipantBuilder;

use super::health::{DdsThreadWatch, HealthError};
use super::signals::{with_signals_blocked, SignalError};

/// Largest ROS 2 domain id (RTPS port arithmetic limit used by ROS 2).
pub const MAX_DOMAIN_ID: u16 = 232;

/// How far DDS discovery reaches.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum DiscoveryRange {
    /// Only this host (127.0.0.1): the default.
    #[default]
    Localhost,
    /// Every local network interface (real deployment).
    Subnet,
}

impl FromStr for DiscoveryRange {
    type Err = DdsError;

    /// Parses `localhost` / `subnet` (any case), as in `--discovery` and
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE`.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.trim().to_ascii_uppercase().as_str() {
            "LOCALHOST" => Ok(DiscoveryRange::Localhost),
            "SUBNET" => Ok(DiscoveryRange::Subnet),
            _ => Err(DdsError::BadDiscoveryRange(s.to_string())),
        }
    }
}

/// Errors creating the DDS context or node.
#[derive(Debug, thiserror::Error)]
pub enum DdsError {
    /// `ROS_DOMAIN_ID` is not an integer in 0..=232.
    #[error("ROS_DOMAIN_ID={0:?} is not a domain id in 0..={MAX_DOMAIN_ID}")]
    BadDomainId(String),
    /// Unknown discovery range.
    #[error("discovery range {0:?} not supported (use localhost or subnet)")]
    BadDiscoveryRange(String),
    /// RustDDS could not create the participant.
    #[error("cannot create DDS participant: {0}")]
    Participant(String),
    /// ros2-client could not create the node.
    #[error("cannot create ROS 2 node {name}: {reason}")]
    Node {
        /// Requested node name.
        name: String,
        /// Why.
        reason: String,
    },
    /// Signal mask could not be set.
    #[error(transparent)]
    Signals(#[from] SignalError),
    /// RustDDS threads could not be found or died.
    #[error(transparent)]
    Health(#[from] HealthError),
}

/// Where a node's DDS traffic may go.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct DdsConfig {
    /// DDS domain (ROS_DOMAIN_ID).
    pub domain_id: u16,
    /// Discovery range.
    pub range: DiscoveryRange,
}

impl DdsConfig {
    /// Resolves the configuration: the command-line range wins, then
    /// `ROS_AUTOMATIC_DISCOVERY_RANGE` (`SUBNET`, `LOCALHOST`; `SYSTEM_DEFAULT`
    /// or unset means localhost), and `ROS_DOMAIN_ID` (unset or empty = 0).
    /// `env` looks up an environment variable (`std::env::var(..).ok()` in
    /// production; a map in tests).
    pub fn resolve(
        cli_range: Option<DiscoveryRange>,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> Result<DdsConfig, DdsError> {
        let domain_id = match env("ROS_DOMAIN_ID") {
            None => 0,
            Some(s) if s.trim().is_empty() => 0,
            Some(s) => match s.trim().parse::<u16>() {
                Ok(d) if d <= MAX_DOMAIN_ID => d,
                _ => return Err(DdsError::BadDomainId(s)),
            },
        };
        let range = match cli_range {
            Some(r) => r,
            None => match env("ROS_AUTOMATIC_DISCOVERY_RANGE") {
                None => DiscoveryRange::Localhost,
                Some(s)
                    if s.trim().is_empty() || s.trim().eq_ignore_ascii_case("SYSTEM_DEFAULT") =>
                {
                    DiscoveryRange::Localhost
                }
                Some(s) => s.parse()?,
            },
        };
        Ok(DdsConfig { domain_id, range })
    }

    /// [`Self::resolve`] with the process environment.
    pub fn from_env(cli_range: Option<DiscoveryRange>) -> Result<DdsConfig, DdsError> {
        Self::resolve(cli_range, &|k| std::env::var(k).ok())
    }
}

/// A ros2-client context on a participant built per [`DdsConfig`], with a
/// watch on RustDDS's threads.
pub struct DdsContext {
    /// The ros2-client context (clone it freely).
    pub context: Context,
    /// Liveness watch of the RustDDS threads this context started.
    pub watch: DdsThreadWatch,
    /// The configuration it was built with.
    pub config: DdsConfig,
}

impl DdsContext {
    /// Creates the participant and context with asynchronous signals blocked,
    /// so RustDDS's threads inherit the mask and never see EINTR.
    pub fn create(config: DdsConfig) -> Result<DdsContext, DdsError> {
        let before =
            super::health::count_threads_with_prefix(super::health::RUSTDDS_THREAD_PREFIX)?;
        let context = with_signals_blocked(|| -> Result<Context, DdsError> {
            let mut builder = DomainParticipantBuilder::new(config.domain_id);
            if config.range == DiscoveryRange::Localhost {
                builder = builder.with_only_networks([Ipv4Addr::LOCALHOST]);
            }
            let participant = builder
                .build()
                .map_err(|e| DdsError::Participant(format!("{e:?}")))?;
            Context::from_domain_participant(participant)
                .map_err(|e| DdsError::Participant(format!("{e:?}")))
        })??;
        let after = super::health::count_threads_with_prefix(super::health::RUSTDDS_THREAD_PREFIX)?;
        // In a process with one context (a node) `before` is 0. With several (tests), other
        // contexts' threads end at their own pace (a node's spinner keeps its context a
        // little longer), so only "none at all" is an error; comparing counts would race.
        if after == 0 {
            return Err(DdsError::Health(HealthError::NoThreads));
        }
        let watch = DdsThreadWatch::expecting(super::health::RUSTDDS_THREAD_PREFIX, after);
        tracing::info!(domain_id = config.domain_id, range = ?config.range, dds_threads = after.saturating_sub(before), "DDS context created");
        Ok(DdsContext {
            context,
            watch,
            config,
        })
    }

    /// Creates a node `namespace/name` (signals blocked, like the context) and starts its
    /// ros2-client spinner on a thread of its own: the spinner keeps the ROS 2 graph
    /// information (`ros_discovery_info`) up to date, so `ros2 node list` sees the node. The
    /// spinner stops when the node is dropped. Crossway's nodes have no parameters, so the
    /// parameter services are not started.
    pub fn create_node(&self, namespace: &str, name: &str) -> Result<Node, DdsError> {
        let node_err = |reason: String| DdsError::Node {
            name: format!("{namespace}/{name}"),
            reason,
        };
        let node_name = NodeName::new(namespace, name).map_err(|e| node_err(format!("{e:?}")))?;
        let options = NodeOptions::new().start_parameter_services(false);
        let mut node = with_signals_blocked(|| self.context.new_node(node_name, options))?
            .map_err(|e| node_err(format!("{e:?}")))?;
        let spinner = node
            .spinner()
            .map_err(|e| node_err(format!("spinner: {e:?}")))?;
        let fqn = node.fully_qualified_name();
        with_signals_blocked(|| {
            std::thread::Builder::new()
                .name("crossway-ros-spin".into())
                .spawn(move || {
                    if let Err(e) = futures::executor::block_on(spinner.spin()) {
                        tracing::warn!(node = %fqn, error = ?e, "ROS 2 spinner stopped");
                    }
                })
        })?
        .map_err(|e| node_err(format!("spinner thread: {e}")))?;
        Ok(node)
    }

    /// Ok while RustDDS's threads are all alive; the node must exit non-zero otherwise.
    pub fn check_alive(&self) -> Result<(), DdsError> {
        Ok(self.watch.check()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn env(pairs: &[(&str, &str)]) -> impl Fn(&str) -> Option<String> {
        let m: HashMap<String, String> = pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect();
        move |k| m.get(k).cloned()
    }

    #[test]
    fn resolves_defaults_env_and_cli() {
        let c = DdsConfig::resolve(None, &env(&[])).unwrap();
        assert_eq!(
            c,
            DdsConfig {
                domain_id: 0,
                range: DiscoveryRange::Localhost
            }
        );
        let c = DdsConfig::resolve(
            None,
            &env(&[
                ("ROS_DOMAIN_ID", "42"),
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
            ]),
        )
        .unwrap();
        assert_eq!(
            c,
            DdsConfig {
                domain_id: 42,
                range: DiscoveryRange::Subnet
            }
        );
        let c = DdsConfig::resolve(
            Some(DiscoveryRange::Localhost),
            &env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET")]),
        )
        .unwrap();
        assert_eq!(c.range, DiscoveryRange::Localhost);
        let c = DdsConfig::resolve(
            None,
            &env(&[
                ("ROS_AUTOMATIC_DISCOVERY_RANGE", "SYSTEM_DEFAULT"),
                ("ROS_DOMAIN_ID", ""),
            ]),
        )
        .unwrap();
        assert_eq!(
            c,
            DdsConfig {
                domain_id: 0,
                range: DiscoveryRange::Localhost
            }
        );
        assert_eq!(
            "subnet".parse::<DiscoveryRange>().unwrap(),
            DiscoveryRange::Subnet
        );
    }

    #[test]
    fn rejects_bad_values() {
        for bad in ["x", "-1", "233", "70000"] {
            assert!(
                matches!(
                    DdsConfig::resolve(None, &env(&[("ROS_DOMAIN_ID", bad)])),
                    Err(DdsError::BadDomainId(_))
                ),
                "{bad}"
            );
        }
        assert!(matches!(
            DdsConfig::resolve(None, &env(&[("ROS_AUTOMATIC_DISCOVERY_RANGE", "OFF")])),
            Err(DdsError::BadDiscoveryRange(_))
        ));
    }
}
